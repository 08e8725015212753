"""GLSL sources: a search path, ``#include`` resolution and error messages mapped to files."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from ..cache import FrameStamps
from ..errors import Code, Diagnostic, Location, ShaderError

_INCLUDE = re.compile(r'^\s*#\s*include\s+[<"]([^">]+)[">]\s*$')
# Mesa: "0:12(5): error: ..."   NVIDIA: "0(12) : error C0000: ..."
_LOG_LINE = re.compile(r"^\s*(?:ERROR:\s*)?(\d+)[:(](\d+)\)?(?:\((\d+)\))?\s*:?\s*(.*)$")
# No #line directives: drivers disagree on them (NVIDIA refuses source-string numbers and
# some line numbers, Mesa misreports source strings). Instead every assembled line keeps
# its origin (file index, line), and a driver's line number is looked up there.
_VERSION = re.compile(r"^[ \t]*#[ \t]*version[ \t]+(\d+)[^\n]*$")


Origin = tuple  # (file index: 1.. for files, 0 for generated code, line number)


@dataclass
class ShaderSource:
    """GLSL assembled from files: text lines and where each came from."""

    lines: list[str] = field(default_factory=list)
    origins: list[Origin] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    loaded_stamps: tuple = ()

    def stamps(self, seen: FrameStamps) -> tuple:
        return tuple(seen[f] for f in self.files)

    @property
    def text(self) -> str:
        return "".join(line + "\n" for line in self.lines)


class Assembly:
    """Generated code and shader sources joined into one string, origins kept per line."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.origins: list[Origin] = []
        self.files: list[Path] = []

    def generated(self, text: str) -> "Assembly":
        for line in text.splitlines():
            self.lines.append(line)
            self.origins.append((0, len(self.lines)))
        return self

    def source(self, src: ShaderSource, strip_version: bool = True) -> int:
        """Append a source; returns the #version it asked for (0: none)."""
        offset = len(self.files)
        self.files += src.files
        version = 0
        for line, (index, number) in zip(src.lines, src.origins):
            match = _VERSION.match(line) if strip_version else None
            if match:
                version = max(version, int(match.group(1)))
                line = ""
            self.lines.append(line)
            self.origins.append((index + offset, number))
        return version

    @property
    def text(self) -> str:
        return "".join(line + "\n" for line in self.lines)

    def error(self, log: str, what: str) -> "ShaderError":
        return shader_error(log, self.files, self.origins, what)

    def declared_uniforms(self) -> frozenset[str]:
        return declared_uniforms(self.text)


_COMMENTS = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)
_UNIFORM = re.compile(r"\buniform\b([^;{}]*);")
_QUALIFIERS = {"highp", "mediump", "lowp", "readonly", "writeonly", "coherent", "volatile", "restrict",
               "flat", "smooth", "noperspective", "invariant", "precise"}


def declared_uniforms(text: str) -> frozenset[str]:
    """Names of the plain uniforms (and samplers, images) a GLSL source declares, active or not:
    drivers drop unused ones from the program, but a name set that the source does not
    declare at all is a mistake (a misspelling) that would otherwise pass silently."""
    names = set()
    for match in _UNIFORM.finditer(_COMMENTS.sub(" ", text)):
        words = [w for w in match.group(1).replace(",", " , ").split() if w not in _QUALIFIERS]
        for part in " ".join(words[1:]).split(","):  # words[0] is the type
            name = part.split("=")[0].split("[")[0].strip()
            if name:
                names.add(name)
    return frozenset(names)


class ShaderLibrary:
    """Finds shader files by name on a search path (built-in folder first, then plugins)."""

    def __init__(self, search_path: list[Path] | None = None):
        self.search_path: list[Path] = list(search_path or [])
        self._cache: dict[tuple, ShaderSource] = {}
        self._checked: set[tuple] = set()  # sources whose files were stamped since begin_frame()
        self._exists: dict[str, bool] = {}
        self.stamps = FrameStamps()

    def begin_frame(self, stamps: FrameStamps | None = None) -> None:
        """Look at the files again: within a frame a shader's stamps are checked once (editing a
        shader re-runs its nodes from the next frame on). ``stamps``: the frame's file stamps,
        shared with the scheduler (one ``stat`` a file a frame)."""
        self._checked.clear()
        self._exists.clear()
        if stamps is None:
            self.stamps.clear()
        else:
            self.stamps = stamps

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

    def find_include(self, name: str, including: Path) -> Path:
        """An ``#include``: relative, found beside the including file or on the search path, and
        never outside those folders (no absolute paths, no climbing out with ``..``)."""
        if Path(name).is_absolute():
            raise ShaderError(Diagnostic(f"#include \"{name}\": includes are relative to the shader path",
                                         code=Code.BAD_INCLUDE))
        found = self.find(name, base=including.parent)
        roots = [including.parent.resolve(), *(d.resolve() for d in self.search_path)]
        if not any(found.is_relative_to(root) for root in roots):
            raise ShaderError(Diagnostic(f"#include \"{name}\" leads outside the shader path", code=Code.BAD_INCLUDE))
        return found

    def exists(self, name: str) -> bool:
        found = self._exists.get(str(name))
        if found is None:
            try:
                self.find(name)
                found = True
            except ShaderError:
                found = False
            self._exists[str(name)] = found
        return found

    def load(self, name: str | Path, base: Path | None = None) -> ShaderSource:
        """Read a shader and the files it includes (each included once); cached until a file changes."""
        key = (str(name), base)
        cached = self._cache.get(key)
        if cached is not None and (key in self._checked or cached.stamps(self.stamps) == cached.loaded_stamps):
            self._checked.add(key)
            return cached
        source = self._read(name, base)
        source.loaded_stamps = source.stamps(self.stamps)
        self._cache[key] = source
        self._checked.add(key)
        return source

    def _read(self, name: str | Path, base: Path | None) -> ShaderSource:
        source = ShaderSource()
        self._expand(self.find(name, base), source, stack=[])
        return source

    def _expand(self, path: Path, source: ShaderSource, stack: list[Path]) -> None:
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
        for number, line in enumerate(lines, start=1):
            match = _INCLUDE.match(line)
            if match:
                try:
                    target = self.find_include(match.group(1), path)
                except ShaderError as exc:
                    raise ShaderError(Diagnostic(exc.diagnostics[0].message, Location(str(path), number))) from None
                self._expand(target, source, stack + [path])
            else:
                source.lines.append(line)
                source.origins.append((index, number))


def _clip(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."


def shader_error(log: str, files: list[Path], origins: list[Origin], what: str) -> ShaderError:
    """Turn a driver's compile/link log into a ShaderError naming file and line."""
    diagnostics = []
    for raw in log.splitlines():
        match = _LOG_LINE.match(raw)
        if not match:
            continue
        number, message = int(match.group(2)), match.group(4).strip()
        index, line = origins[number - 1] if 1 <= number <= len(origins) else (0, number)
        if 1 <= index <= len(files):
            loc = Location(str(files[index - 1]), line)
        else:
            loc = Location(f"<{what} wrapper>", line)
        diagnostics.append(Diagnostic(f"GLSL {message}", loc))
    if not diagnostics:
        # no line points into the source (a linker or back-end log): keep all of it, on one line
        text = " | ".join(ln.strip() for ln in log.splitlines() if ln.strip()) or "unknown error"
        loc = Location(str(files[0])) if files else None
        diagnostics.append(Diagnostic(f"GLSL {what} failed: {_clip(text, 600)}", loc))
    errors = [d for d in diagnostics if "error" in d.message.lower()] or diagnostics
    return ShaderError(*errors[:5])
