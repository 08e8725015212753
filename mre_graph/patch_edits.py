"""Patching in place: nodes added, removed and renamed, links made and cut, in a patch's text.

As :mod:`.edits` does for pin values, each edit changes only the characters it is about: a
node added is one ``id: {type: T}`` entry after the last node, in the nodes mapping's own
style and indentation; a link added is one ``- a.x -> b.y`` item after the last link; a
removed node takes its own lines and the lines of the links that touch it; a rename rewrites
the node's key and the node part of every link, input and output that names it. Comments,
key order, quoting and everything else stay byte for byte. Whether the result is a valid
patch is :func:`.edits.write_edit`'s to check (the engine's own rules), before writing.
"""
from __future__ import annotations

import re
from typing import Callable, Mapping

import yaml

from .edits import Span, span_tree, value_text
from .errors import Code, Diagnostic, Location, MreError
from .patch import ID_PATTERN

_ID = re.compile(rf"{ID_PATTERN}")
_PIN = r"[A-Za-z_][A-Za-z0-9_]*"
_LINK = re.compile(rf"\s*({ID_PATTERN})\.({_PIN})\s*->\s*({ID_PATTERN})\.({_PIN})\s*")
_PIN_REF = re.compile(rf"\s*({ID_PATTERN})\.({_PIN})\s*")
_Change = tuple[int, int, str]  # replace text[start:end] with the string


class _Patch:
    """A patch's text with the spans of its top-level sections, and the edits' shared steps."""

    def __init__(self, text: str, file: str | None, node: str | None = None):
        self.text, self.file, self.node = text, file, node
        try:
            self.root = span_tree(text)
        except (yaml.YAMLError, ValueError) as exc:
            raise self.refuse(f"the patch does not parse: {exc}") from None
        if self.root.kind != "map":
            raise self.refuse("the patch is not a mapping")

    def refuse(self, message: str, at: int | None = None, code: str = Code.BAD_ARGUMENT) -> MreError:
        line = self.text.count("\n", 0, at) + 1 if at is not None else None
        return MreError(Diagnostic(message, Location(self.file, line) if line else Location(self.file),
                                   node=self.node, code=code))

    def section(self, key: str) -> tuple[Span, Span] | None:
        return self.root.entry(key)

    def nodes(self) -> Span:
        found = self.section("nodes")
        if found is None or found[1].kind != "map":
            raise self.refuse("the patch has no nodes mapping")
        return found[1]

    def node_entry(self, node_id: str) -> tuple[Span, Span]:
        found = self.nodes().entry(node_id)
        if found is None:
            inner = " (a module's node: edit the module's own file)" if "/" in node_id else ""
            raise self.refuse(f"the patch has no node '{node_id}'{inner}")
        return found

    def new_id(self, node_id: str) -> None:
        if not isinstance(node_id, str) or not _ID.fullmatch(node_id):
            raise self.refuse(f"'{node_id}' is not a node id: a letter or _, then letters, digits, _ or -")
        if self.nodes().entry(node_id) is not None:
            raise self.refuse(f"the patch has a node '{node_id}' already")

    def links(self) -> list[tuple[Span, tuple[str, str, str, str] | None]]:
        """Each link item's span and its (src, src_pin, dst, dst_pin), None where it does not read."""
        found = self.section("links")
        if found is None or found[1].kind != "seq":
            return []
        out = []
        for item in found[1].items:
            match = _LINK.fullmatch(item.value) if item.kind == "scalar" and item.value is not None else None
            out.append((item, match.groups() if match else None))
        return out

    # -- text positions ---------------------------------------------------------------------
    def line_start(self, at: int) -> int:
        return self.text.rfind("\n", 0, at) + 1

    def line_end(self, at: int) -> int:
        """The start of the line after the one holding ``at`` (the end of the text on the last line)."""
        eol = self.text.find("\n", at)
        return len(self.text) if eol < 0 else eol + 1

    def content_end(self, span: Span) -> int:
        """Where a value's own characters end (a block collection's end mark is the next token's start)."""
        if not span.flow and span.kind == "map" and span.entries:
            return self.content_end(span.entries[-1][2])
        if not span.flow and span.kind == "seq" and span.items:
            return self.content_end(span.items[-1])
        end = span.end
        while end > span.start and self.text[end - 1] in " \t\r\n":  # a block scalar's line breaks
            end -= 1
        return end

    def entry_lines(self, key: Span, value: Span) -> tuple[int, int]:
        """The whole lines of a block mapping's entry (its key's line to its last value line)."""
        return self.line_start(key.start), self.line_end(self.content_end(value))

    def append_line(self, after: int, line: str) -> _Change:
        """Insert ``line`` as a line of its own after the line that holds ``after``."""
        at = self.line_end(after)
        lead = "\n" if at == len(self.text) and not self.text.endswith("\n") else ""
        return at, at, f"{lead}{line}\n"

    def apply(self, changes: list[_Change]) -> str:
        text = self.text
        for start, end, new in sorted(changes, key=lambda c: c[0], reverse=True):
            text = text[:start] + new + text[end:]
        return text


def _indent(patch: _Patch, at: int) -> int:
    return at - patch.line_start(at)


def add_node_text(text: str, node_id: str, type_name: str, at: tuple[float, float] | None = None,
                  links: Mapping[str, str] | None = None, file: str | None = None) -> str:
    """``text`` with a node ``node_id`` of type ``type_name`` (at ``at`` in the page's graph) and
    ``links`` into its inputs ({pin: "node.pin"}: a node whose inputs need a link comes with it)."""
    text = _added_node(text, node_id, type_name, at, file)
    for pin, source in (links or {}).items():
        match = _PIN_REF.fullmatch(source) if isinstance(source, str) else None
        if match is None:
            raise _Patch(text, file, node_id).refuse(f"a link into {node_id}.{pin} comes from node.pin, "
                                                     f"not {source!r}")
        text = add_link_text(text, *match.groups(), node_id, pin, file)
    return text


def _added_node(text: str, node_id: str, type_name: str, at, file: str | None) -> str:
    patch = _Patch(text, file, node_id)
    patch.new_id(node_id)
    if not isinstance(type_name, str) or not type_name:
        raise patch.refuse("a new node names its type")
    body = f"type: {value_text(type_name)}"
    if at is not None:
        if not isinstance(at, (list, tuple)) or len(at) != 2 or not all(isinstance(v, (int, float)) for v in at):
            raise patch.refuse(f"a node's place is [x, y], not {at!r}")
        body += f", at: {value_text([round(float(v), 1) for v in at])}"
    entry = f"{node_id}: {{{body}}}"
    nodes = patch.nodes()
    if nodes.flow:
        if nodes.entries:
            end = nodes.entries[-1][2].end
            return patch.apply([(end, end, f", {entry}")])
        brace = text.index("{", nodes.start) + 1
        return patch.apply([(brace, brace, entry)])
    first_key = nodes.entries[0][1]
    return patch.apply([patch.append_line(patch.content_end(nodes), " " * _indent(patch, first_key.start) + entry)])


def remove_node_text(text: str, node_id: str, file: str | None = None) -> str:
    """``text`` without the node ``node_id`` and without the links from or into it."""
    patch = _Patch(text, file, node_id)
    key, value = patch.node_entry(node_id)
    nodes_key, nodes = patch.section("nodes")
    if len(nodes.entries) == 1:  # the last node: an empty mapping stays a mapping
        changes = [(nodes.start, nodes.end, "{}") if nodes.flow else
                   (nodes_key.end, patch.line_end(patch.content_end(nodes)), ": {}\n")]
    else:
        changes = [_remove_entry(patch, nodes, key, value)]
    cut = [item for item, link in patch.links() if link and node_id in (link[0], link[2])]
    changes += _remove_items(patch, cut)
    return patch.apply(changes)


def rename_node_text(text: str, old: str, new: str, file: str | None = None) -> str:
    """``text`` with node ``old`` called ``new``: its key, and every link, input and output naming it."""
    patch = _Patch(text, file, old)
    key, _ = patch.node_entry(old)
    patch.new_id(new)
    changes: list[_Change] = [(key.start, key.end, value_text(new))]
    for item, link in patch.links():
        if link and old in (link[0], link[2]):
            changes.append(_renamed(patch, item, _LINK, (1, 3), old, new))
    for section in ("inputs", "outputs"):
        found = patch.section(section)
        if found is None or found[1].kind != "map":
            continue
        for _, _, value in found[1].entries:
            for ref in (value.items if value.kind == "seq" else [value]):
                if ref.kind == "scalar" and ref.value is not None:
                    match = _PIN_REF.fullmatch(ref.value)
                    if match and match.group(1) == old:
                        changes.append(_renamed(patch, ref, _PIN_REF, (1,), old, new))
    return patch.apply(changes)


def add_link_text(text: str, src: str, src_pin: str, dst: str, dst_pin: str, file: str | None = None) -> str:
    """``text`` with the link ``src.src_pin -> dst.dst_pin`` after its last link; a link that
    drove that input before is replaced in its place (an input takes one link, as in vvvv)."""
    patch = _Patch(text, file, dst)
    link = f"{src}.{src_pin} -> {dst}.{dst_pin}"
    if not all(isinstance(v, str) for v in (src, src_pin, dst, dst_pin)) or not _LINK.fullmatch(link):
        raise patch.refuse(f"'{link}' is not a link: node.pin -> node.pin")
    existing = patch.links()
    if any(found == (src, src_pin, dst, dst_pin) for _, found in existing):
        raise patch.refuse(f"the patch has the link {link} already")
    for item, found in existing:
        if found is not None and found[2:] == (dst, dst_pin):
            return patch.apply([(item.start, item.end, link)])
    found = patch.section("links")
    if found is None:
        nodes = patch.section("nodes")
        after = patch.content_end(nodes[1]) if nodes is not None else len(text)
        return patch.apply([patch.append_line(after, f"links:\n  - {link}")])
    key, links = found
    if links.kind == "scalar" and links.value in ("", "~", "null"):  # `links:` with nothing after it
        return patch.apply([(key.end, links.end, f": [{link}]")]) if links.start == links.end else \
            patch.apply([(links.start, links.end, f"[{link}]")])
    if links.kind != "seq":
        raise patch.refuse("the patch's links is not a list", links.start)
    if links.flow:
        if links.items:
            end = links.items[-1].end
            return patch.apply([(end, end, f", {link}")])
        bracket = text.index("[", links.start) + 1
        return patch.apply([(bracket, bracket, link)])
    last = links.items[-1]
    dash = text.rfind("-", patch.line_start(links.items[0].start), links.items[0].start)
    return patch.apply([patch.append_line(patch.content_end(last), " " * _indent(patch, dash) + f"- {link}")])


def remove_link_text(text: str, src: str, src_pin: str, dst: str, dst_pin: str, file: str | None = None) -> str:
    """``text`` without the link ``src.src_pin -> dst.dst_pin``."""
    patch = _Patch(text, file, dst)
    cut = [item for item, link in patch.links() if link == (src, src_pin, dst, dst_pin)]
    if not cut:
        raise patch.refuse(f"the patch has no link {src}.{src_pin} -> {dst}.{dst_pin}")
    return patch.apply(_remove_items(patch, cut))


def _remove_entry(patch: _Patch, mapping: Span, key: Span, value: Span) -> _Change:
    """The change that takes one entry out of a mapping."""
    if not mapping.flow:
        start, end = patch.entry_lines(key, value)
        return start, end, ""
    keys = [k for _, k, _ in mapping.entries]
    i = keys.index(key)
    if i + 1 < len(keys):
        return key.start, keys[i + 1].start, ""  # the entry and the ", " after it
    if i > 0:
        return mapping.entries[i - 1][2].end, value.end, ""  # the ", " before it and the entry
    return key.start, value.end, ""


def _remove_items(patch: _Patch, cut: list[Span]) -> list[_Change]:
    """The changes that take items out of the links list (``links: []`` once none is left)."""
    if not cut:
        return []
    key, links = patch.section("links")
    if len(cut) == len(links.items):
        if links.flow:
            return [(links.start, links.end, "[]")]
        return [(key.end, patch.line_end(patch.content_end(links)), ": []\n")]
    if links.flow:
        kept = [patch.text[item.start:item.end] for item in links.items if item not in cut]
        return [(links.start, links.end, "[" + ", ".join(kept) + "]")]
    return [(patch.line_start(item.start), patch.line_end(patch.content_end(item)), "") for item in cut]


def _renamed(patch: _Patch, ref: Span, pattern: re.Pattern, groups: tuple[int, ...], old: str, new: str) -> _Change:
    """The change that renames node ``old`` in a link or pin reference: inside the quotes, only
    the name's characters change where the scalar is written as it reads (no escapes, no folding)."""
    raw = patch.text[ref.start:ref.end]
    quote = 1 if raw[:1] in "'\"" else 0
    inner = raw[quote:len(raw) - quote]
    if inner != ref.value:  # written with escapes or folded: the whole value is written again
        return ref.start, ref.end, value_text(_substitute(ref.value, pattern, groups, old, new))
    return ref.start + quote, ref.end - quote, _substitute(inner, pattern, groups, old, new)


def _substitute(value: str, pattern: re.Pattern, groups: tuple[int, ...], old: str, new: str) -> str:
    """``value`` (a link or pin reference) with the node names of ``groups`` that are ``old`` made ``new``."""
    match = pattern.fullmatch(value)
    out = value
    for g in sorted(groups, key=lambda g: -match.start(g)):
        if match.group(g) == old:
            out = out[:match.start(g)] + new + out[match.end(g):]
    return out


EDITS: dict[str, tuple[Callable[..., str], tuple[str, ...]]] = {
    "add_node": (add_node_text, ("node", "type", "at", "links")),
    "remove_node": (remove_node_text, ("node",)),
    "rename_node": (rename_node_text, ("node", "name")),
    "add_link": (add_link_text, ("src", "src_pin", "dst", "dst_pin")),
    "remove_link": (remove_link_text, ("src", "src_pin", "dst", "dst_pin")),
}  # the page's edits: what each is called and the fields it takes (strings; ``at`` [x, y] or null;
#    ``links`` {pin: "node.pin"} or null)
