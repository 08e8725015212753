"""Edits written back into a patch file in place: a pin's value set, every other byte kept.

The YAML is parsed for positions only (PyYAML's events carry each value's start and end), so
that setting ``nodes.<id>.<pin>`` replaces exactly that value's characters; a pin the node
does not set yet is added as one ``pin: value`` entry in the node's own style (a flow
mapping gets ``, pin: value``; a block mapping a line after its ``type``). Comments, key
order, quoting and the rest of the file stay as they were. An edit is checked as
``mre validate`` checks a patch (types, ranges, links, files, shaders) before anything is
written; a refused edit leaves the file untouched.
"""
from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

from .errors import Code, Diagnostic, Location, MreError
from .yamlsrc import EVENT_LOADER

_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
_RESERVED = {"true", "false", "yes", "no", "on", "off", "null", "y", "n", "~"}


@dataclass
class Span:
    """A value's place in the text: [start, end) character offsets, and for a mapping its entries."""

    start: int
    end: int
    kind: str  # scalar | alias | seq | map
    flow: bool = False
    entries: list[tuple[str, "Span", "Span"]] = field(default_factory=list)  # (key, key span, value span)
    items: list["Span"] = field(default_factory=list)  # a sequence's items
    value: str | None = None  # a scalar's value (quotes and escapes resolved)

    def entry(self, key: str) -> "tuple[Span, Span] | None":
        for name, key_span, value in self.entries:
            if name == key:
                return key_span, value
        return None


def span_tree(text: str) -> Span:
    """The text's values and where each one stands (libyaml's parser where PyYAML has it: the same
    events and marks, character offsets, as PyYAML's own, several times faster)."""
    events = iter(yaml.parse(text, Loader=EVENT_LOADER))

    def node(event) -> Span:
        if isinstance(event, yaml.ScalarEvent):
            return Span(event.start_mark.index, event.end_mark.index, "scalar", value=event.value)
        if isinstance(event, yaml.AliasEvent):
            return Span(event.start_mark.index, event.end_mark.index, "alias")
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            mapping = isinstance(event, yaml.MappingStartEvent)
            span = Span(event.start_mark.index, 0, "map" if mapping else "seq", bool(event.flow_style))
            for child in events:
                if isinstance(child, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                    span.end = child.end_mark.index
                    return span
                item = node(child)
                if mapping:
                    value = node(next(events))
                    name = text[item.start:item.end].strip("'\"") if item.kind == "scalar" else ""
                    span.entries.append((name, item, value))
                else:
                    span.items.append(item)
        raise ValueError(f"unexpected YAML event {event}")

    for event in events:
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent, yaml.ScalarEvent)):
            return node(event)
    raise ValueError("empty document")


def value_text(value: Any) -> str:
    """A value as YAML flow text the patch loader reads back as the same value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{value!r} is not a finite number")
        text = repr(value)
        return text if "." in text or "e" in text or "E" in text else text + ".0"
    if isinstance(value, str):
        return value if _PLAIN.fullmatch(value) and value.lower() not in _RESERVED else _quoted(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    raise ValueError(f"cannot write a {type(value).__name__} into a patch")


def _printable(c: str) -> bool:
    """YAML's printable set, less what a double-quoted scalar folds (line breaks, NEL, LS, PS, tab)."""
    o = ord(c)
    return (0x20 <= o <= 0x7E or 0xA0 <= o <= 0xD7FF or 0xE000 <= o <= 0xFFFD or 0x10000 <= o <= 0x10FFFF) \
        and o not in (0x2028, 0x2029)


def _quoted(text: str) -> str:
    """A YAML double-quoted scalar holding ``text`` exactly."""
    out = []
    for c in text:
        if c in '"\\':
            out.append("\\" + c)
        elif _printable(c):
            out.append(c)
        elif ord(c) <= 0xFF:
            out.append(f"\\x{ord(c):02x}")
        elif ord(c) <= 0xFFFF:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(f"\\U{ord(c):08x}")
    return '"' + "".join(out) + '"'


def set_pin_text(text: str, node: str, pin: str, value: Any, file: str | None = None) -> str:
    """``text`` with ``nodes.<node>.<pin>`` set to ``value``: only that value's characters change,
    or one entry is added where the node does not set the pin. MreError (bad-argument) where the
    patch has no such node, the value is an alias, or the node is not a mapping of this file."""
    def refuse(message: str, at: int | None = None) -> MreError:
        line = text.count("\n", 0, at) + 1 if at is not None else None
        return MreError(Diagnostic(message, Location(file, line) if line else Location(file), node=node, pin=pin,
                                   code=Code.BAD_ARGUMENT))

    try:
        root = span_tree(text)
    except (yaml.YAMLError, ValueError) as exc:
        raise refuse(f"the patch does not parse: {exc}") from None
    nodes = root.entry("nodes") if root.kind == "map" else None
    if nodes is None or nodes[1].kind != "map":
        raise refuse("the patch has no nodes mapping")
    found = nodes[1].entry(node)
    if found is None:
        inner = " (a module's node: edit the module's own file)" if "/" in node else ""
        raise refuse(f"the patch has no node '{node}'{inner}")
    spec = found[1]
    if spec.kind != "map":
        raise refuse(f"node '{node}' is not a mapping", spec.start)
    new = value_text(value)
    current = spec.entry(pin)
    if current is not None:
        key_span, span = current
        if span.kind == "alias":
            raise refuse(f"{node}.{pin} is an alias (*name): edit the value its anchor names", span.start)
        return text[:span.start] + new + text[span.end:]
    if spec.flow:
        if spec.entries:
            at = spec.entries[-1][2].end
            return text[:at] + f", {pin}: {new}" + text[at:]
        at = text.index("{", spec.start) + 1
        return text[:at] + f"{pin}: {new}" + text[at:]
    first_key = spec.entries[0][1] if spec.entries else None
    if first_key is None:
        raise refuse(f"node '{node}' is an empty block mapping", spec.start)
    indent = first_key.start - (text.rfind("\n", 0, first_key.start) + 1)
    anchor = spec.entry("type")
    after = (anchor[1] if anchor else spec.entries[0][2]).end
    eol = text.find("\n", after)
    line = " " * indent + f"{pin}: {new}"
    if eol < 0:
        return text + "\n" + line + "\n"
    return text[:eol + 1] + line + "\n" + text[eol + 1:]


def checked_patch_text(text: str, path: Path, registry) -> None:
    """Raise what ``mre validate`` would find in ``text`` as the file ``path`` (no GL)."""
    from .graph import build_graph
    from .patch import load_patch_text
    from .validation import check_graph
    from .errors import PatchError

    graph = build_graph(load_patch_text(text, str(path), base_dir=path.parent), registry)
    problems = check_graph(graph, registry.shader_dirs)
    if problems:
        raise PatchError(*problems)


def text_digest(text: str) -> str:
    """The SHA-256 of a patch's text: what an edit names as the text it was made against."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def write_pin(path: str | Path, node: str, pin: str, value: Any, base: str | None = None,
              registry=None) -> str:
    """Set a pin in a patch file in place (see :func:`write_edit`); returns the new text."""
    return write_edit(path, lambda text: set_pin_text(text, node, pin, value, str(path)), base, registry,
                      node=node, pin=pin)


def write_edit(path: str | Path, change: Callable[[str], str], base: str | None = None, registry=None,
               node: str | None = None, pin: str | None = None) -> str:
    """Apply ``change`` (text -> text) to a patch file, after checking the result as
    ``mre validate`` does; returns the new text. ``base``: the :func:`text_digest` of the text
    the edit was made against; where the file holds something else now (a save from an editor
    meanwhile), the edit is refused (``edit-conflict``) and neither side is lost. The file is
    replaced atomically. ``registry``: the node types to check against (default: the installed
    ones); ``node`` and ``pin`` name what a refusal is about."""
    from .files import atomic_path
    from .registry import build_registry

    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if base is not None and text_digest(text) != base:
        raise MreError(Diagnostic(f"{path.name} changed since this edit was made: reload and edit again",
                                  Location(str(path)), node=node, pin=pin, code=Code.EDIT_CONFLICT))
    new = change(text)
    checked_patch_text(new, path, registry if registry is not None else build_registry())
    with atomic_path(path) as temp:
        temp.write_text(new, encoding="utf-8")
    return new
