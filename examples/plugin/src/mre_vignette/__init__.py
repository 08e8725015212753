"""An example MRE node plugin: one post-processing node, Vignette (see ``vignette.py``).

MRE registers every Node subclass of this package and of its sub-modules, found through
the ``mre_graph.nodes`` entry point in ``pyproject.toml``.
"""
from importlib.resources import files

MRE_API = "2"  # the node API major version this plugin was written for


def help_patch(type_name: str = "Vignette"):
    """The help patch of a node type of this plugin (a small scene showing it)."""
    return files(__name__) / "help" / f"{type_name}.yaml"
