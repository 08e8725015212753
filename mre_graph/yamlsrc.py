"""Safe, bounded YAML loading that keeps where every value came from.

Patches are data, never code: only the core YAML tags (str, int, float, bool, null,
seq, map, merge) are accepted, anything else (``!!python/...``, ``!!binary``,
``!!timestamp``, local tags) is refused. Loading is bounded so that a hostile file
cannot exhaust the machine: file size, nesting depth, alias uses, and the number of
values after alias expansion ("billion laughs") all have limits; a recursive alias
is an error. Only regular files are read (no devices, no FIFOs).
"""
from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import Diagnostic, Location, PatchError

KeyPath = tuple  # ("nodes", "cam", "fov") or ("links", 3)

MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_DEPTH = 64
MAX_ALIASES = 10_000
MAX_VALUES = 2_000_000  # scalars and collections after alias expansion
_CORE = "tag:yaml.org,2002:"
ALLOWED_TAGS = {_CORE + t for t in ("str", "int", "float", "bool", "null", "seq", "map", "merge")}


class LimitError(yaml.YAMLError):
    """A bound on the document was exceeded (located at ``mark``)."""

    def __init__(self, message: str, mark: yaml.Mark | None):
        super().__init__(message)
        self.message = message
        self.mark = mark


class Loader(yaml.SafeLoader):
    """The safe loader with depth and alias bounds, also reading YAML 1.2 floats without a dot
    (``1e-6``) as numbers."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise LimitError(f"more than {MAX_ALIASES} alias uses", self.peek_event().start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise LimitError(f"values nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                             list("-+0123456789"))


@dataclass
class SourceDoc:
    """Plain Python data from a YAML file plus the location of each value and key."""

    data: Any
    file: str | None
    marks: dict[KeyPath, Location] = field(default_factory=dict)
    key_marks: dict[KeyPath, Location] = field(default_factory=dict)

    def where(self, path: KeyPath, key: bool = False) -> Location:
        """The location of a value (or its key), falling back to the nearest parent."""
        table = self.key_marks if key else self.marks
        path = tuple(path)
        while path:
            if path in table:
                return table[path]
            if path in self.marks:
                return self.marks[path]
            path = path[:-1]
        return self.marks.get((), Location(self.file, 1, 1))


def _loc(file: str | None, mark: yaml.Mark | None) -> Location:
    if mark is None:
        return Location(file)
    return Location(file, mark.line + 1, mark.column + 1)


def _tag_name(tag: str) -> str:
    return "!!" + tag[len(_CORE):] if tag.startswith(_CORE) else tag


def _compose(text: str, file: str | None) -> yaml.Node | None:
    loader = Loader(text)
    try:
        return loader.get_single_node()
    except LimitError as exc:
        raise PatchError(Diagnostic(f"YAML too large: {exc.message}", _loc(file, exc.mark), code="yaml-limit")) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid YAML"
        raise PatchError(Diagnostic(f"YAML syntax error: {problem}", _loc(file, mark), code="yaml-syntax")) from None
    except yaml.YAMLError as exc:
        raise PatchError(Diagnostic(f"YAML error: {exc}", Location(file), code="yaml-syntax")) from None
    except RecursionError:
        raise PatchError(Diagnostic("YAML too large: values nested too deeply", Location(file),
                                    code="yaml-limit")) from None
    finally:
        loader.dispose()


class _Builder:
    """Turns composed nodes into plain data, recording marks; aliases are expanded with a
    budget, and an alias inside itself is refused."""

    def __init__(self, file: str | None, doc: SourceDoc):
        self.file = file
        self.doc = doc
        self.errors: list[Diagnostic] = []
        self.values = 0
        self.open: set[int] = set()  # collection nodes being built (cycle detection)
        self.constructor = yaml.constructor.SafeConstructor()

    def error(self, message: str, node: yaml.Node, code: str) -> None:
        self.errors.append(Diagnostic(message, _loc(self.file, node.start_mark), code=code))

    def build(self, node: yaml.Node, path: KeyPath) -> Any:
        self.values += 1
        if self.values > MAX_VALUES:
            raise LimitError(f"more than {MAX_VALUES} values after expanding aliases", node.start_mark)
        self.doc.marks[path] = _loc(self.file, node.start_mark)
        if node.tag not in ALLOWED_TAGS:
            self.error(f"unsupported YAML tag '{_tag_name(node.tag)}' (patches hold plain values: strings, "
                       "numbers, booleans, null, lists and mappings)", node, "yaml-tag")
            return None
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node)
        if id(node) in self.open:
            self.error("recursive alias: a value contains itself", node, "yaml-recursion")
            return None
        self.open.add(id(node))
        try:
            if isinstance(node, yaml.MappingNode):
                return self.mapping(node, path)
            return [self.build(item, path + (i,)) for i, item in enumerate(node.value)]
        finally:
            self.open.discard(id(node))

    def scalar(self, node: yaml.ScalarNode) -> Any:
        try:
            return self.constructor.construct_object(node, deep=True)
        except (yaml.YAMLError, ValueError, TypeError, KeyError, AttributeError, OverflowError):
            self.error(f"bad value {node.value[:60]!r} for tag '{_tag_name(node.tag)}'", node, "bad-value")
            return None

    def mapping(self, node: yaml.MappingNode, path: KeyPath) -> dict:
        try:
            self.constructor.flatten_mapping(node)
        except yaml.YAMLError as exc:
            self.error(f"bad merge: {getattr(exc, 'problem', exc)}", node, "bad-value")
            return {}
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag not in ALLOWED_TAGS:
                what = _tag_name(key_node.tag) if isinstance(key_node, yaml.ScalarNode) else "a collection"
                self.error(f"mapping keys must be plain strings, got {what}", key_node, "bad-key")
                continue
            key = self.scalar(key_node)
            if key is None or not isinstance(key, (str, int, float, bool)):
                self.error(f"mapping keys must be plain strings, got {key!r}", key_node, "bad-key")
                continue
            key = key if isinstance(key, str) else str(key)
            child = path + (key,)
            if key in out:
                first = self.doc.key_marks[child]
                self.error(f"duplicate key '{key}' (first defined at line {first.line})", key_node, "duplicate-key")
                continue
            self.doc.key_marks[child] = _loc(self.file, key_node.start_mark)
            out[key] = self.build(value_node, child)
        return out


def load_yaml_text(text: str, file: str | None = None) -> SourceDoc:
    """Parse YAML text with the bounded safe loader, recording marks; every problem is a PatchError."""
    if len(text) > MAX_FILE_BYTES:
        raise PatchError(Diagnostic(f"YAML too large: over {MAX_FILE_BYTES // 2**20} MiB", Location(file),
                                    code="yaml-limit"))
    root = _compose(text, file)
    doc = SourceDoc(None, file)
    builder = _Builder(file, doc)
    try:
        doc.data = builder.build(root, ()) if root is not None else None
    except LimitError as exc:
        raise PatchError(Diagnostic(f"YAML too large: {exc.message}", _loc(file, exc.mark), code="yaml-limit")) from None
    except RecursionError:
        raise PatchError(Diagnostic("YAML too large: values nested too deeply", Location(file),
                                    code="yaml-limit")) from None
    if builder.errors:
        raise PatchError(*builder.errors)
    return doc


def parse_value(text: str, where: str = "--set") -> Any:
    """A single YAML value (for ``--set NODE.PIN=VALUE``), loaded as patches are."""
    return load_yaml_text(text, where).data


def read_patch_text(path: str | Path) -> str:
    """A patch file's text: regular files only (no devices, FIFOs), bounded in size, UTF-8."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise PatchError(Diagnostic("file not found", Location(str(path)), code="file-not-found")) from None
    except (OSError, ValueError) as exc:
        raise PatchError(Diagnostic(f"cannot read file: {exc}", Location(str(path)), code="unreadable-file")) from None
    if not stat.S_ISREG(st.st_mode):
        raise PatchError(Diagnostic("not a regular file (devices, FIFOs and folders are not patches)",
                                    Location(str(path)), code="unreadable-file"))
    if st.st_size > MAX_FILE_BYTES:
        raise PatchError(Diagnostic(f"YAML too large: {st.st_size} bytes (the limit is {MAX_FILE_BYTES})",
                                    Location(str(path)), code="yaml-limit"))
    try:
        with open(path, "rb") as fh:
            blob = fh.read(MAX_FILE_BYTES + 1)
        return blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PatchError(Diagnostic(f"cannot read file: not UTF-8 text ({exc.reason} at byte {exc.start})",
                                    Location(str(path)), code="unreadable-file")) from None
    except OSError as exc:
        raise PatchError(Diagnostic(f"cannot read file: {exc.strerror or exc}", Location(str(path)),
                                    code="unreadable-file")) from None


def load_yaml_file(path: str | Path) -> SourceDoc:
    """Read and parse a YAML file; a missing, unreadable or hostile file is a PatchError."""
    return load_yaml_text(read_patch_text(path), str(path))
