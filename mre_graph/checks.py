"""Checks that need no GL: what a patch's literal values name must exist (files, shaders).

``mre validate`` runs them after the graph is built. Pin types check each literal value
(``PinType.check``: a path pin's file exists); node types check what only they know
(``Node.check``: a shader name is on the shader path). Each finding becomes one located
Diagnostic (file:line:col, node, pin).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from .errors import Code, did_you_mean, display_path



@dataclass(frozen=True)
class Finding:
    """One problem in a pin's literal value; ``path`` locates it inside the value (spread index, key)."""

    pin: str
    message: str
    path: tuple = ()
    code: str = "bad-value"

    def __post_init__(self) -> None:
        object.__setattr__(self, "code", Code(self.code))


@dataclass
class CheckEnv:
    """What the checks may consult: the shader search path and the patch folder (no GL)."""

    shader_dirs: Sequence[Path]
    base_dir: Path = field(default_factory=Path.cwd)
    _names: list[str] | None = field(default=None, init=False, repr=False)

    def shader_names(self) -> list[str]:
        """The names (``NAME`` of ``NAME.glsl``) of every shader on the search path."""
        if self._names is None:
            self._names = shader_names(self.shader_dirs)
        return self._names

    def show(self, path: str | Path) -> str:
        """A resolved file path as the user wrote it: relative to the patch folder."""
        try:
            return os.path.relpath(path, self.base_dir)
        except ValueError:  # another drive
            return display_path(path)


def shader_names(search_path: Sequence[Path]) -> list[str]:
    """Sorted names of the ``.glsl`` files in the search path's folders."""
    names: set[str] = set()
    for folder in search_path:
        try:
            names.update(p.stem for p in Path(folder).glob("*.glsl") if p.is_file())
        except OSError:
            continue
    return sorted(names)


def short_search_path(search_path: Sequence[Path]) -> str:
    """The shader search path without absolute paths: 'built-in' for the engine's own shaders,
    plugin folders relative to the working directory (or by name)."""
    from .resources import resource_dir
    builtin = resource_dir("shaders").resolve()
    parts = []
    for folder in search_path:
        folder = Path(folder)
        if folder.resolve() == builtin:
            parts.append("built-in shaders")
        else:
            shown = display_path(folder)
            parts.append(shown if not os.path.isabs(shown) else folder.name)
    return ", ".join(parts) or "empty"


def unknown_shader_message(name: str, search_path: Sequence[Path]) -> str:
    """The one wording of 'no such MRT shader', with the closest existing name."""
    hint = did_you_mean(name, shader_names(search_path))
    return (f"no MRT shader '{name}'{hint}: {name}.glsl is not on the shader path "
            f"({short_search_path(search_path)})")


def check_shader(pin: str, name: str, env: CheckEnv, path: tuple = ()) -> list[Finding]:
    """A finding when a non-empty shader name is not on the shader path."""
    if not name or name in env.shader_names():
        return []
    return [Finding(pin, unknown_shader_message(name, env.shader_dirs), path, "unknown-shader")]
