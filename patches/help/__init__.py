"""Help patches: one minimal patch per node type and module, as in vvvv (package data)."""
