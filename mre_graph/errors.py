"""User-facing errors: every one names where it happened (file, line, column, node, pin)."""
from __future__ import annotations

import os
import re
from dataclasses import dataclass

MAX_MESSAGE = 400  # characters of one printed problem
_UNSAFE = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def sanitize(text: str, limit: int = MAX_MESSAGE) -> str:
    """One safe line: control characters (newlines, ESC, line separators, bidi overrides)
    escaped, and at most ``limit`` characters."""
    text = _UNSAFE.sub(lambda m: m.group(0).encode("unicode_escape").decode("ascii"), str(text))
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dataclass(frozen=True)
class Location:
    """A place in a patch file (1-based line and column)."""

    file: str | None = None
    line: int | None = None
    col: int | None = None

    def __str__(self) -> str:
        parts = [sanitize(display_path(self.file), 200) if self.file else "<patch>"]
        if self.line is not None:
            parts.append(str(self.line))
            if self.col is not None:
                parts.append(str(self.col))
        return ":".join(parts)


def display_path(path: str | os.PathLike) -> str:
    """A path relative to the working directory when it lies below it."""
    path = os.fspath(path)
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return path
    return path if rel.startswith("..") else rel


@dataclass(frozen=True)
class Diagnostic:
    """One problem: where, which node and pin, what was expected, and a machine-readable
    ``code`` (``unknown-node-type``, ``type-mismatch``, ``cycle``, ...; see ``mre validate --json``)."""

    message: str
    location: Location | None = None
    node: str | None = None
    pin: str | None = None
    code: str = "error"

    def to_dict(self) -> dict:
        loc = self.location or Location()
        return {"code": self.code, "message": sanitize(self.message), "file": loc.file, "line": loc.line,
                "column": loc.col, "node": self.node, "pin": self.pin, "text": str(self)}

    def __str__(self) -> str:
        head = f"{self.location}: " if self.location else ""
        who = ""
        if self.node is not None:
            who = f"node '{sanitize(self.node, 80)}'"
            if self.pin is not None:
                who += f" pin '{sanitize(self.pin, 80)}'"
            who += ": "
        elif self.pin is not None:
            who = f"pin '{self.pin}': "
        return sanitize(f"{head}{who}{self.message}")


def did_you_mean(name: str, choices) -> str:
    """' (did you mean 'x'?)' for the closest choice, or ''."""
    import difflib
    hint = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean '{hint[0]}'?)" if hint else ""


class MreError(Exception):
    """An error caused by the user's input; the CLI prints it in one line per problem."""

    def __init__(self, *diagnostics: Diagnostic | str, code: str = "error"):
        self.diagnostics = [d if isinstance(d, Diagnostic) else Diagnostic(d, code=code) for d in diagnostics]
        super().__init__("\n".join(str(d) for d in self.diagnostics))

    @property
    def codes(self) -> list[str]:
        return [d.code for d in self.diagnostics]

    def __reduce__(self):  # pickled whole (diagnostics and type), as worker processes send it back
        return (type(self), tuple(self.diagnostics))


class PatchError(MreError):
    """A patch (or module) failed to load or validate; holds all problems found."""


class NodeError(MreError):
    """A node failed while evaluating (bad file, bad data), raised with node and pin named."""


class NodeBug(MreError):
    """A node's code raised an exception (a bug in a built-in node or a plugin, not in the patch):
    reported with the node and the code's file:line; the command exits 2, ``--debug`` shows
    the traceback."""


class PinError(Exception):
    """Raised by node code about one of its pins; the scheduler adds node and location."""

    def __init__(self, pin: str | None, message: str, code: str = "bad-input"):
        self.pin = pin
        self.message = message
        self.code = code
        super().__init__(message)


class ShaderError(MreError):
    """A GLSL file failed to compile or link; names the file and line."""
