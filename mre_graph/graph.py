"""From a parsed patch to a checked, flat node graph.

Modules are expanded in place (inner node ids become ``instance/inner``), pin
values are validated per node type, links are type-checked, and cycles that do
not pass through a delayed input (FrameDelay) are rejected.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import networkx as nx

from .cache import freeze
from .errors import Code, Diagnostic, Location, PatchError
from .node import Node
from .patch import LinkSpec, PatchSpec, load_patch_file
from .pins import ANY, Input, PinType
from .registry import Registry, unloaded_plugin_hint
from .yamlsrc import collector_paused


@dataclass
class GNode:
    """One node of the flat graph."""

    id: str
    cls: type[Node]
    values: dict[str, list]  # validated literal spread per input pin (defaults filled in)
    sources: dict[str, tuple[str, str]]  # input pin -> (source node id, output pin)
    loc: Location
    pin_locs: dict[str, Location]
    base_dir: Path
    converters: dict[str, Callable[[Any], Any]] = field(default_factory=dict)
    link_locs: dict[str, Location] = field(default_factory=dict)
    value_locators: dict[str, Callable[[tuple], Location]] = field(default_factory=dict)  # pin -> where inside

    def value_loc(self, pin: str, path: tuple = ()) -> Location:
        """Where a part of a pin's literal value lies (``path``: spread index, key), falling back to
        the pin's value; a single value written without a list is found without its index 0."""
        locate = self.value_locators.get(pin)
        base = self.pin_locs.get(pin) or self.loc
        if locate is None or not path:
            return base
        found = locate(path)
        if found == base and path[0] == 0 and len(path) > 1:
            found = locate(path[1:])
        return found

    def signature(self) -> tuple:
        """Everything that defines what this node computes, for diffing reloaded patches."""
        return (self.cls, freeze(self.values), tuple(sorted(self.sources.items())))


def is_module_path(type_name: str) -> bool:
    """Whether a node's ``type`` names a module file (rather than a type or module name)."""
    return type_name.endswith((".yaml", ".yml")) or "/" in type_name


def unknown_pin_message(cls: type[Node], pin: str) -> str:
    """The one wording of 'no such input pin', with the closest name and the list."""
    names = list(cls.pins.inputs)
    hint = difflib.get_close_matches(pin, names, n=1)
    more = f"did you mean '{hint[0]}'? " if hint else ""
    return f"{cls.type_name} has no input pin '{pin}' ({more}inputs: {', '.join(names) or 'none'})"


def output_type(nodes: dict[str, GNode], node_id: str, pin: str, _seen: frozenset = frozenset()) -> PinType:
    """The type an output pin gives: its declared type, or for ``like`` outputs the type of
    what is linked into the named input (``any`` when nothing is)."""
    node = nodes[node_id]
    decl = node.cls.pins.outputs[pin]
    if decl.like is None:
        return decl.type
    src = node.sources.get(decl.like)
    if src is None or (node_id, pin) in _seen:
        return ANY
    return output_type(nodes, src[0], src[1], _seen | {(node_id, pin)})


@dataclass
class Graph:
    """A validated patch: flat nodes, requested outputs and the evaluation order graphs."""

    nodes: dict[str, GNode]
    outputs: dict[str, tuple[str, str]]
    spec: PatchSpec
    dag: nx.DiGraph  # edges of undelayed links: evaluation order
    full: nx.DiGraph  # all links, delayed included: demand
    module_inputs: dict[str, dict[str, list[tuple[str, str]]]] = field(default_factory=dict)

    def output_type(self, node_id: str, pin: str) -> PinType:
        return output_type(self.nodes, node_id, pin)


@dataclass
class _Interface:
    """What a (module) patch exposes: inputs fan out to inner pins, outputs come from one."""

    inputs: dict[str, list[tuple[str, str]]]
    outputs: dict[str, tuple[str, str]]
    file: Path | None


@dataclass
class _FlatLink:
    src: tuple[str, str]
    dst: tuple[str, str]
    loc: Location
    depth: int  # module nesting depth of the patch that wrote the link (outer wins)
    text: str


class _Builder:
    def __init__(self, registry: Registry):
        self.registry = registry
        self.nodes: dict[str, GNode] = {}
        self.links: list[_FlatLink] = []
        self.errors: list[Diagnostic] = []
        self.module_inputs: dict[str, dict[str, list[tuple[str, str]]]] = {}

    # -- expansion ------------------------------------------------------------------------
    def expand(self, spec: PatchSpec, prefix: str, stack: tuple[Path, ...]) -> _Interface:
        local: dict[str, str | _Interface] = {}
        for node in spec.nodes.values():
            flat = prefix + node.id
            cls = self.registry.get(node.type)
            if cls is not None:
                local[node.id] = flat
                self._add_node(spec, node.id, flat, cls, node.values, node.loc)
                continue
            module_file = self._find_module(node.type, spec.base_dir)
            if module_file is None and is_module_path(node.type):
                self.errors.append(Diagnostic(f"module file not found: {node.type} (relative to {spec.base_dir})",
                                              spec.where("nodes", node.id, "type"), node=node.id,
                                              code=Code.FILE_NOT_FOUND))
                continue
            if module_file is None:
                hint = difflib.get_close_matches(node.type, self.registry.names(), n=1)
                more = unloaded_plugin_hint(node.type, spec.base_dir) or \
                    (f" (did you mean '{hint[0]}'?)" if hint else " (see `mre nodes`)")
                self.errors.append(Diagnostic(f"unknown node type '{node.type}'{more}",
                                              spec.where("nodes", node.id, "type"), node=node.id,
                                              code=Code.UNKNOWN_NODE_TYPE))
                continue
            if module_file in stack:
                chain = " -> ".join(p.name for p in (*stack, module_file))
                self.errors.append(Diagnostic(f"module includes itself: {chain}",
                                              spec.where("nodes", node.id, "type"), node=node.id,
                                              code=Code.MODULE_RECURSION))
                continue
            try:
                module = load_patch_file(module_file)
            except PatchError as exc:
                self.errors.extend(exc.diagnostics)
                continue
            self.errors.extend(module.errors)
            iface = self.expand(module, flat + "/", (*stack, module_file))
            local[node.id] = iface
            self.module_inputs[flat] = iface.inputs
            self._set_module_values(spec, node.id, iface, node.values)

        depth = len(stack)
        for link in spec.links:
            src = self._resolve_src(spec, local, link)
            dsts = self._resolve_dst(spec, local, link)
            if src is not None:
                for dst in dsts:
                    self.links.append(_FlatLink(src, dst, link.loc, depth, str(link)))

        inputs: dict[str, list[tuple[str, str]]] = {}
        for name, refs in spec.inputs.items():
            targets = []
            for ref in refs:
                targets += self._resolve_ref_in(spec, local, ref.node, ref.pin, ref.loc, f"exposed input '{name}'")
            inputs[name] = targets
        outputs = {}
        for name, ref in spec.outputs.items():
            src = self._resolve_ref_out(spec, local, ref.node, ref.pin, ref.loc, f"output '{name}'")
            if src is not None:
                outputs[name] = src
        return _Interface(inputs, outputs, spec.file)

    def _find_module(self, type_name: str, base_dir: Path) -> Path | None:
        if is_module_path(type_name):
            candidate = (base_dir / type_name)
            return candidate.resolve() if candidate.is_file() else None
        found = self.registry.find_module(type_name)
        return found.resolve() if found else None

    def _add_node(self, spec: PatchSpec, local_id: str, flat: str, cls: type[Node],
                  raw: dict[str, Any], loc: Location) -> None:
        values: dict[str, list] = {}
        pin_locs: dict[str, Location] = {}
        locators: dict[str, Callable[[tuple], Location]] = {}
        for pin, value in raw.items():
            where = spec.where("nodes", local_id, pin)
            decl = cls.pins.inputs.get(pin)
            if decl is None:
                self.errors.append(Diagnostic(self._unknown_pin(cls, pin), spec.where("nodes", local_id, pin, key=True),
                                              node=flat, pin=pin, code=Code.UNKNOWN_PIN))
                continue
            locate = _locator(spec, local_id, pin)
            spread = self._validate(decl, value, spec.base_dir, where, flat, pin, locate)
            if spread is not None:
                values[pin] = spread
                pin_locs[pin] = where
                locators[pin] = locate
        for pin, decl in cls.pins.inputs.items():
            if pin not in values and not decl.required:
                values[pin] = decl.default_spread
        self.nodes[flat] = GNode(flat, cls, values, {}, loc, pin_locs, spec.base_dir, value_locators=locators)

    def _validate(self, decl: Input, value: Any, base_dir: Path, where: Location, node: str, pin: str,
                  where_path: Callable[[tuple], Location] | None = None) -> list | None:
        try:
            return decl.validate_literal(value, base_dir)
        except ValueError as exc:
            inner = getattr(exc, "path", ())
            if inner and where_path is not None:
                where = where_path(inner)
            self.errors.append(Diagnostic(str(exc), where, node=node, pin=pin, code=Code.BAD_VALUE))
            return None

    def _unknown_pin(self, cls: type[Node], pin: str) -> str:
        return unknown_pin_message(cls, pin)

    def _set_module_values(self, spec: PatchSpec, local_id: str, iface: _Interface, raw: dict[str, Any]) -> None:
        for pin, value in raw.items():
            targets = iface.inputs.get(pin)
            if targets is None:
                names = ", ".join(iface.inputs) or "none"
                self.errors.append(Diagnostic(f"module {iface.file.name if iface.file else ''} has no exposed input "
                                              f"'{pin}' (exposed: {names})",
                                              spec.where("nodes", local_id, pin, key=True), node=local_id, pin=pin,
                                              code=Code.UNKNOWN_PIN))
                continue
            where = spec.where("nodes", local_id, pin)
            for flat, inner_pin in targets:
                node = self.nodes[flat]
                spread = self._validate(node.cls.pins.inputs[inner_pin], value, spec.base_dir, where, local_id, pin)
                if spread is not None:
                    node.values[inner_pin] = spread
                    node.pin_locs[inner_pin] = where
                    node.value_locators[inner_pin] = _locator(spec, local_id, pin)

    # -- pin references ----------------------------------------------------------------------
    def _resolve_src(self, spec: PatchSpec, local, link: LinkSpec) -> tuple[str, str] | None:
        return self._resolve_ref_out(spec, local, link.src, link.src_pin, link.loc, f"link '{link}'")

    def _resolve_dst(self, spec: PatchSpec, local, link: LinkSpec) -> list[tuple[str, str]]:
        return self._resolve_ref_in(spec, local, link.dst, link.dst_pin, link.loc, f"link '{link}'")

    def _resolve_ref_out(self, spec, local, node_id, pin, loc, what) -> tuple[str, str] | None:
        target = self._local(spec, local, node_id, loc, what)
        if target is None:
            return None
        if isinstance(target, _Interface):
            if pin not in target.outputs:
                self.errors.append(Diagnostic(f"{what}: module has no output '{pin}' "
                                              f"(outputs: {', '.join(target.outputs) or 'none'})", loc,
                                              node=node_id, pin=pin, code=Code.UNKNOWN_PIN))
                return None
            return target.outputs[pin]
        cls = self.nodes[target].cls
        if pin not in cls.pins.outputs:
            names = ", ".join(cls.pins.outputs) or "none"
            kind = " (that is an input pin)" if pin in cls.pins.inputs else ""
            self.errors.append(Diagnostic(f"{what}: {cls.type_name} has no output pin '{pin}'{kind} "
                                          f"(outputs: {names})", loc, node=node_id, pin=pin,
                                          code=Code.UNKNOWN_PIN))
            return None
        return (target, pin)

    def _resolve_ref_in(self, spec, local, node_id, pin, loc, what) -> list[tuple[str, str]]:
        target = self._local(spec, local, node_id, loc, what)
        if target is None:
            return []
        if isinstance(target, _Interface):
            if pin not in target.inputs:
                self.errors.append(Diagnostic(f"{what}: module has no exposed input '{pin}' "
                                              f"(exposed: {', '.join(target.inputs) or 'none'})", loc,
                                              node=node_id, pin=pin, code=Code.UNKNOWN_PIN))
                return []
            return target.inputs[pin]
        cls = self.nodes[target].cls
        if pin not in cls.pins.inputs:
            kind = " (that is an output pin)" if pin in cls.pins.outputs else ""
            self.errors.append(Diagnostic(f"{what}: {self._unknown_pin(cls, pin)}{kind}", loc, node=node_id, pin=pin,
                                          code=Code.UNKNOWN_PIN))
            return []
        return [(target, pin)]

    def _local(self, spec, local, node_id, loc, what):
        if node_id in local:
            return local[node_id]
        if node_id in spec.nodes:
            return None  # the node itself failed; its error is already reported
        hint = difflib.get_close_matches(node_id, list(spec.nodes), n=1)
        more = f" (did you mean '{hint[0]}'?)" if hint else ""
        self.errors.append(Diagnostic(f"{what}: no node '{node_id}' in this patch{more}", loc, code=Code.UNKNOWN_NODE))
        return None

    # -- checks -------------------------------------------------------------------------------
    def attach_links(self) -> None:
        chosen: dict[tuple[str, str], _FlatLink] = {}
        for link in self.links:
            prev = chosen.get(link.dst)
            if prev is None or link.depth < prev.depth:
                chosen[link.dst] = link
            elif link.depth == prev.depth:
                self.errors.append(Diagnostic(
                    f"input '{link.dst[1]}' of '{link.dst[0]}' is linked twice: '{prev.text}' "
                    f"(line {prev.loc.line}) and '{link.text}'", link.loc, node=link.dst[0], pin=link.dst[1],
                    code=Code.LINKED_TWICE))
        for (dst, pin), link in chosen.items():
            self.nodes[dst].sources[pin] = link.src
            self.nodes[dst].link_locs[pin] = link.loc
        for (dst, pin), link in chosen.items():
            decl = self.nodes[dst].cls.pins.inputs[pin]
            src_type = output_type(self.nodes, *link.src)
            if not decl.type.accepts(src_type):
                self.errors.append(Diagnostic(
                    f"type mismatch in link '{link.text}': {link.src[0]}.{link.src[1]} gives {src_type.name}, "
                    f"{dst}.{pin} takes {decl.type.name}", link.loc, node=dst, pin=pin, code=Code.TYPE_MISMATCH))
            elif src_type.name != decl.type.name and src_type is not ANY and decl.type is not ANY:
                self.nodes[dst].converters[pin] = _converter(decl.type, src_type)

    def check_required(self) -> None:
        for node in self.nodes.values():
            for pin, decl in node.cls.pins.inputs.items():
                if decl.required and pin not in node.values and pin not in node.sources:
                    self.errors.append(Diagnostic(f"required input has no value and no link ({decl.describe()})",
                                                  node.loc, node=node.id, pin=pin, code=Code.MISSING_INPUT))


def _locator(spec: PatchSpec, local_id: str, pin: str) -> Callable[[tuple], Location]:
    """Where a part (spread index, key) of a pin's value written in ``spec`` lies."""
    return lambda inner: spec.where("nodes", local_id, pin, *inner)


def _converter(dst: PinType, src: PinType) -> Callable[[Any], Any]:
    return lambda value: dst.coerce(value, src)


def build_graph(spec: PatchSpec, registry: Registry) -> Graph:
    """Expand modules, validate pins and links, and order the nodes. Raises PatchError with all
    problems at once (a cycle among them)."""
    with collector_paused():  # a large patch's validated values: many objects, none garbage
        return _build_graph(spec, registry)


def _build_graph(spec: PatchSpec, registry: Registry) -> Graph:
    builder = _Builder(registry)
    builder.errors.extend(spec.errors)
    root = builder.expand(spec, "", (spec.file.resolve(),) if spec.file else ())
    builder.attach_links()
    builder.check_required()
    if not spec.outputs:
        builder.errors.append(Diagnostic("the patch has no outputs: add 'outputs: {image: node.pin}'",
                                         spec.where(()), code=Code.NO_OUTPUTS))
    dag, full = _order_graphs(builder.nodes)
    builder.errors += _cycles(dag, builder.nodes)
    if builder.errors:
        raise PatchError(*builder.errors)
    return Graph(builder.nodes, root.outputs, spec, dag, full, builder.module_inputs)


def _order_graphs(nodes: dict[str, GNode]) -> tuple[nx.DiGraph, nx.DiGraph]:
    """The evaluation-order graph (undelayed links) and the demand graph (all links)."""
    dag, full = nx.DiGraph(), nx.DiGraph()
    dag.add_nodes_from(nodes)
    full.add_nodes_from(nodes)
    for node in nodes.values():
        for pin, (src, _) in node.sources.items():
            full.add_edge(src, node.id)
            if pin not in node.cls.delayed_inputs:
                dag.add_edge(src, node.id)
    return dag, full


def _cycles(dag: nx.DiGraph, nodes: dict[str, GNode]) -> list[Diagnostic]:
    """One problem per cycle that does not pass through a FrameDelay."""
    problems = []
    for component in nx.strongly_connected_components(dag):
        if len(component) == 1 and not dag.has_edge(*(2 * tuple(component))):
            continue
        cycle = nx.find_cycle(dag.subgraph(component))
        path = " -> ".join(a for a, _ in cycle) + f" -> {cycle[0][0]}"
        first = nodes[cycle[0][1]]
        pin = next(p for p, (src, _) in first.sources.items() if src == cycle[0][0])
        problems.append(Diagnostic(f"cycle: {path} (break feedback loops with a FrameDelay node)",
                                   first.link_locs[pin], node=first.id, pin=pin, code=Code.CYCLE))
    return problems
