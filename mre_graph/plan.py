"""Planning: which nodes a set of requested outputs needs, in which order, and who reads what.

A pure function of the graph and the request (no GL): the executor walks the plan,
as Filament's FrameGraph compiles before it executes.
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx

from typing import Any

from .declared import DeclareEnv, DeclaredFrame, Lifetime, gpu_outputs
from .errors import Code, MreError
from .graph import Graph, output_type

Link = tuple[str, str, str]  # (input pin, source node, source output pin)


@dataclass(frozen=True)
class Plan:
    """What one set of requested outputs needs."""

    order: tuple[str, ...]  # every needed node in the order the executor pulls them (see pull_order)
    inputs: dict[str, list[Link]]  # node -> links pulled before it runs
    lazy: dict[str, list[Link]]  # node -> links pulled only when the node's needs() asks
    delayed: dict[str, list[Link]]  # node -> links read at the end of the frame (FrameDelay)
    wanted: dict[str, frozenset[str]]  # node -> its outputs someone reads
    readers: dict[str, int]  # node -> how many undelayed links read it (its last reader frees it)
    held: frozenset[str]  # nodes whose outputs must outlive the frame (requested, delayed-read)
    volatile: frozenset[str]  # nodes that re-run every frame (time-dependent and downstream)
    requested: dict[str, tuple[str, str]]  # output name -> (node, pin)
    linked_types: dict[str, dict[str, str]]  # node -> input pin -> type name of what is linked


def make_plan(graph: Graph, requested: tuple[str, ...]) -> Plan:
    """The plan for the patch outputs named in ``requested`` (or ``NODE.PIN``: any node's output)."""
    outs = {}
    for name in requested:
        target = graph.outputs.get(name) or _node_output(graph, name)
        if target is None:
            raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(graph.outputs)})",
                           code=Code.UNKNOWN_OUTPUT)
        outs[name] = target
    sinks = {nid for nid, _ in outs.values()}
    demand = set(sinks)
    for nid in sinks:
        demand |= nx.ancestors(graph.full, nid)
    inputs: dict[str, list[Link]] = {}
    lazy: dict[str, list[Link]] = {}
    delayed: dict[str, list[Link]] = {}
    wanted: dict[str, set[str]] = {n: set() for n in demand}
    readers = dict.fromkeys(demand, 0)
    held = set(sinks)
    for nid in demand:
        node = graph.nodes[nid]
        eager, maybe, late = [], [], []
        for pin, (src, src_pin) in node.sources.items():
            wanted[src].add(src_pin)
            if pin in node.cls.delayed_inputs:
                late.append((pin, src, src_pin))
                held.add(src)
            else:
                (maybe if node.cls.pins.inputs[pin].lazy else eager).append((pin, src, src_pin))
                readers[src] += 1
        inputs[nid], lazy[nid], delayed[nid] = eager, maybe, late
    order = pull_order([nid for nid, _ in outs.values()], inputs, lazy, delayed)
    for nid, pin in outs.values():
        wanted[nid].add(pin)
    volatile = {n for n in demand if graph.nodes[n].cls.time_dependent}
    for nid in list(volatile):
        volatile |= nx.descendants(graph.full, nid) & demand
    linked = {nid: {pin: output_type(graph.nodes, *src).name for pin, src in graph.nodes[nid].sources.items()}
              for nid in order}
    return Plan(order, inputs, lazy, delayed, {k: frozenset(v) for k, v in wanted.items()}, readers,
                frozenset(held), frozenset(volatile), outs, linked)


def pull_order(sinks: list[str], inputs: dict[str, list[Link]], lazy: dict[str, list[Link]],
               delayed: dict[str, list[Link]]) -> tuple[str, ...]:
    """The order the executor runs nodes in, so that declared lifetimes are the run's: depth first
    from each requested node in turn, a node after its eager inputs (in pin order) and then its
    lazy ones; then, for each node so far (and each one added) that a FrameDelay reads late, what
    that delayed link needs. Topological; each input is made just before its first reader needs
    it, which keeps textures' lifetimes short."""
    order: list[str] = []
    seen: set[str] = set()

    def pull(root: str) -> None:
        stack = [(root, False)]
        while stack:
            nid, ready = stack.pop()
            if ready:
                order.append(nid)
            elif nid not in seen:
                seen.add(nid)
                stack.append((nid, True))
                stack += [(src, False) for _, src, _ in reversed(inputs[nid] + lazy[nid])]

    for nid in sinks:
        pull(nid)
    i = 0
    while i < len(order):  # the list grows while it is walked
        for _, src, _ in delayed[order[i]]:
            pull(src)
        i += 1
    return tuple(order)


def _node_output(graph: Graph, name: str) -> tuple[str, str] | None:
    """A request for any node's output written ``NODE.PIN`` (a module's inner nodes as
    ``instance/inner.pin``): how the sequence renderer asks for what feeds a node."""
    node, dot, pin = name.rpartition(".")
    g = graph.nodes.get(node) if dot else None
    return (node, pin) if g is not None and pin in g.cls.pins.outputs else None


def declare_plan(graph: Graph, plan: Plan, size: tuple[int, int]) -> DeclaredFrame:
    """Ask every node of ``plan`` for its texture outputs, in order, without GL (see the module).
    One slice per node: the first of its literal spreads, and of its inputs' declarations."""
    frame = DeclaredFrame(steps=len(plan.order))
    step = {nid: i for i, nid in enumerate(plan.order)}
    last = {nid: -1 for nid in plan.order}
    for nid in plan.order:
        for _, src, _ in plan.inputs[nid] + plan.lazy[nid]:
            last[src] = max(last[src], step[nid])
    for nid in plan.order:
        g = graph.nodes[nid]
        if not gpu_outputs(g.cls):
            continue
        pins, estimated = _plan_pins(g, frame)
        try:
            declared = g.cls(nid).declare(DeclareEnv(size, plan.linked_types[nid]), **pins)
        except Exception:  # a declaration that needs what only running can tell (an unknown value)
            continue
        for name, spec in (declared or {}).items():
            if spec is None or name not in plan.wanted[nid]:
                continue
            specs = spec if isinstance(spec, list) else [spec]
            held = nid in plan.held
            frame.lifetimes[(nid, name)] = Lifetime(nid, name, specs, step[nid],
                                                    frame.steps - 1 if held else max(last[nid], step[nid]),
                                                    held, estimated)
    return frame


def _plan_pins(g, frame: DeclaredFrame) -> tuple[dict[str, Any], bool]:
    """One slice of a node's pins at plan time: literals, linked textures' specs, and the defaults
    of pins linked to values not made yet (then the declaration is an estimate, as is any built on
    an estimate). Linked objects (scene, camera, light) read None."""
    pins: dict[str, Any] = {}
    estimated = False
    for name, decl in g.cls.pins.inputs.items():
        if name in g.sources:
            found = frame.lifetimes.get(g.sources[name])
            if found is not None:
                pins[name] = found.specs if decl.spread else found.specs[0]
                estimated |= found.estimated
                continue
            if not decl.type.literal:
                pins[name] = None
                continue
            estimated = True
        spread = g.values.get(name)
        if spread is None:
            pins[name] = None if decl.required else (decl.default_spread if decl.spread else decl.default)
        else:
            pins[name] = spread if decl.spread else spread[0]
    for name in g.cls.delayed_inputs:
        pins.pop(name, None)
    return pins, estimated
