"""Execution: walk a plan frame by frame, running only the nodes whose outputs are stale.

Per frame the requested outputs are pulled, inputs first (as vvvv evaluates); lazy
inputs only when their node's ``needs`` asks. Whether a node re-runs is one
decision (:func:`mre_graph.cache.stale_reason`). Outputs of nodes that re-run
every frame anyway (time-dependent ones and everything downstream) are transient:
they return to the texture pool as soon as their last reader of the frame ran.
"""
from __future__ import annotations

import sys
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from .cache import FrameStamps, Stamp, outputs_unchanged, stale_reason, values_equal
from .context import EvalContext, NodeRecord, NodeResources
from .declared import DeclareEnv, check_outputs, gpu_outputs
from .errors import Code, Diagnostic, MreError, NodeBug, NodeError, PinError, did_you_mean
from .gl.gpu import GPU
from .gl.shaders import ShaderLibrary
from .gl.textures import MemoryPolicy, Texture, TexturePool
from .gl.timing import gpu_timer
from .graph import GNode, Graph, unknown_pin_message
from .node import Node
from .pins import PinType
from .plan import Plan, make_plan
from .resources import resource_dir
from .spreads import evaluate_spread


@dataclass
class NodeState:
    """A node of the graph with what it computed and owns."""

    g: GNode
    node: Node
    outputs: dict[str, list] | None = None
    edited: bool = True  # a pin value changed since the last run
    files: dict[Path, Stamp] = field(default_factory=dict)
    shader_base: Path | None = None
    lazy_pulled: frozenset = frozenset()  # lazy inputs the last run read
    resources: NodeResources = field(default_factory=NodeResources)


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
    cpu: dict[str, float] = field(default_factory=dict)
    stamps: FrameStamps = field(default_factory=FrameStamps)
    lazy_pulled: dict[str, frozenset] = field(default_factory=dict)
    notes: dict[str, dict[str, Any]] = field(default_factory=dict)
    pinned: dict[str, Mapping[str, list]] = field(default_factory=dict)  # node -> outputs given for this frame
    fold: frozenset[str] = frozenset()  # nodes whose last pass may be folded into the 8-bit encode
    steady: bool = True  # every node run so far also ran in the frame before (see _scratch_rule)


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
    notes: dict[str, dict[str, Any]] = field(default_factory=dict)  # what nodes that ran noted (ctx.note)
    cpu_ms: dict[str, float] = field(default_factory=dict)  # profiled: each node's issuing time (wall, no waits)
    waited_ms: float = 0.0  # of total_ms: waiting for the GPU in read-backs (Pipet, percentile luminance)

    def to_dict(self) -> dict:
        out = {"frame": self.frame, "ran": self.ran, "cached": self.cached,
               "times_ms": {k: round(v, 4) for k, v in self.times_ms.items()},
               "cpu_ms": {k: round(v, 4) for k, v in self.cpu_ms.items()},
               "timing": self.timing, "total_ms": round(self.total_ms, 4), "waited_ms": round(self.waited_ms, 4),
               "texture_bytes": self.texture_bytes}
        if self.notes:
            out["notes"] = self.notes
        return out


class Scheduler:
    """Evaluates a Graph frame by frame on one GPU with one texture pool."""

    def __init__(self, graph: Graph, gpu: GPU, pass_mode: str, size: tuple[int, int] | None = None,
                 profile: bool = False, shaders: ShaderLibrary | None = None, memory: MemoryPolicy = "reuse"):
        self.gpu = gpu
        self.shaders = shaders or ShaderLibrary([resource_dir("shaders")])  # this session's shader path
        self.pass_mode = pass_mode
        self.pool = TexturePool(gpu.ctx, policy=memory)  # this session's textures (its stats count only these)
        self._ran_before: frozenset[str] = frozenset()  # the nodes the last frame ran
        self.steady_scratch = True  # keep small scratch in steady streams (see _scratch_rule)
        self.size = tuple(size or graph.spec.settings.size)
        self.profile = profile
        self.graph = graph
        self.states: dict[str, NodeState] = {}
        self._plans: dict[tuple[str, ...], Plan] = {}
        self._pending: _Frame | None = None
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
        st.resources.release()
        st.node.release()

    def set_size(self, size: tuple[int, int]) -> None:
        if tuple(size) != self.size:
            self.size = tuple(size)
            self.invalidate()

    def set_pin(self, node_id: str, pin: str, value: Any, where: str = "") -> bool:
        """Set a literal pin value (validated as a patch value is). Returns whether anything changed."""
        changed = False
        for nid, inner_pin in self._pin_targets(node_id, pin, where):
            st = self.states[nid]
            if inner_pin in st.g.sources:
                src, src_pin = st.g.sources[inner_pin]
                raise MreError(f"{where + ': ' if where else ''}pin '{node_id}.{pin}' is linked from "
                               f"{src}.{src_pin}; the link wins over a value", code=Code.PIN_LINKED)
            decl = st.g.cls.pins.inputs[inner_pin]
            try:
                spread = decl.validate_literal(value, st.g.base_dir)
            except ValueError as exc:
                raise MreError(Diagnostic(str(exc), None, node=node_id, pin=pin, code=Code.BAD_VALUE)) from None
            if not values_equal(st.g.values.get(inner_pin), spread):
                st.g.values[inner_pin] = spread
                st.edited = True
                changed = True
        return changed

    def _pin_targets(self, node_id: str, pin: str, where: str) -> list[tuple[str, str]]:
        prefix = f"{where}: " if where else ""
        if node_id in self.graph.module_inputs:
            exposed = self.graph.module_inputs[node_id]
            if pin not in exposed:
                raise MreError(f"{prefix}module '{node_id}' has no exposed input '{pin}'{did_you_mean(pin, exposed)} "
                               f"(exposed: {', '.join(exposed) or 'none'})", code=Code.UNKNOWN_PIN)
            return exposed[pin]
        st = self.states.get(node_id)
        if st is None:
            known = [*self.states, *self.graph.module_inputs]
            raise MreError(f"{prefix}no node '{node_id}' in the patch{did_you_mean(node_id, known)}",
                           code=Code.UNKNOWN_NODE)
        if pin not in st.g.cls.pins.inputs:
            raise MreError(Diagnostic(unknown_pin_message(st.g.cls, pin), node=node_id, pin=pin,
                                      code=Code.UNKNOWN_PIN))
        return [(node_id, pin)]

    def invalidate(self, nodes: str | list[str] | None = None) -> None:
        """Make nodes re-run on the next frame (all by default; benchmarks time dirty frames)."""
        names = self.states if nodes is None else [nodes] if isinstance(nodes, str) else nodes
        for nid in names:
            if nid not in self.states:
                raise MreError(f"no node '{nid}' in the patch", code=Code.UNKNOWN_NODE)
            self.states[nid].edited = True

    def set_delayed(self, node_id: str, spread: list | None) -> None:
        """What a node with delayed inputs (FrameDelay) outputs on the next frame: ``spread`` is
        latched as if its delayed input had held it at the end of the last frame; ``None``
        forgets the state (the node's ``release``), so the next frame is a first frame for it.
        Call it between frames."""
        st = self.states.get(node_id)
        if st is None:
            raise MreError(f"no node '{node_id}' in the patch", code=Code.UNKNOWN_NODE)
        late = st.g.cls.delayed_inputs
        if not late:
            raise MreError(Diagnostic(f"{st.g.cls.type_name} has no delayed input: only a FrameDelay carries "
                                      "state to the next frame", st.g.loc, node=node_id, code=Code.NOT_DELAYED))
        if self._pending is not None:
            self.finish_frame()
        if spread is None:
            st.node.release()
        else:
            st.node.latch(**{pin: list(spread) for pin in late})
        st.edited = True

    def input_spreads(self, node_ids: list[str], frame: int, keep: tuple[str, ...] = ()
                      ) -> tuple[dict[str, dict[str, list]], dict[str, list]]:
        """Evaluate a frame up to what ``node_ids`` read, not the nodes themselves, and return the
        spread each of their (eager) input pins would receive: literals, and linked values
        converted and range-checked as :meth:`evaluate` gives them (the sequence renderer's first
        pass). Values only: a texture an input reads is released with the frame.

        ``keep`` names more outputs (``NODE.PIN``) to evaluate in the same frame and return, their
        textures retained for the caller (who releases them, or pins them into a later
        :meth:`evaluate` of this frame)."""
        links = {nid: {pin: f"{src}.{src_pin}" for pin, (src, src_pin) in self.states[nid].g.sources.items()
                       if pin not in self.states[nid].g.cls.delayed_inputs} for nid in node_ids}
        names = tuple(dict.fromkeys([*(n for pins in links.values() for n in pins.values()), *keep]))
        spreads = self.evaluate(names, frame)
        kept = {name: [v.retain() if isinstance(v, Texture) else v for v in spreads[name]] for name in keep}
        try:
            result = {}
            for nid, pins in links.items():
                g = self.states[nid].g
                args = {pin: list(v) for pin, v in g.values.items() if pin not in g.cls.delayed_inputs}
                try:
                    args.update({pin: linked_spread(g, pin, spreads[name], name) for pin, name in pins.items()})
                except PinError as exc:
                    raise _located(exc, g) from exc
                result[nid] = args
            return result, kept
        finally:
            self.finish_frame()

    def plan(self, requested: tuple[str, ...]) -> Plan:
        plan = self._plans.get(requested)
        if plan is None:
            plan = self._plans[requested] = make_plan(self.graph, requested)
        return plan

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate(self, requested: tuple[str, ...], frame: int = 0, seconds: float | None = None,
                 pinned: Mapping[str, Mapping[str, list]] | None = None,
                 encoded: frozenset[str] = frozenset()) -> dict[str, list]:
        """Run one frame; returns each requested output's spread (textures stay owned by the cache).
        Call :meth:`finish_frame` once the caller is done with the returned values.

        ``pinned`` gives nodes' outputs for this frame ({node: {pin: spread}}, taken from an
        earlier evaluation of the same frame, see :meth:`input_spreads`' ``keep``): those nodes
        and what only they need are not evaluated, their readers run on the pinned values.
        ``encoded``: requested outputs the caller will only encode to 8 bits; a node that makes
        nothing else may fold its last pass into that encode: where passes run as compute
        shaders (the fold then runs the same code with one dispatch and one texture less; from
        fragment passes it would move the pass to another stage, measured slower on llvmpipe),
        and not while profiling, so that each node's time stays its own."""
        plan = self.plan(tuple(requested))
        fps = self.graph.spec.settings.fps
        f = _Frame(plan, frame, frame / fps if seconds is None else seconds, fps, dict(plan.readers),
                   pinned=dict(pinned or {}),
                   fold=_foldable(plan, encoded) if self.pass_mode == "compute" and not self.profile else frozenset())
        start = _time.perf_counter()
        self.shaders.begin_frame(f.stamps)
        pool = self.pool
        allocated_before, waited_before = pool.allocated_bytes, pool.waited_ms
        pool.reset_peak()
        for nid, _ in plan.requested.values():
            self._pull(nid, f)
        for nid in plan.order:  # in the plan's order (pull_order), so that the run keeps to it
            if nid in f.done:
                for _, src, _ in plan.delayed[nid]:  # what FrameDelays latch at the end of the frame
                    self._pull(src, f)
        results = {name: self.states[nid].outputs[pin] for name, (nid, pin) in plan.requested.items()}
        self._pending = f
        self._ran_before = frozenset(f.ran)
        self.stats = FrameStats(frame, f.ran, len(plan.order) - len(f.ran), f.times,
                                self.gpu.timer_kind if self.profile else "cpu-submit",
                                (_time.perf_counter() - start) * 1e3,
                                {"live": pool.live_bytes, "pooled": pool.allocated_bytes, "peak": pool.peak_bytes,
                                 "new": max(0, pool.allocated_bytes - allocated_before)}, f.notes, f.cpu,
                                pool.waited_ms - waited_before)
        return results

    def _pull(self, root: str, f: _Frame) -> None:
        """Evaluate ``root`` and what it needs, depth first without recursion."""
        plan = f.plan
        stack = [(root, 0)]
        while stack:
            nid, phase = stack.pop()
            if phase == 0:  # first visit: its eager inputs go first
                if nid in f.done:
                    continue
                f.done.add(nid)
                if nid in f.pinned:
                    self._pin(self.states[nid], f)
                    continue
                stack.append((nid, 1))
                stack += [(src, 0) for _, src, _ in reversed(plan.inputs[nid]) if src not in f.done]
            elif phase == 1:  # eager inputs are ready: decide which lazy inputs to pull
                pulled = self._needed_lazy(nid, f) if plan.lazy[nid] else frozenset()
                f.lazy_pulled[nid] = pulled
                stack.append((nid, 2))
                stack += [(src, 0) for pin, src, _ in reversed(plan.lazy[nid]) if pin in pulled and src not in f.done]
            else:
                self._visit(nid, f)

    def _pin(self, st: NodeState, f: _Frame) -> None:
        """A pinned node's outputs for this frame, as if it had run and they had changed."""
        outputs = {pin: [v.retain() if isinstance(v, Texture) else v for v in spread]
                   for pin, spread in f.pinned[st.g.id].items()}
        self._release_outputs(st)
        st.outputs = outputs
        f.changed.add(st.g.id)

    def _needed_lazy(self, nid: str, f: _Frame) -> frozenset[str]:
        st = self.states[nid]
        ctx, record = self._context(st, f)
        try:
            needed = frozenset(st.node.needs(ctx, self._args(st, f.plan, frozenset())))
        except PinError as exc:
            raise NodeError(Diagnostic(exc.message, st.g.pin_locs.get(exc.pin) or st.g.loc, node=nid,
                                       pin=exc.pin, code=exc.code)) from exc
        finally:
            _release_transient(record)
        for pin, src, _ in f.plan.lazy[nid]:
            if pin not in needed:
                self._consumed(src, f)  # this link is not read this frame
        return needed

    def _visit(self, nid: str, f: _Frame) -> None:
        plan, st = f.plan, self.states[nid]
        pulled = f.lazy_pulled.get(nid, frozenset())
        sources = [src for _, src, _ in plan.inputs[nid]]
        if pulled:
            sources += [src for pin, src, _ in plan.lazy[nid] if pin in pulled]
        outputs = st.outputs
        reason = stale_reason(outputs is not None, st.edited, st.g.cls.time_dependent, st.lazy_pulled != pulled,
                              outputs is not None and not plan.wanted[nid] <= outputs.keys(),
                              not f.changed.isdisjoint(sources), st.files, f.stamps)
        if reason is not None:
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

    def _consumed(self, src: str, f: _Frame) -> None:
        """One reader of ``src`` is done; transient outputs go back to the pool after the last."""
        f.remaining[src] -= 1
        if f.remaining[src] == 0 and src in f.plan.volatile and src not in f.plan.held:
            self._release_transient_outputs(self.states[src])

    def finish_frame(self) -> None:
        """Latch delayed inputs (FrameDelay), drop transient outputs and age the pool."""
        f = self._pending
        if f is None:
            return
        self._pending = None
        plan = f.plan
        for nid in plan.order:
            late = plan.delayed[nid]
            if not late or nid not in f.done:
                continue
            st = self.states[nid]
            st.node.latch(**{pin: self.states[src].outputs[src_pin] for pin, src, src_pin in late})
            if any(src in f.changed for _, src, _ in late):
                st.edited = True
        for nid in plan.volatile:
            self._release_transient_outputs(self.states[nid])
        self.pool.end_frame()

    def _args(self, st: NodeState, plan: Plan, lazy_pulled) -> dict[str, list]:
        """Each input pin's spread: linked values (converted) or literals; unpulled lazy links give None."""
        g = st.g
        args: dict[str, list] = dict(g.values)
        links = plan.inputs[g.id] + [x for x in plan.lazy[g.id] if x[0] in lazy_pulled]
        for pin, src, src_pin in links:
            args[pin] = linked_spread(g, pin, self.states[src].outputs[src_pin], f"{src}.{src_pin}")
        for pin, _, _ in plan.lazy[g.id]:
            if pin not in lazy_pulled:
                args[pin] = [None]
        for pin in g.cls.delayed_inputs:
            args.pop(pin, None)
        return args

    def _context(self, st: NodeState, f: _Frame) -> tuple[EvalContext, NodeRecord]:
        g = st.g
        record = NodeRecord()
        ctx = EvalContext(self.gpu, self.pool, self.shaders, g.id, g.base_dir, f.frame, f.seconds, f.fps, self.size,
                          f.plan.wanted[g.id], st.shader_base, f.plan.linked_types[g.id], self.pass_mode,
                          st.resources, record)
        ctx.fold_last_pass = g.id in f.fold
        return ctx, record

    def _run_node(self, st: NodeState, f: _Frame, lazy_pulled) -> bool:
        """Evaluate a node; returns whether its outputs changed."""
        g = st.g
        try:
            args = self._args(st, f.plan, lazy_pulled)
        except PinError as exc:
            raise _located(exc, g) from exc
        previous = st.outputs
        self._release_outputs(st)  # before evaluating, so that the pool can hand the textures back
        resources = st.resources
        if resources.held:
            resources.replace_held([])  # what the last run made goes with its outputs
        ctx, record = self._context(st, f)
        for pin in _watching(g.cls):
            if pin in args:
                record.files.update(g.cls.pins.inputs[pin].watched_files(args[pin]))
        self._scratch_rule(g.id, f)
        try:
            if self.profile:
                with gpu_timer(self.gpu) as timing:
                    outputs = self._evaluate(st, ctx, args)
                f.times[g.id] = timing.ms
                f.cpu[g.id] = timing.cpu_ms
            else:
                outputs = self._evaluate(st, ctx, args)
        except BaseException as exc:
            _release_failed(record)
            raise _located(exc, g) from exc
        finally:
            _release_transient(record)
            self.pool.end_node()
        resources.held = record.held
        if record.notes:
            f.notes[g.id] = dict(record.notes)
        if resources.cache:
            resources.prune(record.used)
        st.files = {p: f.stamps[p] for p in record.files} if record.files else {}
        st.outputs = outputs
        st.edited = False
        return not outputs_unchanged(previous, outputs)

    def _scratch_rule(self, nid: str, f: _Frame) -> None:
        """What becomes of the scratch textures the node is about to release (its outputs were
        released already, kept for it to reuse).

        A node that re-runs every frame (time-dependent) pools them, as the pool does anything.
        Otherwise the next run is usually an edit away and keeping them only holds memory, so they
        are freed when its run ends (its own later requests reuse them until then). In a steady
        stream of edits (a camera orbit), where the same nodes run frame after frame, making and
        freeing the same small textures every frame costs more than they hold: while every node
        run so far also ran in the frame before, a node's scratch of at most one byte per pixel
        of the frame (an eighth of an RGBA16F target: reduction chains, blur levels) is kept for
        its next run. The first node of a frame that did not run in the frame before ends the
        stream: what was kept is freed before that node runs."""
        pool = self.pool
        if nid in f.plan.volatile:
            return
        if f.steady and nid not in self._ran_before:
            f.steady = False
            pool.drop_kept()
        pool.scratch = "steady" if f.steady and self.steady_scratch else "node"
        pool.small_bytes = self.size[0] * self.size[1]

    def _evaluate(self, st: NodeState, ctx: EvalContext, args: dict[str, list]) -> dict[str, list]:
        cls, node = st.g.cls, st.node
        declares = bool(gpu_outputs(cls))
        env = DeclareEnv(ctx.size, ctx.linked_types) if declares else None
        only = next(iter(cls.pins.outputs)) if len(cls.pins.outputs) == 1 else None

        def evaluate(**kw):
            if not declares:
                return node.evaluate(ctx, **kw)
            declared = node.declare(env, **kw) or {}  # before it runs, and held to it
            value = node.evaluate(ctx, **kw)
            check_outputs(node, declared, value if isinstance(value, dict) or only is None else {only: value})
            return value
        results, count = evaluate_spread(evaluate, args, cls.pins.inputs, cls.pins.outputs)
        for name in list(results):
            if name not in ctx.wanted:
                for v in results.pop(name):
                    if isinstance(v, Texture):
                        v.release()
            elif count and not results[name] and not cls.pins.outputs[name].spread:
                raise TypeError(f"evaluate did not produce output '{name}'")
        return results

    def _release_transient_outputs(self, st: NodeState) -> None:
        """Give a re-run-every-frame node's textures back; small value outputs stay cached."""
        if st.outputs is not None and any(isinstance(v, Texture) for s in st.outputs.values() for v in s):
            self._release_outputs(st)

    def _release_outputs(self, st: NodeState) -> None:
        # Forgotten before released: a signal (Ctrl-C) that lands in the middle leaves the rest
        # unreleased, never released twice when the session closes.
        outputs, st.outputs = st.outputs, None
        if outputs is None:
            return
        for spread in outputs.values():
            for value in spread:
                if isinstance(value, Texture):
                    value.release()

    def close(self) -> None:
        for st in self.states.values():
            self._drop(st)
        self.states.clear()
        self.pool.clear()


def _class_dir(cls: type) -> Path | None:
    module = sys.modules.get(cls.__module__)
    file = getattr(module, "__file__", None)
    return Path(file).parent if file else None


def linked_spread(g: GNode, pin: str, spread: list, source: str) -> list:
    """A linked spread as the input pin receives it: converted (int -> float, ...) and, where the
    pin's type checks links, within the pin's range as literals are."""
    conv = g.converters.get(pin)
    if conv:
        spread = [conv(v) for v in spread]
    decl = g.cls.pins.inputs[pin]
    return _checked(decl, spread, source) if decl.type.checks_links else spread


def _checked(decl, spread: list, source: str) -> list:
    try:
        return [decl.type.check_link(v, decl) for v in spread]
    except ValueError as exc:
        raise PinError(decl.name, f"the value linked from {source} does not fit: {exc}", "bad-linked-value") from None


_WATCHING: dict[type, tuple[str, ...]] = {}


def _watching(cls: type[Node]) -> tuple[str, ...]:
    """The input pins whose type can make a node watch files (paths, objects naming files)."""
    pins = _WATCHING.get(cls)
    if pins is None:
        pins = _WATCHING[cls] = tuple(n for n, d in cls.pins.inputs.items()
                                      if type(d.type).watched_files is not PinType.watched_files)
    return pins


def _foldable(plan: Plan, encoded: frozenset[str]) -> frozenset[str]:
    """Nodes whose every wanted output is requested for an 8-bit encode only: no link reads them,
    no FrameDelay latches them, and no other requested output names them."""
    encoded_pins: dict[str, set[str]] = {}
    other: set[str] = set()
    for name, (nid, pin) in plan.requested.items():
        if name in encoded:
            encoded_pins.setdefault(nid, set()).add(pin)
        else:
            other.add(nid)
    latched = {src for links in plan.delayed.values() for _, src, _ in links}
    return frozenset(nid for nid, pins in encoded_pins.items()
                     if nid not in other and nid not in latched and not plan.readers.get(nid)
                     and set(plan.wanted[nid]) <= pins)


def _release_transient(record: NodeRecord) -> None:
    for obj in record.transient:
        obj.release()
    record.transient.clear()


def _release_failed(record: NodeRecord) -> None:
    """A failing node hands back every pooled texture it still holds and what it made."""
    for tex in {id(t): t for t in record.acquired}.values():
        if tex.refs > 0:
            tex.refs = 1
            tex.release()
    for obj in reversed(record.held):
        obj.release()
    record.held.clear()


def _located(exc: BaseException, g: GNode) -> BaseException:
    """The error a node raised, with the node (and pin location) named."""
    if isinstance(exc, PinError):
        loc = g.link_locs.get(exc.pin) or g.pin_locs.get(exc.pin) or g.loc
        return NodeError(Diagnostic(exc.message, loc, node=g.id, pin=exc.pin, code=exc.code))
    if isinstance(exc, MreError):
        kind = NodeError if type(exc) is MreError else type(exc)
        return kind(*[replace(d, node=g.id, location=d.location or g.loc) if d.node is None else d
                      for d in exc.diagnostics])
    if isinstance(exc, Exception):
        return NodeBug(Diagnostic(f"error in {g.cls.type_name} ({_code_location(exc, g.cls)}): "
                                  f"{type(exc).__name__}: {exc}; run with --debug for the traceback",
                                  g.loc, node=g.id, code=Code.NODE_EXCEPTION))
    return exc


def _code_location(exc: BaseException, cls: type) -> str:
    """Where in the node's code the exception came from: the deepest frame in the node's own
    module file (else the deepest frame of all)."""
    import traceback
    frames = traceback.extract_tb(exc.__traceback__)
    own = getattr(sys.modules.get(cls.__module__), "__file__", None)
    mine = [f for f in frames if own and Path(f.filename) == Path(own)]
    frame = (mine or frames or [None])[-1]
    return f"{Path(frame.filename).name}:{frame.lineno}" if frame else cls.__module__
