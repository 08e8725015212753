"""Staleness: when a node must re-run, and when a value counts as unchanged.

One decision, :func:`stale_reason`, says whether a node's cached outputs still
hold for this frame; everything it weighs (pin edits, upstream changes, file
stamps, time dependence, lazy inputs, wanted outputs) is named there.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

Stamp = tuple[int, int]


def file_stamp(path: str | os.PathLike) -> Stamp:
    """(modification time in ns, size) of a file; (0, -1) when it cannot be read."""
    try:
        st = os.stat(path)
        return (st.st_mtime_ns, st.st_size)
    except (OSError, ValueError):
        return (0, -1)


class FrameStamps(dict):
    """File stamps looked at once a frame: every reader of a file (staleness checks, shader
    sources, the files a node read) shares one ``stat`` per file per frame; :meth:`clear` at
    the start of each frame looks at the files again."""

    def __missing__(self, path: Path) -> Stamp:
        stamp = self[path] = file_stamp(path)
        return stamp


def files_changed(files: Mapping[Path, Stamp], seen: FrameStamps) -> bool:
    """Whether any file's stamp differs from the one recorded (``seen``: this frame's stamps)."""
    return any(seen[path] != stamp for path, stamp in files.items())


def freeze(value: Any) -> Any:
    """A hashable, comparable form of a pin value (lists, dicts, arrays)."""
    if isinstance(value, dict):
        return tuple(sorted((k, freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    if hasattr(value, "tobytes"):
        return (getattr(value, "shape", None), value.tobytes())
    return value


def values_equal(a: Any, b: Any) -> bool:
    """Equality of plain values and spreads; objects (textures, scenes) are never equal."""
    if a is b:
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(values_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape \
            and bool(np.array_equal(a, b))
    if isinstance(a, (bool, int, float, str, tuple)) and type(a) is type(b):
        return a == b
    return False


def holds_objects(outputs: Mapping[str, list]) -> bool:
    """Whether outputs carry objects (textures, scenes) that equality cannot compare."""
    return any(not isinstance(v, (bool, int, float, str, tuple, np.ndarray)) and v is not None
               for spread in outputs.values() for v in spread)


def outputs_unchanged(previous: Mapping[str, list] | None, outputs: Mapping[str, list]) -> bool:
    """A re-run whose plain-value outputs came out equal does not dirty what follows."""
    return (previous is not None and not holds_objects(outputs) and previous.keys() == outputs.keys()
            and all(values_equal(previous[k], v) for k, v in outputs.items()))


def stale_reason(has_outputs: bool, edited: bool, time_dependent: bool, lazy_changed: bool,
                 new_outputs_wanted: bool, upstream_changed: bool, files: Mapping[Path, Stamp],
                 stamps: dict[Path, Stamp]) -> str | None:
    """Why a node must re-run this frame, or None when its cached outputs still hold
    (``stamps`` caches file stamps for one frame)."""
    if not has_outputs:
        return "not evaluated yet"
    if edited:
        return "a pin changed"
    if time_dependent:
        return "depends on time"
    if lazy_changed:
        return "reads other lazy inputs"
    if new_outputs_wanted:
        return "an output is newly wanted"
    if upstream_changed:
        return "an input changed"
    if files and files_changed(files, stamps):
        return "a file changed"
    return None
