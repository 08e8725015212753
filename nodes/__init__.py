"""The built-in node types, one family a module; registered through the
``mre_graph.nodes`` entry point exactly like third-party plugins."""
