"""Safe, bounded YAML loading that keeps where every value came from.

Patches are data, never code: only the core YAML tags (str, int, float, bool, null,
seq, map, merge) are accepted, anything else (``!!python/...``, ``!!binary``,
``!!timestamp``, local tags) is refused. Loading is bounded so that a hostile file
cannot exhaust the machine: file size, nesting depth, alias uses, and the number of
values after alias expansion ("billion laughs") all have limits; a recursive alias
is an error. Only regular files are read (no devices, no FIFOs).
"""
from __future__ import annotations

import contextlib
import gc
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .errors import Code, Diagnostic, Location, PatchError
from .yamlblock import read_block
from .yamldoc import (CORE_TAG, MAX_ALIASES, MAX_DEPTH, MAX_FILE_BYTES, MAX_VALUES, MERGE_TAG, STR_TAG, Marks,
                      SourceDoc, location, scalar, tag_name)


class LimitError(Exception):
    """A bound on the document was exceeded (located at ``mark``)."""

    def __init__(self, message: str, mark: yaml.Mark | None):
        super().__init__(message)
        self.message = message
        self.mark = mark


# libyaml's event parser when PyYAML has it (about 10x faster than PyYAML's own), else PyYAML's
EVENT_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)







_NO_KEY = object()


@dataclass(slots=True)
class _Open:
    """A collection being built."""

    value: Any  # the dict or list
    marks: Marks  # its positions, and its items' (and keys') as they come
    mark: yaml.Mark
    anchor: str | None
    count: int = 1  # values inside, aliases expanded
    key: Any = _NO_KEY  # mappings: the key whose value comes next (_NO_KEY: a key comes next)
    merge: bool = False  # mappings: the next value is merged in (<<)
    skip: bool = False  # mappings: drop the next value (its key was bad); collections: drop this
    is_list: bool = False


class _Builder:
    """Builds plain data from the parser's events without recursion, recording positions.
    Aliases share the anchored value but count its full size against the budget; an alias to a
    value still being built (a recursive alias) is refused."""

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
        self.errors.append(Diagnostic(message, location(self.file, mark), code=code))

    def feed_all(self, get_event) -> None:
        """Build from every event ``get_event()`` returns until None. The plain cases, nearly all
        of a large patch's events, are built here as :meth:`start`, :meth:`scalar`, :meth:`end`
        and :meth:`deliver` would: scalars and collections without tag or anchor whose parent
        takes them plainly (a list, or a mapping waiting for a new string key or for a key's
        value); the rest go through :meth:`feed`."""
        stack, scalar_event, seq_start = self.stack, yaml.ScalarEvent, yaml.SequenceStartEvent
        starts = (yaml.MappingStartEvent, seq_start)
        ends = (yaml.MappingEndEvent, yaml.SequenceEndEvent)
        plain: dict[str, tuple] = {}  # untagged plain scalars: their text decides their value
        for event in iter(get_event, None):
            kind = type(event)
            if stack:
                top = stack[-1]
                takes = not top.skip and not top.merge and (top.is_list or top.key is not _NO_KEY)
                if kind is scalar_event and event.anchor is None and event.tag is None:
                    if event.implicit[0]:
                        found = plain.get(event.value)
                        if found is None:
                            found = plain[event.value] = scalar(event.value, None, (True, False))
                        tag, value, problem = found
                    else:  # quoted: a string
                        tag, value, problem = STR_TAG, event.value, None
                    if problem is None and tag != MERGE_TAG and (takes or (
                            top.key is _NO_KEY and not top.is_list and type(value) is str
                            and value not in top.marks.keys)):
                        self.values += 1
                        if self.values > MAX_VALUES:
                            raise LimitError(f"more than {MAX_VALUES} values after expanding aliases",
                                             event.start_mark)
                        top.count += 1
                        if top.is_list:
                            top.marks.items.append(event.start_mark)
                            top.value.append(value)
                        elif top.key is _NO_KEY:
                            top.marks.keys[value] = event.start_mark
                            top.key = value
                        else:
                            top.marks.items[top.key] = event.start_mark
                            top.value[top.key] = value
                            top.key = _NO_KEY
                        continue
                elif kind in starts and takes and event.tag is None and len(stack) < MAX_DEPTH:
                    is_list = kind is seq_start
                    marks = Marks(event.start_mark, [] if is_list else {}, None if is_list else {})
                    if top.is_list:
                        top.marks.items.append(marks)
                    else:
                        top.marks.items.setdefault(top.key, marks)  # a duplicate key's value: the first one's kept
                    stack.append(_Open([] if is_list else {}, marks, event.start_mark, event.anchor, is_list=is_list))
                    continue
                elif kind in ends and top.anchor is None and not top.skip and len(stack) > 1:
                    parent = stack[-2]
                    if not parent.skip and not parent.merge and (parent.is_list or parent.key is not _NO_KEY):
                        stack.pop()
                        self.values += 1
                        if self.values > MAX_VALUES:
                            raise LimitError(f"more than {MAX_VALUES} values after expanding aliases", top.mark)
                        parent.count += top.count
                        if parent.is_list:
                            parent.value.append(top.value)
                        else:
                            parent.value[parent.key] = top.value
                            parent.key = _NO_KEY
                        continue
            self.feed(event)

    def feed(self, event: yaml.Event) -> None:
        if isinstance(event, yaml.ScalarEvent):
            self.scalar(event)
        elif isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            self.start(event)
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            self.end(event)
        elif isinstance(event, yaml.AliasEvent):
            self.alias(event)
        elif isinstance(event, yaml.DocumentStartEvent):
            self.documents += 1
            if self.documents > 1:
                raise LimitError("a patch is one YAML document; this file holds several", event.start_mark)

    def _refuse_tag(self, tag: str, mark) -> None:
        self.error(f"unsupported YAML tag '{tag_name(tag)}' (patches hold plain values: strings, numbers, "
                   "booleans, null, lists and mappings)", mark, "yaml-tag")

    def start(self, event) -> None:
        if len(self.stack) >= MAX_DEPTH:
            raise LimitError(f"values nested deeper than {MAX_DEPTH} levels", event.start_mark)
        mapping = type(event) is yaml.MappingStartEvent
        expected = CORE_TAG + ("map" if mapping else "seq")
        skip = event.tag not in (None, "!", expected)
        if skip:
            self._refuse_tag(event.tag, event.start_mark)
        marks = Marks(event.start_mark, {} if mapping else [], {} if mapping else None)
        if not self.stack:
            self.doc.marks = marks
        else:
            top = self.stack[-1]
            if top.is_list:
                top.marks.items.append(marks)
            elif top.key is _NO_KEY:
                self.error("mapping keys must be plain strings, got a collection", event.start_mark, "bad-key")
                skip = True
                top.marks.items.setdefault("?", marks)
            else:
                top.marks.items.setdefault(top.key, marks)  # a duplicate key's value: the first one's kept
        self.stack.append(_Open({} if mapping else [], marks, event.start_mark, event.anchor, skip=skip,
                                is_list=not mapping))

    def end(self, event) -> None:
        done = self.stack.pop()
        value = None if done.skip else done.value
        if done.anchor is not None:
            self.anchors[done.anchor] = (value, done.count)
        self.deliver(value, done.count, done.mark, collection=True)

    def scalar(self, event: yaml.ScalarEvent) -> None:
        tag, value, problem = scalar(event.value, event.tag, event.implicit)
        if problem is not None:
            self.error(problem, event.start_mark, "yaml-tag" if problem.startswith("unsupported") else "bad-value")
        if event.anchor is not None:
            self.anchors[event.anchor] = (value, 1)
        self.deliver(value, 1, event.start_mark, merge_key=tag == MERGE_TAG)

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
        holds, aliases expanded; a collection's children were counted as they came, its
        positions recorded when it started)."""
        self.values += 1 if collection else count
        if self.values > MAX_VALUES:
            raise LimitError(f"more than {MAX_VALUES} values after expanding aliases", mark)
        if not self.stack:
            self.doc.data = value
            return
        top = self.stack[-1]
        top.count += count
        if top.is_list:
            if not collection:
                top.marks.items.append(mark)
            top.value.append(value)
        elif top.key is _NO_KEY:
            self._take_key(top, value, mark, merge_key, collection)
        else:
            if top.merge:
                self._merge(top, value, mark)
            elif not top.skip:
                if not collection:
                    top.marks.items[top.key] = mark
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
        keys = top.marks.keys  # the keys written out so far (merged ones may be overridden)
        if key in keys:
            self.error(f"duplicate key '{key}' (first defined at line {keys[key].line + 1})", mark,
                       "duplicate-key")
            top.key, top.skip = key, True
            return
        keys[key] = mark
        top.key = key

    def _merge(self, top: _Open, value: Any, mark) -> None:
        sources = value if isinstance(value, list) else [value]
        if not all(isinstance(v, dict) for v in sources):
            self.error("'<<' merges mappings only", mark, "bad-value")
            return
        for source in sources:
            for k, v in source.items():
                if k not in top.marks.keys:
                    top.value.setdefault(k, v)





@contextlib.contextmanager
def collector_paused():
    """Pause the cyclic garbage collector while a patch's values are built (a large patch makes
    hundreds of thousands of lists, dicts and tuples, none of them garbage), then move what was
    built straight to the oldest generation: the young generations' collections never walk it,
    only full ones do (nothing becomes uncollectable)."""
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.unfreeze()
        gc.enable()


def load_yaml_text(text: str, file: str | None = None) -> SourceDoc:
    """Parse YAML text with the bounded safe loader, recording marks; every problem is a PatchError."""
    if len(text) > MAX_FILE_BYTES:
        raise PatchError(Diagnostic(f"YAML too large: over {MAX_FILE_BYTES // 2**20} MiB", Location(file),
                                    code=Code.YAML_LIMIT))
    with collector_paused():
        plain = read_block(text, file)  # plain block YAML, read fast; None: anything else
    if plain is not None:
        return plain
    doc = SourceDoc(None, file)
    builder = _Builder(file, doc)
    loader = None
    try:
        with collector_paused():
            loader = EVENT_LOADER(text)
            builder.feed_all(loader.get_event)
    except LimitError as exc:
        raise PatchError(Diagnostic(f"YAML too large: {exc.message}", location(file, exc.mark), code=Code.YAML_LIMIT)) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        tab = _indent_tab(text, mark, exc.problem or "")
        if tab is not None:
            raise PatchError(Diagnostic("a tab in the indentation: YAML indents with spaces",
                                        Location(file, *tab), code=Code.YAML_SYNTAX)) from None
        problem = exc.problem or exc.context or "invalid YAML"
        raise PatchError(Diagnostic(f"YAML syntax error: {problem}", location(file, mark), code=Code.YAML_SYNTAX)) from None
    except yaml.reader.ReaderError as exc:  # a character YAML refuses; its place is an offset, not a mark
        line, col = _line_col(text.encode("utf-8") if EVENT_LOADER is not yaml.SafeLoader else text, exc.position)
        what = f"#x{exc.character:04x}" if isinstance(exc.character, int) else repr(exc.character)
        raise PatchError(Diagnostic(f"YAML error: unacceptable character {what}: {exc.reason}",
                                    Location(file, line, col), code=Code.YAML_SYNTAX)) from None
    except yaml.YAMLError as exc:
        raise PatchError(Diagnostic(f"YAML error: {exc}", Location(file), code=Code.YAML_SYNTAX)) from None
    finally:
        if loader is not None:
            loader.dispose()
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
        raise PatchError(Diagnostic("file not found", Location(str(path)), code=Code.FILE_NOT_FOUND)) from None
    except (OSError, ValueError) as exc:
        raise PatchError(Diagnostic(f"cannot read file: {exc}", Location(str(path)), code=Code.UNREADABLE_FILE)) from None
    if not stat.S_ISREG(st.st_mode):
        raise PatchError(Diagnostic("not a regular file (devices, FIFOs and folders are not patches)",
                                    Location(str(path)), code=Code.UNREADABLE_FILE))
    if st.st_size > MAX_FILE_BYTES:
        raise PatchError(Diagnostic(f"YAML too large: {st.st_size} bytes (the limit is {MAX_FILE_BYTES})",
                                    Location(str(path)), code=Code.YAML_LIMIT))
    try:
        with open(path, "rb") as fh:
            blob = fh.read(MAX_FILE_BYTES + 1)
        return blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PatchError(Diagnostic(f"cannot read file: not UTF-8 text ({exc.reason} at byte {exc.start})",
                                    Location(str(path), *_line_col(blob, exc.start)),
                                    code=Code.UNREADABLE_FILE)) from None
    except OSError as exc:
        raise PatchError(Diagnostic(f"cannot read file: {exc.strerror or exc}", Location(str(path)),
                                    code=Code.UNREADABLE_FILE)) from None


def load_yaml_file(path: str | Path) -> SourceDoc:
    """Read and parse a YAML file; a missing, unreadable or hostile file is a PatchError."""
    return load_yaml_text(read_patch_text(path), str(path))
