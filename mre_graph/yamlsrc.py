"""Safe, bounded YAML loading that keeps where every value came from.

Patches are data, never code: only the core YAML tags (str, int, float, bool, null,
seq, map, merge) are accepted, anything else (``!!python/...``, ``!!binary``,
``!!timestamp``, local tags) is refused. Loading is bounded so that a hostile file
cannot exhaust the machine: file size, nesting depth, alias uses, and the number of
values after alias expansion ("billion laughs") all have limits; a recursive alias
is an error. Only regular files are read (no devices, no FIFOs).
"""
from __future__ import annotations

import functools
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


class LimitError(Exception):
    """A bound on the document was exceeded (located at ``mark``)."""

    def __init__(self, message: str, mark: yaml.Mark | None):
        super().__init__(message)
        self.message = message
        self.mark = mark


class Resolver(yaml.resolver.Resolver):
    """YAML 1.1 implicit tags, also reading YAML 1.2 floats without a dot (``1e-6``) as numbers."""


Resolver.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                               list("-+0123456789"))
# libyaml's event parser when PyYAML has it (about 10x faster than PyYAML's own), else PyYAML's
_PARSER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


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


_NO_KEY = object()


@dataclass
class _Open:
    """A collection being built."""

    value: Any  # the dict or list
    path: KeyPath
    mark: yaml.Mark
    anchor: str | None
    count: int = 1  # values inside, aliases expanded
    key: Any = _NO_KEY  # mappings: the key whose value comes next (_NO_KEY: a key comes next)
    explicit: set = field(default_factory=set)  # mappings: keys written out (merged ones may be overridden)
    merge: bool = False  # mappings: the next value is merged in (<<)
    skip: bool = False  # mappings: drop the next value (its key was bad); collections: drop this


class _Builder:
    """Builds plain data from the parser's events without recursion, recording marks. Aliases
    share the anchored value but count its full size against the budget; an alias to a value
    still being built (a recursive alias) is refused."""

    def __init__(self, file: str | None, doc: SourceDoc):
        self.file = file
        self.doc = doc
        self.errors: list[Diagnostic] = []
        self.values = 0
        self.aliases = 0
        self.documents = 0
        self.stack: list[_Open] = []
        self.anchors: dict[str, tuple[Any, int]] = {}

    def error(self, message: str, mark: yaml.Mark | None, code: str) -> None:
        self.errors.append(Diagnostic(message, _loc(self.file, mark), code=code))

    def feed(self, event: yaml.Event) -> None:
        if isinstance(event, yaml.ScalarEvent):
            self.scalar(event)
        elif isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            self.start(event)
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            done = self.stack.pop()
            value = None if done.skip else done.value
            if done.anchor is not None:
                self.anchors[done.anchor] = (value, done.count)
            self.deliver(value, done.count, done.mark, collection=True)
        elif isinstance(event, yaml.AliasEvent):
            self.alias(event)
        elif isinstance(event, yaml.DocumentStartEvent):
            self.documents += 1
            if self.documents > 1:
                raise LimitError("a patch is one YAML document; this file holds several", event.start_mark)

    def _refuse_tag(self, tag: str, mark) -> None:
        self.error(f"unsupported YAML tag '{_tag_name(tag)}' (patches hold plain values: strings, numbers, "
                   "booleans, null, lists and mappings)", mark, "yaml-tag")

    def start(self, event) -> None:
        if len(self.stack) >= MAX_DEPTH:
            raise LimitError(f"values nested deeper than {MAX_DEPTH} levels", event.start_mark)
        mapping = isinstance(event, yaml.MappingStartEvent)
        expected = _CORE + ("map" if mapping else "seq")
        skip = event.tag not in (None, "!", expected)
        if skip:
            self._refuse_tag(event.tag, event.start_mark)
        path = ()
        if self.stack:
            top = self.stack[-1]
            if isinstance(top.value, list):
                path = top.path + (len(top.value),)
            elif top.key is _NO_KEY:
                self.error("mapping keys must be plain strings, got a collection", event.start_mark, "bad-key")
                skip = True
                path = top.path + ("?",)
            else:
                path = top.path + (top.key,)
        self.doc.marks.setdefault(path, _loc(self.file, event.start_mark))
        self.stack.append(_Open({} if mapping else [], path, event.start_mark, event.anchor, skip=skip))

    def scalar(self, event: yaml.ScalarEvent) -> None:
        tag, value, problem = _scalar(event.value, event.tag, event.implicit)
        if problem is not None:
            self.error(problem, event.start_mark, "yaml-tag" if problem.startswith("unsupported") else "bad-value")
        if event.anchor is not None:
            self.anchors[event.anchor] = (value, 1)
        self.deliver(value, 1, event.start_mark, merge_key=tag == _CORE + "merge")

    def alias(self, event: yaml.AliasEvent) -> None:
        self.aliases += 1
        if self.aliases > MAX_ALIASES:
            raise LimitError(f"more than {MAX_ALIASES} alias uses", event.start_mark)
        if any(f.anchor == event.anchor for f in self.stack):
            self.error("recursive alias: a value contains itself", event.start_mark, "yaml-recursion")
            value, count = None, 1
        elif event.anchor not in self.anchors:
            self.error(f"unknown alias '*{event.anchor}'", event.start_mark, "yaml-syntax")
            value, count = None, 1
        else:
            value, count = self.anchors[event.anchor]
        self.deliver(value, count, event.start_mark)

    def deliver(self, value: Any, count: int, mark, collection: bool = False, merge_key: bool = False) -> None:
        """Put a finished value into its parent, or make it the document (``count``: the values it
        holds, aliases expanded; a collection's children were counted as they came)."""
        self.values += 1 if collection else count
        if self.values > MAX_VALUES:
            raise LimitError(f"more than {MAX_VALUES} values after expanding aliases", mark)
        if not self.stack:
            self.doc.data = value
            return
        top = self.stack[-1]
        top.count += count
        if isinstance(top.value, list):
            if not collection:
                self.doc.marks[top.path + (len(top.value),)] = _loc(self.file, mark)
            top.value.append(value)
        elif top.key is _NO_KEY:
            self._take_key(top, value, mark, merge_key, collection)
        else:
            if top.merge:
                self._merge(top, value, mark)
            elif not top.skip:
                if not collection:
                    self.doc.marks[top.path + (top.key,)] = _loc(self.file, mark)
                top.value[top.key] = value
            top.key, top.skip, top.merge = _NO_KEY, False, False

    def _take_key(self, top: _Open, key: Any, mark, merge_key: bool, collection: bool) -> None:
        if merge_key:
            top.key, top.merge = "<<", True
            return
        if collection:  # already reported when it started
            top.key, top.skip = "?", True
            return
        if key is None or not isinstance(key, (str, int, float, bool)):
            self.error(f"mapping keys must be plain strings, got {key!r}", mark, "bad-key")
            top.key, top.skip = "?", True
            return
        key = key if isinstance(key, str) else str(key)
        child = top.path + (key,)
        if key in top.explicit:
            first = self.doc.key_marks[child]
            self.error(f"duplicate key '{key}' (first defined at line {first.line})", mark, "duplicate-key")
            top.key, top.skip = key, True
            return
        top.explicit.add(key)
        self.doc.key_marks[child] = _loc(self.file, mark)
        top.key = key

    def _merge(self, top: _Open, value: Any, mark) -> None:
        sources = value if isinstance(value, list) else [value]
        if not all(isinstance(v, dict) for v in sources):
            self.error("'<<' merges mappings only", mark, "bad-value")
            return
        for source in sources:
            for k, v in source.items():
                if k not in top.explicit:
                    top.value.setdefault(k, v)


_RESOLVER = Resolver()
_CONSTRUCTOR = yaml.constructor.SafeConstructor()


@functools.lru_cache(maxsize=65536)
def _scalar(text: str, tag: str | None, implicit: tuple[bool, bool]) -> tuple[str, Any, str | None]:
    """(tag, value, problem) of a scalar; cached, since patches repeat their numbers and names and
    scalar values are immutable."""
    if tag is None:
        tag = _RESOLVER.resolve(yaml.ScalarNode, text, implicit)
    elif tag == "!":
        tag = _CORE + "str"
    if tag not in ALLOWED_TAGS or tag in (_CORE + "seq", _CORE + "map"):
        return tag, None, (f"unsupported YAML tag '{_tag_name(tag)}' (patches hold plain values: strings, numbers, "
                           "booleans, null, lists and mappings)")
    if tag == _CORE + "merge":
        return tag, None, None
    try:
        return tag, _CONSTRUCTOR.yaml_constructors[tag](_CONSTRUCTOR, yaml.ScalarNode(tag, text)), None
    except Exception:  # PyYAML's core constructors fail in many ways on bad text (IndexError on '' ...)
        return tag, None, f"bad value {text[:60]!r} for tag '{_tag_name(tag)}'"


def load_yaml_text(text: str, file: str | None = None) -> SourceDoc:
    """Parse YAML text with the bounded safe loader, recording marks; every problem is a PatchError."""
    if len(text) > MAX_FILE_BYTES:
        raise PatchError(Diagnostic(f"YAML too large: over {MAX_FILE_BYTES // 2**20} MiB", Location(file),
                                    code="yaml-limit"))
    doc = SourceDoc(None, file)
    builder = _Builder(file, doc)
    try:
        for event in yaml.parse(text, Loader=_PARSER):
            builder.feed(event)
    except LimitError as exc:
        raise PatchError(Diagnostic(f"YAML too large: {exc.message}", _loc(file, exc.mark), code="yaml-limit")) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        tab = _indent_tab(text, mark, exc.problem or "")
        if tab is not None:
            raise PatchError(Diagnostic("a tab in the indentation: YAML indents with spaces",
                                        Location(file, *tab), code="yaml-syntax")) from None
        problem = exc.problem or exc.context or "invalid YAML"
        raise PatchError(Diagnostic(f"YAML syntax error: {problem}", _loc(file, mark), code="yaml-syntax")) from None
    except yaml.reader.ReaderError as exc:  # a character YAML refuses; its place is an offset, not a mark
        line, col = _line_col(text.encode("utf-8") if _PARSER is not yaml.SafeLoader else text, exc.position)
        what = f"#x{exc.character:04x}" if isinstance(exc.character, int) else repr(exc.character)
        raise PatchError(Diagnostic(f"YAML error: unacceptable character {what}: {exc.reason}",
                                    Location(file, line, col), code="yaml-syntax")) from None
    except yaml.YAMLError as exc:
        raise PatchError(Diagnostic(f"YAML error: {exc}", Location(file), code="yaml-syntax")) from None
    if builder.errors:
        raise PatchError(*builder.errors)
    return doc


def _indent_tab(text: str, mark: yaml.Mark | None, problem: str) -> tuple[int, int] | None:
    """(line, column) of a tab in the indentation of the line a syntax error points at, when the
    error is about it (points into the indentation, or names a tab); else None."""
    if mark is None:
        return None
    lines = text.splitlines()
    if mark.line >= len(lines):
        return None
    indent = re.match(r"[ \t]*", lines[mark.line]).group(0)
    if "\t" not in indent or (mark.column > len(indent) and "tab" not in problem):
        return None
    return mark.line + 1, indent.index("\t") + 1


def _line_col(text: str | bytes, offset: int) -> tuple[int, int]:
    """1-based (line, column in characters) of an offset into ``text`` (bytes: UTF-8)."""
    head = text[:offset]
    if isinstance(head, bytes):
        head = head.decode("utf-8", errors="replace")
    return head.count("\n") + 1, len(head) - (head.rfind("\n") + 1) + 1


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
                                    Location(str(path), *_line_col(blob, exc.start)),
                                    code="unreadable-file")) from None
    except OSError as exc:
        raise PatchError(Diagnostic(f"cannot read file: {exc.strerror or exc}", Location(str(path)),
                                    code="unreadable-file")) from None


def load_yaml_file(path: str | Path) -> SourceDoc:
    """Read and parse a YAML file; a missing, unreadable or hostile file is a PatchError."""
    return load_yaml_text(read_patch_text(path), str(path))
