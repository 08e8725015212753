"""Demand-driven, dirty-tracking evaluation of a node graph.

Per frame only the ancestors of the requested outputs run, in topological
order, and of those only the dirty ones: a pin changed, an upstream output
changed, a file the node read changed, or the node depends on time. Clean nodes
keep their cached outputs. Outputs of nodes that re-run every frame anyway
(time-dependent ones and everything downstream) are transient: they return to
the texture pool as soon as their last consumer of the frame has run.
"""
from __future__ import annotations

import os
import sys
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from .errors import Diagnostic, MreError, NodeError, PinError
from .gl.gpu import GPU
from .gl.textures import Texture, TexturePool
from .graph import GNode, Graph
from .node import EvalContext, Node


@dataclass
class NodeState:
    g: GNode
    node: Node
    outputs: dict[str, list] | None = None
    dirty: bool = True
    files: dict[Path, tuple[int, int]] = field(default_factory=dict)
    shader_base: Path | None = None
    lazy_pulled: frozenset = frozenset()  # lazy inputs the last run read


@dataclass
class Plan:
    """What one set of requested outputs needs, in order (cached per request)."""

    order: list[str]
    inputs: dict[str, list[tuple[str, str, str]]]  # node -> [(pin, src node, src pin)] pulled first
    lazy: dict[str, list[tuple[str, str, str]]]  # node -> inputs pulled only if node.needs() says so
    delayed: dict[str, list[tuple[str, str, str]]]  # node -> delayed inputs
    wanted: dict[str, frozenset[str]]
    consumers: dict[str, int]  # undelayed consumer edges per node in this plan
    held: set[str]  # outputs needed at the end of the frame (requested or delayed-read)
    volatile: set[str]
    requested: dict[str, tuple[str, str]]
    linked_types: dict[str, dict[str, str]]


@dataclass
class _Frame:
    """Book-keeping of one evaluation."""

    plan: Plan
    frame: int
    seconds: float
    fps: float
    remaining: dict[str, int]  # readers of each node still to run this frame
    done: set[str] = field(default_factory=set)
    changed: set[str] = field(default_factory=set)
    ran: list[str] = field(default_factory=list)
    times: dict[str, float] = field(default_factory=dict)
    stamps: dict[Path, tuple[int, int]] = field(default_factory=dict)
    lazy_pulled: dict[str, frozenset] = field(default_factory=dict)


@dataclass
class FrameStats:
    """What one evaluation did."""

    frame: int
    ran: list[str]
    cached: int
    times_ms: dict[str, float]
    timing: str
    total_ms: float
    texture_bytes: dict[str, int]

    def to_dict(self) -> dict:
        return {"frame": self.frame, "ran": self.ran, "cached": self.cached,
                "times_ms": {k: round(v, 4) for k, v in self.times_ms.items()},
                "timing": self.timing, "total_ms": round(self.total_ms, 4), "texture_bytes": self.texture_bytes}


class Scheduler:
    """Evaluates a Graph frame by frame on one GPU."""

    def __init__(self, graph: Graph, gpu: GPU, size: tuple[int, int] | None = None, profile: bool = False,
                 pass_mode: str | None = None):
        self.gpu = gpu
        self.pass_mode = pass_mode or gpu.pass_mode
        self.pool = TexturePool(gpu.ctx)  # this session's textures (its stats count only these)
        self.size = tuple(size or graph.spec.settings.size)
        self.profile = profile
        self.graph = graph
        self.states: dict[str, NodeState] = {}
        self._plans: dict[tuple[str, ...], Plan] = {}
        self.stats: FrameStats | None = None
        self.observer = None  # called as observer(node_id, outputs) after each node runs
        self._adopt(graph, {})

    # -- graph changes -------------------------------------------------------------------------
    def _adopt(self, graph: Graph, old: dict[str, NodeState]) -> None:
        states = {}
        for nid, g in graph.nodes.items():
            prev = old.pop(nid, None)
            if prev is not None and prev.g.signature() == g.signature():
                prev.g = g
                states[nid] = prev
            else:
                if prev is not None:
                    self._drop(prev)
                states[nid] = NodeState(g, g.cls(nid), shader_base=_class_dir(g.cls))
        for prev in old.values():
            self._drop(prev)
        self.states = states
        self.graph = graph
        self._plans.clear()

    def reload(self, graph: Graph) -> None:
        """Swap in a new version of the patch; unchanged nodes keep their caches."""
        self._adopt(graph, dict(self.states))

    def _drop(self, st: NodeState) -> None:
        self._release_outputs(st)
        st.node.release()

    def set_size(self, size: tuple[int, int]) -> None:
        if tuple(size) != self.size:
            self.size = tuple(size)
            for st in self.states.values():
                st.dirty = True

    def set_pin(self, node_id: str, pin: str, value: Any, where: str = "") -> bool:
        """Set a literal pin value (validated). Returns whether anything changed."""
        targets = self._pin_targets(node_id, pin, where)
        changed = False
        for nid, inner_pin in targets:
            st = self.states[nid]
            if inner_pin in st.g.sources:
                src, src_pin = st.g.sources[inner_pin]
                raise MreError(f"{where + ': ' if where else ''}pin '{node_id}.{pin}' is linked from "
                               f"{src}.{src_pin}; the link wins over a value")
            decl = st.g.cls.pins.inputs[inner_pin]
            try:
                spread = decl.validate_spread(value)
            except ValueError as exc:
                raise MreError(Diagnostic(str(exc), None, node=node_id, pin=pin)) from None
            if decl.type.name == "path":
                spread = [str((st.g.base_dir / v).resolve()) for v in spread]
            if not _values_equal(st.g.values.get(inner_pin), spread):
                st.g.values[inner_pin] = spread
                st.dirty = True
                changed = True
        return changed

    def _pin_targets(self, node_id: str, pin: str, where: str) -> list[tuple[str, str]]:
        prefix = f"{where}: " if where else ""
        if node_id in self.graph.module_inputs:
            exposed = self.graph.module_inputs[node_id]
            if pin not in exposed:
                raise MreError(f"{prefix}module '{node_id}' has no exposed input '{pin}' "
                               f"(exposed: {', '.join(exposed) or 'none'})")
            return exposed[pin]
        st = self.states.get(node_id)
        if st is None:
            raise MreError(f"{prefix}no node '{node_id}' in the patch")
        if pin not in st.g.cls.pins.inputs:
            raise MreError(f"{prefix}node '{node_id}' ({st.g.cls.type_name}) has no input pin '{pin}' "
                           f"(inputs: {', '.join(st.g.cls.pins.inputs)})")
        return [(node_id, pin)]

    def invalidate(self) -> None:
        """Mark every node dirty (benchmarks: time a fully dirty frame)."""
        for st in self.states.values():
            st.dirty = True

    # -- planning -------------------------------------------------------------------------------
    def plan(self, requested: tuple[str, ...]) -> Plan:
        plan = self._plans.get(requested)
        if plan is not None:
            return plan
        outs = {}
        for name in requested:
            if name not in self.graph.outputs:
                raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(self.graph.outputs)})")
            outs[name] = self.graph.outputs[name]
        sinks = {nid for nid, _ in outs.values()}
        demand = set(sinks)
        for nid in sinks:
            demand |= nx.ancestors(self.graph.full, nid)
        order = [n for n in nx.lexicographical_topological_sort(self.graph.dag) if n in demand]
        inputs, lazy, delayed = {}, {}, {}
        wanted: dict[str, set[str]] = {n: set() for n in demand}
        consumers = dict.fromkeys(demand, 0)
        held = set(sinks)
        for nid in order:
            g = self.graph.nodes[nid]
            eager, maybe, late = [], [], []
            for pin, (src, src_pin) in g.sources.items():
                wanted[src].add(src_pin)
                if pin in g.cls.delayed_inputs:
                    late.append((pin, src, src_pin))
                    held.add(src)
                else:
                    (maybe if g.cls.pins.inputs[pin].lazy else eager).append((pin, src, src_pin))
                    consumers[src] += 1
            inputs[nid], lazy[nid], delayed[nid] = eager, maybe, late
        for nid, pin in outs.values():
            wanted[nid].add(pin)
        volatile = {n for n in demand if self.graph.nodes[n].cls.time_dependent}
        for nid in list(volatile):
            volatile |= nx.descendants(self.graph.full, nid) & demand
        linked = {nid: {pin: self.graph.output_type(*src).name for pin, src in self.graph.nodes[nid].sources.items()}
                  for nid in order}
        plan = Plan(order, inputs, lazy, delayed, {k: frozenset(v) for k, v in wanted.items()},
                    consumers, held, volatile, outs, linked)
        self._plans[requested] = plan
        return plan

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate(self, requested: tuple[str, ...], frame: int = 0, seconds: float | None = None) -> dict[str, list]:
        """Run one frame; returns each requested output's spread (textures stay owned by the cache).

        Nodes are pulled from the requested outputs, inputs first (as vvvv evaluates);
        lazy inputs are pulled only when their node's ``needs`` asks for them.
        Call :meth:`finish_frame` once the caller is done with the returned values.
        """
        plan = self.plan(tuple(requested))
        fps = self.graph.spec.settings.fps
        f = _Frame(plan, frame, frame / fps if seconds is None else seconds, fps, dict(plan.consumers))
        start = _time.perf_counter()
        pool = self.gpu.pool = self.pool  # nodes allocate through the GPU: point it at this session's pool
        allocated_before = pool.allocated_bytes
        pool.reset_peak()
        for nid, _ in plan.requested.values():
            self._pull(nid, f)
        for nid in [n for n in plan.order if n in f.done and plan.delayed[n]]:
            for _, src, _ in plan.delayed[nid]:  # what FrameDelays latch at the end of the frame
                self._pull(src, f)
        results = {name: self.states[nid].outputs[pin] for name, (nid, pin) in plan.requested.items()}
        self._pending = f
        self.stats = FrameStats(frame, f.ran, len(plan.order) - len(f.ran), f.times,
                                self.gpu.timer_kind if self.profile else "cpu-submit",
                                (_time.perf_counter() - start) * 1e3,
                                {"live": pool.live_bytes, "pooled": pool.allocated_bytes,
                                 "peak": pool.peak_bytes,
                                 "new": max(0, pool.allocated_bytes - allocated_before)})
        return results

    def _pull(self, root: str, f: "_Frame") -> None:
        """Evaluate ``root`` and what it needs, depth first without recursion."""
        plan = f.plan
        stack = [(root, 0)]
        while stack:
            nid, phase = stack.pop()
            if phase == 0:  # first visit: its eager inputs go first
                if nid in f.done:
                    continue
                f.done.add(nid)
                stack.append((nid, 1))
                stack += [(src, 0) for _, src, _ in reversed(plan.inputs[nid]) if src not in f.done]
            elif phase == 1:  # eager inputs are ready: decide which lazy inputs to pull
                pulled = self._needed_lazy(nid, f) if plan.lazy[nid] else ()
                f.lazy_pulled[nid] = pulled
                stack.append((nid, 2))
                stack += [(src, 0) for pin, src, _ in plan.lazy[nid] if pin in pulled and src not in f.done]
            else:
                self._visit(nid, f)

    def _needed_lazy(self, nid: str, f: "_Frame") -> frozenset[str]:
        st = self.states[nid]
        args = self._args(st, f.plan, frozenset())
        ctx = self._context(st, f, set())
        try:
            needed = frozenset(st.node.needs(ctx, args))
        except PinError as exc:
            raise NodeError(Diagnostic(exc.message, st.g.pin_locs.get(exc.pin) or st.g.loc, node=nid,
                                       pin=exc.pin)) from exc
        for pin, src, _ in f.plan.lazy[nid]:
            if pin not in needed:
                self._consumed(src, f)  # this link is not read this frame
        return needed

    def _visit(self, nid: str, f: "_Frame") -> None:
        plan, st = f.plan, self.states[nid]
        pulled = f.lazy_pulled.get(nid, ())
        sources = [src for _, src, _ in plan.inputs[nid]] + \
                  [src for pin, src, _ in plan.lazy[nid] if pin in pulled]
        if (st.dirty or st.outputs is None or st.g.cls.time_dependent or st.lazy_pulled != pulled
                or not plan.wanted[nid] <= st.outputs.keys()
                or any(src in f.changed for src in sources)
                or (st.files and _files_changed(st.files, f.stamps))):
            t0 = _time.perf_counter()
            if self._run_node(st, f, pulled):
                f.changed.add(nid)
            st.lazy_pulled = pulled
            f.ran.append(nid)
            if self.observer is not None:
                self.observer(nid, st.outputs)
            if nid not in f.times:
                f.times[nid] = (_time.perf_counter() - t0) * 1e3
        for src in sources:
            self._consumed(src, f)

    def _consumed(self, src: str, f: "_Frame") -> None:
        """One reader of ``src`` is done; transient outputs go back to the pool after the last."""
        f.remaining[src] -= 1
        if f.remaining[src] == 0 and src in f.plan.volatile and src not in f.plan.held:
            self._release_transient(self.states[src])

    def finish_frame(self) -> None:
        """Latch delayed inputs (FrameDelay), drop transient outputs and age the pool."""
        f = self._pending
        plan = f.plan
        for nid in plan.order:
            late = plan.delayed[nid]
            if not late or nid not in f.done:
                continue
            st = self.states[nid]
            values = {pin: self.states[src].outputs[src_pin] for pin, src, src_pin in late}
            st.node.latch(**values)
            if any(src in f.changed for _, src, _ in late):
                st.dirty = True
        for nid in plan.volatile:
            self._release_transient(self.states[nid])
        self.pool.end_frame()

    def _args(self, st: NodeState, plan: Plan, lazy_pulled) -> dict[str, list]:
        """Each input pin's spread: linked values (converted) or literals; unpulled lazy links give None."""
        g = st.g
        args: dict[str, list] = dict(g.values)
        for pin, src, src_pin in plan.inputs[g.id] + [x for x in plan.lazy[g.id] if x[0] in lazy_pulled]:
            spread = self.states[src].outputs[src_pin]
            conv = g.converters.get(pin)
            args[pin] = [conv(v) for v in spread] if conv else spread
        for pin, _, _ in plan.lazy[g.id]:
            if pin not in lazy_pulled:
                args[pin] = [None]
        for pin in g.cls.delayed_inputs:
            args.pop(pin, None)
        return args

    def _context(self, st: NodeState, f: "_Frame", files: set[Path]) -> EvalContext:
        g = st.g
        return EvalContext(self.gpu, g.id, g.base_dir, f.frame, f.seconds, f.fps, self.size,
                           f.plan.wanted[g.id], files, st.shader_base, f.plan.linked_types[g.id], self.pass_mode)

    def _run_node(self, st: NodeState, f: "_Frame", lazy_pulled) -> bool:
        g = st.g
        times = f.times
        files: set[Path] = set()
        ctx = self._context(st, f, files)
        args = self._args(st, f.plan, lazy_pulled)
        for pin, decl in g.cls.pins.inputs.items():
            if decl.type.name == "path" and pin in args:
                files.update(Path(p) for p in args[pin] if p)
        previous = st.outputs
        self._release_outputs(st)  # before evaluating, so that the pool can hand the textures back
        self.gpu.recording = files
        query = None
        if self.profile:
            if self.gpu.timer_kind == "gpu-query":
                query = self.gpu.ctx.query(time=True)
                query.__enter__()
            else:
                self.gpu.finish()
                t0 = _time.perf_counter()
        try:
            outputs = self._evaluate_tracked(st, ctx, args)
        except PinError as exc:
            loc = g.link_locs.get(exc.pin) or g.pin_locs.get(exc.pin) or g.loc
            raise NodeError(Diagnostic(exc.message, loc, node=g.id, pin=exc.pin)) from exc
        except MreError as exc:
            raise type(exc)(*[replace(d, node=g.id) if d.node is None else d
                              for d in exc.diagnostics]) from exc
        except Exception as exc:
            raise NodeError(Diagnostic(f"internal error in {g.cls.type_name}: {type(exc).__name__}: {exc}",
                                       g.loc, node=g.id)) from exc
        finally:
            self.gpu.recording = None
            if query is not None:
                query.__exit__(None, None, None)
        if self.profile:
            if query is not None:
                times[g.id] = query.elapsed / 1e6
            else:
                self.gpu.finish()
                times[g.id] = (_time.perf_counter() - t0) * 1e3
        st.files = {p: _stamp(p) for p in files}
        changed = not (previous is not None and not _has_objects(outputs)
                       and previous.keys() == outputs.keys()
                       and all(_values_equal(previous[k], v) for k, v in outputs.items()))
        st.outputs = outputs
        st.dirty = False
        return changed

    def _evaluate_tracked(self, st: NodeState, ctx: EvalContext, args: dict[str, list]) -> dict[str, list]:
        """Evaluate; if the node fails, hand back every texture it acquired (no leaks)."""
        acquired: list[Texture] = []
        self.pool.tracking = acquired
        try:
            return self._evaluate_slices(st, ctx, args)
        except BaseException:
            for tex in {id(t): t for t in acquired}.values():
                if tex.refs > 0:
                    tex.refs = 1
                    tex.release()
            raise
        finally:
            self.pool.tracking = None

    def _evaluate_slices(self, st: NodeState, ctx: EvalContext, args: dict[str, list]) -> dict[str, list]:
        g = st.g
        decls = g.cls.pins.inputs
        sliced = [len(v) for k, v in args.items() if not decls[k].spread]
        count = (0 if min(sliced) == 0 else max(sliced)) if sliced else 1
        out_decls = g.cls.pins.outputs
        results: dict[str, list] = {name: [] for name in out_decls}
        for i in range(count):
            kwargs = {k: (v if decls[k].spread else v[i % len(v)]) for k, v in args.items()}
            value = st.node.evaluate(ctx, **kwargs)
            if not isinstance(value, dict):
                if len(out_decls) != 1:
                    raise TypeError(f"evaluate must return a dict of outputs {list(out_decls)}")
                value = {next(iter(out_decls)): value}
            for name, v in value.items():
                if name not in out_decls:
                    raise TypeError(f"evaluate returned unknown output '{name}'")
                if out_decls[name].spread:
                    results[name].extend(v)
                else:
                    results[name].append(v)
        for name in list(results):
            if name not in ctx.wanted:
                for v in results.pop(name):
                    if isinstance(v, Texture):
                        v.release()
            elif count and not results[name]:
                raise TypeError(f"evaluate did not produce output '{name}'")
        return results

    def _release_transient(self, st: NodeState) -> None:
        """Give a re-run-every-frame node's textures back; small value outputs stay cached."""
        if st.outputs is not None and any(isinstance(v, Texture) for s in st.outputs.values() for v in s):
            self._release_outputs(st)

    def _release_outputs(self, st: NodeState) -> None:
        if st.outputs is None:
            return
        for spread in st.outputs.values():
            for value in spread:
                if isinstance(value, Texture):
                    value.release()
        st.outputs = None

    def close(self) -> None:
        for st in self.states.values():
            self._drop(st)
        self.states.clear()
        self.pool.clear()


def _class_dir(cls: type) -> Path | None:
    module = sys.modules.get(cls.__module__)
    file = getattr(module, "__file__", None)
    return Path(file).parent if file else None


def _stamp(path: Path) -> tuple[int, int]:
    try:
        st = os.stat(path)
        return (st.st_mtime_ns, st.st_size)
    except OSError:
        return (0, -1)


def _files_changed(files: dict[Path, tuple[int, int]], seen: dict[Path, tuple[int, int]]) -> bool:
    for path, stamp in files.items():
        now = seen.get(path)
        if now is None:
            now = seen[path] = _stamp(path)
        if now != stamp:
            return True
    return False


def _has_objects(outputs: dict[str, list]) -> bool:
    return any(not isinstance(v, (bool, int, float, str, tuple, np.ndarray)) and v is not None
               for spread in outputs.values() for v in spread)


def _values_equal(a: Any, b: Any) -> bool:
    if a is b:
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape \
            and bool(np.array_equal(a, b))
    if isinstance(a, (bool, int, float, str, tuple)) and type(a) is type(b):
        return a == b
    return False
