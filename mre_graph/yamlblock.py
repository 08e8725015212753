"""A fast reader for the plain block YAML that large patches are written in, line by line.

libyaml's event parser spends about 1 µs an event making Python objects, most of a large
patch's load time (a 5000-object Scene, 310k lines: 0.55 s of events). Nearly every patch is
written in a small part of YAML: block mappings and sequences, one value a line, plain or
simply quoted scalars, one-line flow lists of numbers and names, comments. This module reads
exactly that part with one regular expression over the whole text and a loop over its lines,
building the same data and the same source marks (0-based line and column, where libyaml puts
them) as the event builder of :mod:`mre_graph.yamlsrc`.

Anything outside that part (anchors, aliases, tags, block scalars, continued lines, flow
mappings, escapes, tabs, non-ASCII text, duplicate keys, non-string keys, values YAML refuses,
a limit reached) makes :func:`read_block` return None, and the caller reads the text with
libyaml instead: this reader never reports an error of its own, so every message still comes
from one place. tests/test_yaml_block.py checks it against libyaml on random documents.
"""
from __future__ import annotations

import re

from .yamldoc import MAX_DEPTH, MAX_VALUES, MERGE_TAG, STR_TAG, Marks, SourceDoc, scalar

# Characters outside printable ASCII and the newline: tabs, CRs, control and non-ASCII characters.
_OUTSIDE = re.compile(r"[^\x20-\x7e\n]")
# Document markers and directives at the start of a line.
_MARKERS = re.compile(r"^(?:---|\.\.\.|%)", re.M)
# A line: indentation, sequence dashes, a plain key, the rest (a value, a comment or nothing).
_LINE = re.compile(r"^( *)((?:-(?: +|$))*)(?:([A-Za-z_][A-Za-z0-9_.\-]*):( +|$))?(.*)$", re.M)
# The first character of a value this reader does not take (indicators; quotes and lists are read below).
_INDICATORS = frozenset("&*!|>%@`{}],?:-")
_END = r"(?: +#.*| *)$"  # what may follow a value: spaces, then a comment after one at least
_SINGLE = re.compile(r"'((?:[^']|'')*)'" + _END)
_DOUBLE = re.compile(r'"([^"\\]*)"' + _END)
# A one-line flow list of plain words and numbers or simply quoted strings.
_FLOW = re.compile(r"\[ *((?:[A-Za-z0-9_.+\-]+|'[^']*'|\"[^\"\\]*\")(?: *, *(?:[A-Za-z0-9_.+\-]+|'[^']*'|\"[^\"\\]*\"))*)? *,? *\]" + _END)
_FLOW_ITEM = re.compile(r"[A-Za-z0-9_.+\-]+|'([^']*)'|\"([^\"\\]*)\"")
_PLAIN = (True, False)
_NOT_PLAIN = re.compile(r": |:$|[\[\]{},]")  # a nested mapping, YAML's error, or flow indicators


class _Decline(Exception):
    """The text uses YAML this reader does not take: read it with libyaml."""


def read_block(text: str, file: str | None = None) -> SourceDoc | None:
    """The document of ``text`` with its marks, or None where it is not plain block YAML."""
    if _OUTSIDE.search(text) or _MARKERS.search(text):
        return None
    try:
        return _Reader(text, file).read()
    except _Decline:
        return None


class _Frame:
    """An open block collection: its column, container and marks."""

    __slots__ = ("column", "value", "marks", "is_list")

    def __init__(self, column: int, value, marks: Marks, is_list: bool):
        self.column, self.value, self.marks, self.is_list = column, value, marks, is_list

    @classmethod
    def new(cls, line: int, column: int, is_list: bool) -> "_Frame":
        """An empty list or mapping starting at (line, column)."""
        return cls(column, [] if is_list else {}, Marks((line, column), [] if is_list else {},
                                                       None if is_list else {}), is_list)


class _Reader:
    def __init__(self, text: str, file: str | None):
        self.rows = _LINE.findall(text)
        self.doc = SourceDoc(None, file)
        self.values = 0
        self.scalars: dict[str, tuple] = {}  # a value's text -> (value, flow item columns or None)

    def read(self) -> SourceDoc:
        stack: list[_Frame] = []
        pending = None  # (frame, key or None in a list, mark of an empty value) awaiting a value below
        scalars, values = self.scalars, 0
        for line, (indent, dashes, key, gap, rest) in enumerate(self.rows):
            if rest and rest[0] == "#":
                rest = ""  # a comment
            if not dashes and not key:
                if rest:
                    raise _Decline  # a scalar on a line of its own: the document, or a continued line
                continue  # blank
            column = len(indent)
            if pending is not None:
                frame, slot, empty = pending
                pending = None
                if column > frame.column or (column == frame.column and dashes and not frame.is_list):
                    stack.append(self.open(frame, slot, line, column, bool(dashes)))
                else:
                    self.put(frame, slot, None, empty)  # nothing below it: null
            if not stack:
                if self.doc.marks is not None:
                    raise _Decline  # a second top-level value: libyaml says what is wrong
                frame = _Frame.new(line, column, bool(dashes))
                self.doc.data, self.doc.marks = frame.value, frame.marks
                stack.append(frame)
            top = stack[-1]
            while top.column > column:
                stack.pop()
                if not stack:
                    raise _Decline  # less indented than the document
                top = stack[-1]
            if top.is_list and not dashes and len(stack) > 1 and stack[-2].column == column:
                stack.pop()  # the end of a list indented no further than its mapping's keys
                top = stack[-1]
            if top.column != column or top.is_list != bool(dashes):
                raise _Decline  # a continued scalar, an odd indentation, or YAML's own error
            position = column + len(dashes)
            if dashes:
                if len(dashes) > 2:  # each dash after the first opens a list inside the entry before it
                    columns = [column + k for k, c in enumerate(dashes) if c == "-"]
                    for at in columns[1:]:
                        top = self.open(top, None, line, at, True)
                        stack.append(top)
                    last = columns[-1]
                else:
                    last = column
                if key:
                    top = self.open(top, None, line, position, False)
                    stack.append(top)
                elif not rest:
                    pending = (top, None, (line, last + 1))
                    continue
            if len(stack) >= MAX_DEPTH - 1:
                raise _Decline
            if key:
                keys = top.marks.keys
                if key in keys or scalar(key, None, _PLAIN)[0] != STR_TAG:
                    raise _Decline  # a duplicate, or a key that is not a string: libyaml's builder says so
                keys[key] = (line, position)
                if not rest:
                    pending = (top, key, (line, position + len(key) + 1))
                    continue
                position += len(key) + 1 + len(gap)
            found = scalars.get(rest)
            if found is None:
                found = scalars[rest] = self.value_of(rest)
            value, items = found
            values += 1
            if items is None:
                mark = (line, position)
            else:
                mark = Marks((line, position), [(line, position + at) for at in items])
                value = list(value)
                values += len(items)
            if top.is_list:  # put(), written out: this is the loop's hot path (a line in ten thousand is not)
                top.marks.items.append(mark)
                top.value.append(value)
            else:
                top.marks.items[key] = mark
                top.value[key] = value
            if values > MAX_VALUES:
                raise _Decline
        if pending is not None:
            self.put(*pending[:2], None, pending[2])
        if self.doc.marks is None or values + self.values > MAX_VALUES:
            raise _Decline  # an empty document, or libyaml's limit on values
        return self.doc

    def open(self, parent: _Frame, key, line: int, column: int, is_list: bool) -> _Frame:
        """A new block collection starting at (line, column) as the value of ``key`` (None: the next
        entry of a list)."""
        frame = _Frame.new(line, column, is_list)
        self.put(parent, key, frame.value, frame.marks)
        return frame

    def put(self, frame: _Frame, key, value, mark) -> None:
        self.values += 1
        if frame.is_list:
            frame.marks.items.append(mark)
            frame.value.append(value)
        else:
            frame.marks.items[key] = mark
            frame.value[key] = value

    @staticmethod
    def value_of(text: str) -> tuple:
        """(value, None) of a scalar written as ``text``, or (items, their columns from the '[') of
        a one-line flow list."""
        first = text[0]
        if first == "'" or first == '"':
            found = (_SINGLE if first == "'" else _DOUBLE).match(text)
            if found is None:
                raise _Decline  # an escape, a multi-line string or text after the quote
            return (found.group(1).replace("''", "'") if first == "'" else found.group(1)), None
        if first == "[":
            return _flow(text)
        if first in _INDICATORS and not (first == "-" and len(text) > 1 and text[1] != " "):
            raise _Decline
        comment = text.find(" #")
        plain = (text if comment < 0 else text[:comment]).rstrip(" ")
        if _NOT_PLAIN.search(plain):
            raise _Decline
        tag, value, problem = scalar(plain, None, _PLAIN)
        if problem is not None or tag == MERGE_TAG:
            raise _Decline
        return value, None


def _flow(text: str) -> tuple:
    whole = _FLOW.match(text)
    if whole is None:
        raise _Decline
    items: list = []
    columns: list = []
    start = whole.start(1)
    for found in _FLOW_ITEM.finditer(whole.group(1) or ""):
        word = found.group(0)
        if word[0] == "'" or word[0] == '"':
            value = found.group(1) if word[0] == "'" else found.group(2)
        else:
            tag, value, problem = scalar(word, None, _PLAIN)
            if problem is not None or tag == MERGE_TAG or word in ("-", "+"):
                raise _Decline
        items.append(value)
        columns.append(start + found.start())
    return tuple(items), columns
