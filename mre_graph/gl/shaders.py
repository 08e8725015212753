"""GLSL sources: a search path, ``#include`` resolution and error messages mapped to files."""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import Diagnostic, Location, ShaderError

_INCLUDE = re.compile(r'^\s*#\s*include\s+[<"]([^">]+)[">]\s*$')
# Mesa: "0:12(5): error: ..."   NVIDIA: "0(12) : error C0000: ..."
_LOG_LINE = re.compile(r"^\s*(?:ERROR:\s*)?(\d+)[:(](\d+)\)?(?:\((\d+)\))?\s*:?\s*(.*)$")
# Each file's lines are numbered from index * base (base: a power of ten above the longest
# file's length), so that a driver's line number alone names the file: drivers disagree on
# #line source-string numbers (NVIDIA refuses them, Mesa sometimes misreports them) and
# NVIDIA refuses large line numbers.
_VERSION = re.compile(r"^[ \t]*#[ \t]*version[ \t]+(\d+)[^\n]*$", re.MULTILINE)


def split_version(text: str, minimum: int) -> tuple[int, str]:
    """Remove a ``#version`` line (kept blank so line numbers hold); return the version to use."""
    match = _VERSION.search(text)
    if not match:
        return minimum, text
    return max(minimum, int(match.group(1))), text[:match.start()] + text[match.end():]


@dataclass
class ShaderSource:
    """GLSL assembled from files: text chunks and (file index, line) markers for ``#line``."""

    chunks: list = field(default_factory=list)  # str, or (file index 1.., line) markers
    files: list[Path] = field(default_factory=list)
    max_lines: int = 0
    loaded_stamps: tuple = ()

    def stamps(self) -> tuple:
        return tuple(_stamp(f) for f in self.files)

    @property
    def base(self) -> int:
        return line_base(self.max_lines)

    def text(self, base: int | None = None, offset: int = 0) -> str:
        """The source with ``#line`` numbers (index + offset) * base + line."""
        base = base or self.base
        return "".join(c if isinstance(c, str) else f"#line {(c[0] + offset) * base + c[1]}\n"
                       for c in self.chunks)


def line_base(max_lines: int) -> int:
    return 10 ** len(str(max(max_lines, 99) + 1))


def _stamp(path: Path) -> tuple[int, int]:
    try:
        st = os.stat(path)
        return (st.st_mtime_ns, st.st_size)
    except OSError:
        return (0, -1)


class ShaderLibrary:
    """Finds shader files by name on a search path (built-in folder first, then plugins)."""

    def __init__(self, search_path: list[Path] | None = None):
        self.search_path: list[Path] = list(search_path or [])
        self._cache: dict[tuple, ShaderSource] = {}

    def add_path(self, path: Path) -> None:
        path = Path(path).resolve()
        if path not in self.search_path:
            self.search_path.append(path)
            self._cache.clear()

    def find(self, name: str | Path, base: Path | None = None) -> Path:
        name = Path(name)
        if name.is_absolute():
            if name.is_file():
                return name
        else:
            candidates = ([base / name] if base else []) + [d / name for d in self.search_path]
            for candidate in candidates:
                if candidate.is_file():
                    return candidate.resolve()
        where = ", ".join(str(d) for d in self.search_path) or "(empty search path)"
        raise ShaderError(Diagnostic(f"shader '{name}' not found on the shader path: {where}"))

    def exists(self, name: str) -> bool:
        try:
            self.find(name)
            return True
        except ShaderError:
            return False

    def load(self, name: str | Path, base: Path | None = None) -> ShaderSource:
        """Read a shader and the files it includes (each included once); cached until a file changes."""
        key = (str(name), base)
        cached = self._cache.get(key)
        if cached is not None and cached.stamps() == cached.loaded_stamps:
            return cached
        source = self._read(name, base)
        source.loaded_stamps = source.stamps()
        self._cache[key] = source
        return source

    def _read(self, name: str | Path, base: Path | None) -> ShaderSource:
        source = ShaderSource()
        self._expand(self.find(name, base), source, source.chunks, stack=[])
        return source

    def _expand(self, path: Path, source: ShaderSource, chunks: list, stack: list[Path]) -> None:
        if path in stack:
            chain = " -> ".join(p.name for p in stack + [path])
            raise ShaderError(Diagnostic(f"#include cycle: {chain}", Location(str(path))))
        if path in source.files:
            return  # included once, like #pragma once
        source.files.append(path)
        index = len(source.files)
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise ShaderError(Diagnostic(f"cannot read shader: {exc}", Location(str(path)))) from None
        source.max_lines = max(source.max_lines, len(lines) + 1)
        chunks.append((index, 1))
        for number, line in enumerate(lines, start=1):
            match = _INCLUDE.match(line)
            if match:
                try:
                    target = self.find(match.group(1), base=path.parent)
                except ShaderError as exc:
                    raise ShaderError(Diagnostic(exc.diagnostics[0].message, Location(str(path), number))) from None
                self._expand(target, source, chunks, stack + [path])
                chunks.append((index, number + 1))
            else:
                chunks.append(line + "\n")


def shader_error(log: str, files: list[Path], what: str, base: int) -> ShaderError:
    """Turn a driver's compile/link log into a ShaderError naming file and line."""
    diagnostics = []
    for raw in log.splitlines():
        match = _LOG_LINE.match(raw)
        if not match:
            continue
        number, message = int(match.group(2)), match.group(4).strip()
        index, line = divmod(number, base)
        if 1 <= index <= len(files):
            loc = Location(str(files[index - 1]), line)
        else:
            loc = Location(f"<{what} wrapper>", line)
        diagnostics.append(Diagnostic(f"GLSL {message}", loc))
    if not diagnostics:
        first = next((ln.strip() for ln in log.splitlines() if ln.strip()), "unknown error")
        loc = Location(str(files[0])) if files else None
        diagnostics.append(Diagnostic(f"GLSL {what} failed: {first}", loc))
    errors = [d for d in diagnostics if "error" in d.message.lower()] or diagnostics
    return ShaderError(*errors[:5])
