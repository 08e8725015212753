"""The state a sequence carries from frame to frame, and how to reproduce it in pieces.

The only state between frames is what FrameDelays latch. A sequence split into chunks
gets it one of two ways:

- ``exact``: the FrameDelay must carry the number an ``Adaptation`` computes from a value
  target (the ToneMapping module: Luminance -> Pipet -> Split -> Adaptation). The target
  depends on the frame's HDR image only, so a first phase collects every frame's inputs of
  the Adaptation; the recurrence is then solved here, serially, by the node's own
  ``evaluate`` on those inputs (bit for bit what a serial run computes), and each frame is
  rendered with its FrameDelay set to the value it would hold. The first phase keeps what
  the state-dependent rest of the frame reads (:func:`frontier`), so that rest is all the
  second phase renders.
- ``preroll``: each chunk starts from a first frame K frames early and renders them without
  writing (any state, textures too). For an Adaptation the difference from a serial run
  shrinks by exp(-dt * min(speed_up, speed_down)) each frame with a finite target
  (:func:`preroll_bound`).

Nothing here needs GL or Ray: it reads the graph and the plan.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import networkx as nx

from ..errors import Code, Diagnostic, MreError, PinError
from ..graph import Graph
from ..node import Node
from ..pins import holds_gpu_value
from ..plan import Plan
from ..scheduler import linked_spread
from ..spreads import evaluate_spread

Spread = list
Args = dict[str, Spread]  # an Adaptation's input pins -> spreads, as the scheduler gives them


@dataclass(frozen=True)
class Loop:
    """A delay carrying a recurrent node's value back into the node (a FrameDelay carrying an
    Adaptation's output into its ``previous`` pin)."""

    delay: str  # the delay's node id (a FrameDelay)
    delay_output: str  # its output that gives the value back
    update: str  # the recurrent node's id (an Adaptation)
    update_output: str  # its output the delay latches
    back: str  # its input the delay feeds (its ``recurrent_input``)


def delayed_nodes(plan: Plan) -> list[str]:
    """The nodes of a plan that latch state at the end of a frame (FrameDelays)."""
    return [n for n in plan.order if plan.delayed[n]]


def latched_sources(plan: Plan) -> list[str]:
    """What the delayed nodes latch, as ``NODE.PIN`` requests: evaluating these advances the
    state by one frame (a preroll's warm-up frames) without rendering anything else."""
    return list(dict.fromkeys(f"{src}.{pin}" for n in delayed_nodes(plan) for _, src, pin in plan.delayed[n]))


def exact_loops(graph: Graph, plan: Plan) -> list[Loop]:
    """Every delay of the plan as a :class:`Loop`, or an error naming the first one whose state
    ``exact`` mode cannot solve: it must be a pure delay (``delay_outputs``) of a number that a
    ``recurrent_input`` node with a value path (``step``) feeds back into itself. The node
    classes say so; nothing here knows a node type."""
    delays = delayed_nodes(plan)
    loops = []
    for nid in delays:
        g = graph.nodes[nid]
        delay_pin = next(iter(g.cls.delay_outputs.values()), None)
        src, src_pin = g.sources.get(delay_pin, (None, None)) if delay_pin else (None, None)
        update = graph.nodes.get(src) if src else None
        back = update.cls.recurrent_input if update is not None else None
        if delay_pin is None:
            why = f"{g.cls.type_name} carries state to the next frame"
        elif holds_gpu_value(plan.linked_types[nid].get(delay_pin)):
            why = f"this {g.cls.type_name} carries a texture (from {src}.{src_pin})"
        elif update is None or back is None or update.cls.step is Node.step \
                or update.sources.get(back) != (nid, next(iter(g.cls.delay_outputs))):
            why = f"this {g.cls.type_name} carries {src}.{src_pin}, not a recurrent node's output fed back into itself"
        else:
            why = _depends_on_state(graph, update.sources, delays, src)
        if why:
            raise MreError(Diagnostic(f"--ray-mode exact: {why}; exact mode reproduces only a number a recurrent "
                                      "node carries (the ToneMapping module's Adaptation, not ToneMappingGPU); use "
                                      "--ray-mode preroll", g.loc, node=nid, code=Code.RAY_EXACT_STATE))
        loops.append(Loop(nid, next(iter(g.cls.delay_outputs)), src, src_pin, back))
    return loops


def _depends_on_state(graph: Graph, sources: Mapping[str, tuple[str, str]], delays: list[str], update: str) -> str:
    for pin, (src, _) in sources.items():
        if pin == "previous":
            continue
        upstream = nx.ancestors(graph.dag, src) | {src}
        stateful = [d for d in delays if d in upstream]
        if stateful:
            return f"the target of {update} ('{pin}') depends on frame state ({stateful[0]})"
    return ""


def solve(graph: Graph, plan: Plan, loops: list[Loop], inputs: Mapping[int, Mapping[str, Args]],
          frames: range) -> tuple[dict[int, dict[str, Spread | None]], dict[int, dict[str, Spread]]]:
    """The serial recurrence over ``frames`` from each frame's Adaptation inputs (see
    :class:`Recurrence`): what each FrameDelay outputs on each frame, and each Adaptation's output."""
    recurrence = Recurrence(graph, plan, loops, frames)
    recurrence.add(inputs)
    return recurrence.injected, recurrence.values


class Recurrence:
    """The serial recurrence over a frame range, advanced as frames' Adaptation inputs arrive
    (in any order; it moves on while the next frame's are known).

    The inputs are taken with every FrameDelay on its first frame, so ``previous`` holds its
    ``initial``; after the range's first frame it is replaced by the last output. ``injected``
    holds what each FrameDelay outputs on a frame (None on the range's first frame: its
    ``initial``), known once the frames before it are solved."""

    def __init__(self, graph: Graph, plan: Plan, loops: list[Loop], frames: range):
        self.graph, self.plan, self.loops, self.frames = graph, plan, loops, frames
        self.fps = graph.spec.settings.fps
        self.injected: dict[int, dict[str, Spread | None]] = {}
        self.values: dict[int, dict[str, Spread]] = {}
        self._inputs: dict[int, Mapping[str, Args]] = {}
        self._last: dict[str, Spread] = {}
        self._next = 0
        if frames:
            self.injected[frames[0]] = {loop.delay: None for loop in loops}

    def add(self, inputs: Mapping[int, Mapping[str, Args]]) -> None:
        self._inputs.update(inputs)
        while self._next < len(self.frames) and self.frames[self._next] in self._inputs:
            frame = self.frames[self._next]
            self.values[frame] = {}
            for loop in self.loops:
                g = self.graph.nodes[loop.update]
                args = dict(self._inputs[frame][loop.update])
                if frame != self.frames[0]:
                    args[loop.back] = linked_spread(g, loop.back, self._last[loop.delay],
                                                    f"{loop.delay}.{loop.delay_output}")
                out = step(self.graph, loop.update, args, self.fps)[loop.update_output]
                self.values[frame][loop.update] = self._last[loop.delay] = out
            self._inputs.pop(frame, None)
            self._next += 1
            if self._next < len(self.frames):
                self.injected[self.frames[self._next]] = {lp.delay: self._last[lp.delay] for lp in self.loops}

    def ready(self, frame: int) -> bool:
        """Whether what the FrameDelays output on ``frame`` is known."""
        return frame in self.injected


def frontier(graph: Graph, plan: Plan) -> list[str]:
    """What the state-dependent part of a frame (the FrameDelays and everything after them)
    reads from the rest, and the requested outputs that do not depend on the state, as
    ``NODE.PIN``: exact mode's first phase evaluates and holds these, its second phase pins
    them and renders only the state-dependent part, so no node runs twice for a frame."""
    delays = delayed_nodes(plan)
    dependent = set(delays).union(*(nx.descendants(graph.dag, d) for d in delays)) & set(plan.order)
    names = [f"{src}.{pin}" for nid in plan.order if nid in dependent
             for _, src, pin in plan.inputs[nid] + plan.lazy[nid] if src not in dependent]
    names += [f"{nid}.{pin}" for nid, pin in plan.requested.values() if nid not in dependent]
    return list(dict.fromkeys(names))


def step(graph: Graph, node_id: str, args: Args, fps: float) -> dict[str, Spread]:
    """One frame of a recurrent node by its own value path (``Node.step``, slice by slice as the
    scheduler runs it), without a GPU: its outputs' spreads."""
    g = graph.nodes[node_id]
    node = g.cls(node_id)
    try:
        results, _ = evaluate_spread(lambda **kw: node.step(fps, **kw), args, g.cls.pins.inputs, g.cls.pins.outputs)
    except PinError as exc:
        raise MreError(Diagnostic(exc.message, g.pin_locs.get(exc.pin) or g.loc, node=node_id, pin=exc.pin,
                                  code=exc.code)) from None
    return results


def contraction(speed_up: float, speed_down: float, dt: float) -> float:
    """How much of a difference in the adapted value survives one frame with a finite target:
    exp(-dt * min(speed_up, speed_down)). The step P -> P + (T - P) r is continuous and piecewise
    linear in P with slopes 1 - r_up and 1 - r_down, and the clamps are 1-Lipschitz."""
    return math.exp(-dt * min(speed_up, speed_down))


def preroll_bound(speed_up: float, speed_down: float, dt: float, frames: int, spread: float) -> float:
    """A bound on |preroll value - serial value| ``frames`` frames after a chunk's warm-up began
    (K warm-up frames, then the chunk's own): every adapted value is a convex combination of
    clamped targets, so the two runs start at most ``spread`` (the range of the clamped targets
    seen so far) apart and contract each frame. A frame whose target is not finite holds the
    value and does not contract: count only frames with finite targets."""
    return contraction(speed_up, speed_down, dt) ** max(frames, 0) * spread

