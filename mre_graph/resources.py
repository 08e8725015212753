"""Where the built-in shaders, patches and nodes live: the ``mre_graph.shaders``,
``mre_graph.patches`` and ``mre_graph.nodes`` sub-packages, wherever the installation
(a wheel, or an editable install of a source checkout) put them."""
from __future__ import annotations

import importlib.util
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=None)
def resource_dir(name: str) -> Path:
    """The folder of the sub-package ``mre_graph.<name>`` (``shaders``, ``patches``, ``nodes``)."""
    spec = importlib.util.find_spec(f"mre_graph.{name}")
    for entry in (spec.submodule_search_locations or []) if spec else []:
        if Path(entry).is_dir():
            return Path(entry)
    raise FileNotFoundError(f"mre_graph resource folder '{name}' is missing from this installation")


def default_patch() -> Path:
    return resource_dir("patches") / "mre.yaml"
