"""User-facing errors: every one names where it happened (file, line, column, node, pin)."""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from enum import Enum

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


class Code(str, Enum):
    """Every diagnostic's machine-readable code, in one place (``mre validate --json`` prints
    them; docs/errors.md lists what each means, and a test keeps the two in step). A code is
    its string: ``Code.CYCLE == "cycle"``; a string that is no code is refused."""

    YAML_SYNTAX = "yaml-syntax"
    YAML_TAG = "yaml-tag"
    YAML_LIMIT = "yaml-limit"
    YAML_RECURSION = "yaml-recursion"
    BAD_KEY = "bad-key"
    DUPLICATE_KEY = "duplicate-key"
    UNREADABLE_FILE = "unreadable-file"
    FORMAT_VERSION = "format-version"
    UNKNOWN_KEY = "unknown-key"
    BAD_STRUCTURE = "bad-structure"
    BAD_NODE_ID = "bad-node-id"
    MISSING_TYPE = "missing-type"
    BAD_LINK = "bad-link"
    BAD_PIN_REF = "bad-pin-ref"
    UNKNOWN_NODE_TYPE = "unknown-node-type"
    UNKNOWN_NODE = "unknown-node"
    UNKNOWN_PIN = "unknown-pin"
    BAD_VALUE = "bad-value"
    TYPE_MISMATCH = "type-mismatch"
    LINKED_TWICE = "linked-twice"
    MISSING_INPUT = "missing-input"
    CYCLE = "cycle"
    MODULE_RECURSION = "module-recursion"
    NO_OUTPUTS = "no-outputs"
    FILE_NOT_FOUND = "file-not-found"
    UNSUPPORTED_FILE = "unsupported-file"
    UNKNOWN_SHADER = "unknown-shader"
    BAD_INCLUDE = "bad-include"
    DUPLICATE_TYPE = "duplicate-type"
    PLUGIN_ERROR = "plugin-error"
    PLUGIN_API = "plugin-api"
    BAD_INPUT = "bad-input"
    BAD_LINKED_VALUE = "bad-linked-value"
    PIN_LINKED = "pin-linked"
    NOT_DELAYED = "not-delayed"
    NODE_EXCEPTION = "node-exception"
    UNDECLARED_UNIFORM = "undeclared-uniform"
    DEVICE_LIMIT = "device-limit"
    CLOSED = "closed"
    WRONG_THREAD = "wrong-thread"
    BAD_ARGUMENT = "bad-argument"
    UNKNOWN_OUTPUT = "unknown-output"
    NOT_A_TEXTURE = "not-a-texture"
    EMPTY_OUTPUT = "empty-output"
    UNBOUNDED_OUTPUT = "unbounded-output"
    WRITE_FAILED = "write-failed"
    EDIT_CONFLICT = "edit-conflict"
    MISSING_EXTRA = "missing-extra"
    MISSING_DEPENDENCY = "missing-dependency"
    BAD_CODEC = "bad-codec"
    NO_ENCODER = "no-encoder"
    ENCODER_REFUSED = "encoder-refused"
    VIDEO_SHAPE = "video-shape"
    RAY_UNREACHABLE = "ray-unreachable"
    RAY_TIMEOUT = "ray-timeout"
    RAY_EXACT_STATE = "ray-exact-state"
    WORKER_LOST = "worker-lost"
    FOLDER_NOT_SHARED = "folder-not-shared"
    ERROR = "error"

    __str__ = str.__str__
    __format__ = str.__format__

    @property
    def doc(self) -> str:
        """What the code means, as docs/errors.md says it."""
        return CODE_DOCS[self][1]


CODE_DOCS: dict[str, tuple[str, str]] = {
    Code.YAML_SYNTAX: ("patch", "the YAML does not parse (or an alias names no anchor)"),
    Code.YAML_TAG: ("patch", "a YAML tag or type the patch format does not take (only strings, numbers, booleans, null, lists, mappings)"),
    Code.YAML_LIMIT: ("patch", "the file is over a size limit (bytes, values, nesting, aliases)"),
    Code.YAML_RECURSION: ("patch", "a recursive alias: a value contains itself"),
    Code.BAD_KEY: ("patch", "a mapping key that is not a plain string"),
    Code.DUPLICATE_KEY: ("patch", "a key given twice in one mapping"),
    Code.UNREADABLE_FILE: ("patch", "the patch (or an included file) cannot be read"),
    Code.FORMAT_VERSION: ("patch", "the patch does not start with `mre: 1`"),
    Code.UNKNOWN_KEY: ("patch", "a key the patch format does not have"),
    Code.BAD_STRUCTURE: ("patch", "a section of the wrong shape (a list where a mapping goes, ...)"),
    Code.BAD_NODE_ID: ("patch", "a node id that is not a name"),
    Code.MISSING_TYPE: ("patch", "a node without `type`"),
    Code.BAD_LINK: ("patch", "a link not written `node.pin -> node.pin`"),
    Code.BAD_PIN_REF: ("patch", "an output or input reference not written `node.pin`"),
    Code.UNKNOWN_NODE_TYPE: ("graph", "no node type (or module) of that name"),
    Code.UNKNOWN_NODE: ("graph", "a link or output names a node the patch does not have"),
    Code.UNKNOWN_PIN: ("graph", "the node type has no such pin"),
    Code.BAD_VALUE: ("graph", "a pin's value is not of its type or outside its range (NaN, a wrong enum, ...)"),
    Code.TYPE_MISMATCH: ("graph", "a link joins pins of types that do not fit"),
    Code.LINKED_TWICE: ("graph", "two links into one input"),
    Code.MISSING_INPUT: ("graph", "a required input is neither set nor linked"),
    Code.CYCLE: ("graph", "the links form a cycle (close feedback loops with a FrameDelay)"),
    Code.MODULE_RECURSION: ("graph", "a module that contains itself"),
    Code.NO_OUTPUTS: ("graph", "the patch names no outputs"),
    Code.FILE_NOT_FOUND: ("graph", "a file a pin (or an option) names does not exist"),
    Code.UNSUPPORTED_FILE: ("graph", "a file of a kind, or with features, MRE cannot read (a required glTF extension, ...)"),
    Code.UNKNOWN_SHADER: ("graph", "no GLSL file of that name on the shader path"),
    Code.BAD_INCLUDE: ("graph", "a shader's `#include` names no file, or includes itself"),
    Code.DUPLICATE_TYPE: ("plugins", "two sources define one node type name"),
    Code.PLUGIN_ERROR: ("plugins", "a plugin file fails to import"),
    Code.PLUGIN_API: ("plugins", "a plugin needs another node API version"),
    Code.BAD_INPUT: ("render", "a node refused a value it got (the message says why)"),
    Code.BAD_LINKED_VALUE: ("render", "a value arriving over a link does not fit the pin (NaN, out of range)"),
    Code.PIN_LINKED: ("render", "`set` on a pin that is linked: the link wins"),
    Code.NOT_DELAYED: ("render", "`set_delayed` on a node that carries no state to the next frame"),
    Code.NODE_EXCEPTION: ("render", "a node's code raised an exception: a bug in it (exit 2)"),
    Code.UNDECLARED_UNIFORM: ("render", "a node sets a uniform its shader does not declare (a misspelling)"),
    Code.DEVICE_LIMIT: ("render", "the GPU lacks what was asked for (compute shaders, 64-bit atomics, a texture size)"),
    Code.CLOSED: ("render", "the session is closed"),
    Code.WRONG_THREAD: ("render", "a session used from a thread other than the one that opened it"),
    Code.BAD_ARGUMENT: ("output", "a command-line option or API argument out of its range"),
    Code.UNKNOWN_OUTPUT: ("output", "the patch has no output of that name"),
    Code.NOT_A_TEXTURE: ("output", "an output asked to be written as an image gives a value"),
    Code.EMPTY_OUTPUT: ("output", "an output is an empty spread: nothing to write"),
    Code.UNBOUNDED_OUTPUT: ("output", "an output of unbounded data (positions) named for a PNG or a video, which "
                                      "would clip it: write it to an EXR"),
    Code.WRITE_FAILED: ("output", "a file cannot be written (a full disk, no permission)"),
    Code.EDIT_CONFLICT: ("output", "a pin edit from the live page met a patch file changed since: neither side is "
                                   "overwritten"),
    Code.MISSING_EXTRA: ("output", "an optional extra is not installed (`pip install '.[serve]'`, ...)"),
    Code.MISSING_DEPENDENCY: ("output", "a package the option needs is not installed (Ray)"),
    Code.BAD_CODEC: ("video", "`--codec` names no encoder MRE writes"),
    Code.NO_ENCODER: ("video", "this PyAV build has no encoder for the container"),
    Code.ENCODER_REFUSED: ("video", "the encoder refused the frames or its settings"),
    Code.VIDEO_SHAPE: ("video", "the frames of one video changed size or channels"),
    Code.RAY_UNREACHABLE: ("ray", "no Ray cluster at the address"),
    Code.RAY_TIMEOUT: ("ray", "the cluster has no room for the workers asked for"),
    Code.RAY_EXACT_STATE: ("ray", "`--ray-mode exact` cannot reproduce this patch's frame state"),
    Code.WORKER_LOST: ("ray", "a worker died and could not be replaced"),
    Code.FOLDER_NOT_SHARED: ("ray", "the output folder is not on a file system every machine sees"),
    Code.ERROR: ("other", "anything else"),
}


@dataclass(frozen=True)
class Diagnostic:
    """One problem: where, which node and pin, what was expected, and a machine-readable
    ``code`` (``unknown-node-type``, ``type-mismatch``, ``cycle``, ...; see ``mre validate --json``)."""

    message: str
    location: Location | None = None
    node: str | None = None
    pin: str | None = None
    code: str = "error"

    def __post_init__(self) -> None:
        object.__setattr__(self, "code", Code(self.code))  # a misspelled code fails where it is made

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
        self.code = Code(code)
        super().__init__(message)


class ShaderError(MreError):
    """A GLSL file failed to compile or link; names the file and line."""
