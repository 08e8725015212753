"""Where the built-in shaders, patches and nodes live (installed or in a source checkout)."""
from __future__ import annotations

from pathlib import Path

import mre_graph


def resource_dir(name: str) -> Path:
    """The folder ``shaders``, ``patches`` or ``nodes`` of this installation."""
    for entry in mre_graph.__path__:
        candidate = Path(entry) / name
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"mre_graph resource folder '{name}' is missing from this installation")


def default_patch() -> Path:
    return resource_dir("patches") / "mre.yaml"
