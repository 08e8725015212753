"""The document model patches are read into: plain data, and beside it the mark (0-based line and
column) of every value and key, as :mod:`mre_graph.yamlsrc` (libyaml's events) and
:mod:`mre_graph.yamlblock` (plain block YAML, line by line) both build it; the bounds on a
document, and how a scalar's text resolves to its value (YAML 1.1's core tags only)."""
from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Any

import yaml

from .errors import Location

KeyPath = tuple  # ("nodes", "cam", "fov") or ("links", 3)

MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_DEPTH = 64
MAX_ALIASES = 10_000
MAX_VALUES = 2_000_000  # scalars and collections after alias expansion
CORE_TAG = "tag:yaml.org,2002:"
MERGE_TAG, STR_TAG = CORE_TAG + "merge", CORE_TAG + "str"
ALLOWED_TAGS = {CORE_TAG + t for t in ("str", "int", "float", "bool", "null", "seq", "map", "merge")}


class Resolver(yaml.resolver.Resolver):
    """YAML 1.1 implicit tags, also reading YAML 1.2 floats without a dot (``1e-6``) as numbers."""


Resolver.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                               list("-+0123456789"))


@dataclass(slots=True)
class Marks:
    """Where a collection starts, and where its items (and, for a mapping, its keys) are: an
    item's entry is its mark (the parser's, or a (line, column) pair from the block reader, both
    0-based) or, for a collection, its own Marks."""

    mark: yaml.Mark | tuple
    items: list | dict  # sequences: one entry per item; mappings: key -> entry
    keys: dict | None = None  # mappings: key -> mark of the key


@dataclass
class SourceDoc:
    """Plain Python data from a YAML file plus the mark of each value and key, as a tree of Marks
    beside the data (``marks``: the document's, None for a scalar); :meth:`where` reads it."""

    data: Any
    file: str | None
    marks: Marks | None = None

    def where(self, path: KeyPath, key: bool = False) -> Location:
        """The location of a value (or its key), falling back to the nearest parent."""
        found = [(self.marks, None)]  # (entry, key mark) of each part of the path that has one
        entry = self.marks
        for part in path:
            if type(entry) is not Marks:
                break
            if entry.keys is None:
                child = entry.items[part] if type(part) is int and 0 <= part < len(entry.items) else None
                key_mark = None
            else:
                child, key_mark = entry.items.get(part), entry.keys.get(part)
            if child is None and key_mark is None:
                break
            found.append((child, key_mark))
            entry = child
        for entry, key_mark in reversed(found):
            pos = key_mark if key and key_mark is not None else entry.mark if type(entry) is Marks else entry
            if pos is not None:
                return location(self.file, pos)
        return Location(self.file, 1, 1)


def location(file: str | None, mark: yaml.Mark | tuple[int, int] | None) -> Location:
    """The 1-based location of a parser's mark or of a (line, column) pair, both 0-based."""
    if mark is None:
        return Location(file)
    if type(mark) is tuple:
        return Location(file, mark[0] + 1, mark[1] + 1)
    return Location(file, mark.line + 1, mark.column + 1)


def tag_name(tag: str) -> str:
    return "!!" + tag[len(CORE_TAG):] if tag.startswith(CORE_TAG) else tag


_RESOLVER = Resolver()
_CONSTRUCTOR = yaml.constructor.SafeConstructor()


@functools.lru_cache(maxsize=65536)
def scalar(text: str, tag: str | None, implicit: tuple[bool, bool]) -> tuple[str, Any, str | None]:
    """(tag, value, problem) of a scalar; cached, since patches repeat their numbers and names and
    scalar values are immutable."""
    if tag is None:
        tag = _RESOLVER.resolve(yaml.ScalarNode, text, implicit)
    elif tag == "!":
        tag = CORE_TAG + "str"
    if tag not in ALLOWED_TAGS or tag in (CORE_TAG + "seq", CORE_TAG + "map"):
        return tag, None, (f"unsupported YAML tag '{tag_name(tag)}' (patches hold plain values: strings, numbers, "
                           "booleans, null, lists and mappings)")
    if tag == CORE_TAG + "merge":
        return tag, None, None
    try:
        return tag, _CONSTRUCTOR.yaml_constructors[tag](_CONSTRUCTOR, yaml.ScalarNode(tag, text)), None
    except Exception:  # PyYAML's core constructors fail in many ways on bad text (IndexError on '' ...)
        return tag, None, f"bad value {text[:60]!r} for tag '{tag_name(tag)}'"
