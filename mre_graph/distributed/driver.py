"""Rendering a frame range on Ray: chunks of frames on workers, one progress count, nothing lost.

The driver plans (which FrameDelays, which mode), starts one :class:`FrameWorker` actor a
share of the cluster and hands out chunks of frames: each actor gets up to two chunks at a
time, one task a frame, so a worker that dies loses only its unfinished frame; Ray restarts
the actor and retries that frame (``max_restarts`` / ``max_task_retries``). In exact mode
a chunk is first prepared (its frames' luminance targets, the rest of each frame held) and
rendered once the serial recurrence, solved here, reaches it. Frames are written by the
workers.
"""
from __future__ import annotations

import logging
import os
import socket
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping

from ..errors import Code, MreError
from ..files import process_alive, remove_stale_temps, temp_path
from ..imageio import is_readable_image
from . import chunks as chunking
from .feedback import Loop, Recurrence, delayed_nodes, exact_loops, frontier, latched_sources
from .worker import FrameWorker, Job

MODES = ("exact", "preroll")
START_TIMEOUT_S = 600.0  # workers that cannot be placed (too few resources) fail after this

Progress = Callable[[int, int], None]  # (frames done, frames in the range)
Sink = Callable[[int, dict], None]  # (frame, output -> spread of Images), called in frame order


@dataclass
class SequenceReport:
    """What a distributed render did."""

    written: list[int]  # frames this run wrote
    skipped: list[int]  # frames already there and readable (--resume)
    mode: str
    workers: list[dict]  # host, pid, EGL device, GL renderer of each worker
    chunk: int
    timings: dict[str, float] = field(default_factory=dict)  # start_s, render_s, total_s
    states: dict[int, dict[str, list]] = field(default_factory=dict)  # frame -> what its FrameDelays latched
    solved: dict[int, dict[str, list]] = field(default_factory=dict)  # exact: frame -> Adaptation output
    targets: dict[int, dict[str, list]] = field(default_factory=dict)  # exact: frame -> Adaptation target (first phase)
    mismatched: list[int] = field(default_factory=list)  # exact: frames a worker adapted otherwise
    writers: dict[int, int] = field(default_factory=dict)  # frame -> process id of the worker that wrote it
    processes: set[tuple[str, int]] = field(default_factory=set)  # (host, process id) of every worker seen


@dataclass(frozen=True)
class Cluster:
    """Where to run: a Ray address (None: start a local instance, or join RAY_ADDRESS), the
    worker count and chunk size (None: chosen), retries after a worker dies."""

    address: str | None = None
    workers: int | None = None
    chunk: int | None = None
    retries: int = 3
    init: Mapping = field(default_factory=dict)  # more ray.init arguments for a local instance


def render_frames(job: Job, graph, plan, frames: range, targets: Callable[[int], Mapping[str, Path]],
                  mode: str = "exact", cluster: Cluster = Cluster(), resume: bool = False,
                  progress: Progress | None = None, on_stats: Callable[[dict], None] | None = None,
                  sink: Sink | None = None) -> SequenceReport:
    """Render ``frames`` of the patch ``job`` names on Ray, each frame's outputs to ``targets(frame)``.

    ``graph`` and ``plan`` are the driver's view of the patch (with ``--set`` applied) for
    choosing how state is carried; workers open their own sessions from ``job``. With ``sink``
    (a video) the workers write nothing: each frame's images come back and are handed to
    ``sink`` in frame order. Until its turn a frame's images stay in Ray's object store, owned
    by this driver (so a worker that dies loses none, and the store spills them to disk
    before this process's memory grows)."""
    if mode not in MODES:
        raise MreError(f"unknown --ray-mode '{mode}' (choose from {', '.join(MODES)})", code=Code.BAD_ARGUMENT)
    t0 = time.perf_counter()
    loops = exact_loops(graph, plan) if mode == "exact" else []
    job = replace(job, delays=tuple(delayed_nodes(plan)), latched=tuple(latched_sources(plan)),
                  updates=tuple(loop.update for loop in loops), first=frames[0],
                  frontier=tuple(frontier(graph, plan)) if loops else ())
    paths = {f: {name: Path(p) for name, p in targets(f).items()} for f in frames}
    folders = {p.parent for t in paths.values() for p in t.values()}
    for folder in folders:
        remove_stale_temps(folder)
    skipped = [f for f in frames if resume and all(is_readable_image(p) for p in paths[f].values())]
    done = set(skipped)
    todo = [f for f in frames if f not in done]
    report = SequenceReport([], skipped, mode, [], 0)
    if progress:
        progress(len(skipped), len(frames))
    if not todo:
        report.timings["total_s"] = time.perf_counter() - t0
        return report
    ray = _import_ray()
    started = _connect(ray, cluster)
    marker = temp_path(sorted(folders)[0] / "mre-ray-check")
    marker.touch()
    shared = sink is None  # workers write into the folder: it must be the same on every machine
    actors: list = []
    try:
        res = ray.cluster_resources()
        share = chunking.share(res.get("CPU", 1.0), res.get("GPU", 0.0), cluster.workers)
        report.chunk = cluster.chunk or chunking.default_chunk(len(frames), share.workers, mode == "preroll")
        job = replace(job, folder_marker=str(marker) if shared else None, threads=share.threads)
        actors += _start(ray, job, share, cluster.retries)
        report.workers = _get(ray, [a.describe.remote() for a in actors], "starting the workers",
                              timeout=START_TIMEOUT_S)
        report.processes |= {(w["host"], w["pid"]) for w in report.workers}
        report.timings["start_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        run = _Run(ray, actors, report, frames, paths, loops, progress, on_stats,
                   _InOrder(todo, lambda frame, ref: sink(frame, _get(ray, ref, f"frame {frame}"))) if sink else None)
        if loops:
            # a frame's state needs the targets of the frames before it: none after the last to render
            run.exact(graph, plan, frames[:frames.index(todo[-1]) + 1], set(todo))
        else:
            run.independent(todo)
        report.timings["render_s"] = time.perf_counter() - t1
    finally:
        for actor in actors:  # a Ray that outlives this call gets its CPUs and GPUs back
            ray.kill(actor, no_restart=True)
        marker.unlink(missing_ok=True)
        _wait_for_exit({pid for host, pid in report.processes if host == socket.gethostname()})
        for folder in folders:  # what a worker that died mid-frame left behind
            remove_stale_temps(folder)
        if started:
            ray.shutdown()
    report.written.sort()
    report.mismatched = sorted(set(report.mismatched))
    report.timings["total_s"] = time.perf_counter() - t0
    return report


def _wait_for_exit(pids: set[int], timeout: float = 10.0) -> None:
    """Wait (a little) for this machine's workers to be gone, so that no temporary file of
    theirs appears after the clean-up."""
    deadline = time.monotonic() + timeout
    while pids and time.monotonic() < deadline:
        pids = {p for p in pids if _running(p)}
        if pids:
            time.sleep(0.05)


def _running(pid: int) -> bool:
    return pid != os.getpid() and process_alive(pid)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise MreError("--ray needs Ray: pip install '.[ray]'", code=Code.MISSING_DEPENDENCY) from None
    return ray


def _connect(ray, cluster: Cluster) -> bool:
    """Join the cluster (or start a local one); True when this call started Ray."""
    if ray.is_initialized():
        return False
    address = None if cluster.address in (None, "", "local") else cluster.address
    options = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
    if address is None:
        options.update(cluster.init)
    try:
        ray.init(address=address, **options)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise MreError(f"--ray {address or ''}: cannot reach the Ray cluster: {exc}".replace("  ", " "),
                       code=Code.RAY_UNREACHABLE) from None
    return True


class _RayWorker(FrameWorker):
    """The actor: a FrameWorker on the GPUs Ray assigned to it."""

    def __init__(self, job: Job):
        import ray
        super().__init__(job, ray.get_gpu_ids())


def _start(ray, job: Job, share: chunking.Share, retries: int) -> list:
    actor = ray.remote(_RayWorker).options(num_cpus=share.num_cpus, num_gpus=share.num_gpus,
                                          max_restarts=retries, max_task_retries=retries)
    return [actor.remote(job) for _ in range(share.workers)]


class _Run:
    """Handing out chunks: up to two a worker, the next to whichever finishes one first, one
    task a frame; each frame's result goes into the report as it arrives."""

    def __init__(self, ray, actors, report: SequenceReport, frames: range, paths, loops: list[Loop],
                 progress: Progress | None, on_stats, in_order: "_InOrder | None" = None):
        self.ray, self.actors, self.report, self.frames, self.paths = ray, actors, report, frames, paths
        self.loops, self.progress, self.on_stats, self.in_order = loops, progress, on_stats, in_order
        self.images: dict[int, object] = {}  # frame -> the ref of its images (a video's frames)
        self.starts = {f: piece[0] for piece in chunking.split(frames, report.chunk) for f in piece}
        self.tasks: dict = {}  # ref -> (piece index, frame, or None for a first phase)
        self.load = [0] * len(actors)

    def independent(self, todo: list[int]) -> None:
        """Frames whose state needs no first phase (none, or preroll's warm-up on the worker)."""
        wanted = set(todo)
        pieces = [p for p in ([f for f in piece if f in wanted] for piece in chunking.split(self.frames,
                  self.report.chunk)) if p]
        queue, owner, left = deque(range(len(pieces))), {}, {}

        def assign(i: int) -> None:
            while queue and self.load[i] < 2:
                k = queue.popleft()
                owner[k], left[k] = i, len(pieces[k])
                self.load[i] += 1
                for f in pieces[k]:
                    self._render(i, k, f, None)

        for i in range(len(self.actors)):
            assign(i)
        for k, _, result in self._results():
            self._record(result)
            left[k] -= 1
            if left[k] == 0:
                self.load[owner[k]] -= 1
                assign(owner[k])

    def exact(self, graph, plan, span: range, wanted: set[int]) -> None:
        """Exact mode, chunk by chunk: a worker prepares a chunk (its frames' Adaptation inputs,
        holding what the rest of each frame reads), the recurrence advances, and the chunk's
        frames are rendered on the same worker once their state is known. Chunks are handed out
        in order and a first phase never waits, so every chunk's state comes."""
        recurrence = Recurrence(graph, plan, self.loops, span)
        pieces = chunking.split(span, self.report.chunk)
        queue, owner, left, waiting = deque(range(len(pieces))), {}, {}, []

        def assign(i: int) -> None:
            while queue and self.load[i] < 2:
                k = queue.popleft()
                owner[k] = i
                self.load[i] += 1
                ref = self.actors[i].prepare.remote(list(pieces[k]), [f for f in pieces[k] if f in wanted])
                self.tasks[ref] = (k, None)

        def finished(k: int) -> None:
            self.load[owner[k]] -= 1
            assign(owner[k])

        def release() -> None:
            for k in [k for k in waiting if all(recurrence.ready(f) for f in pieces[k])]:
                waiting.remove(k)
                mine = [f for f in pieces[k] if f in wanted]
                left[k] = len(mine)
                for f in mine:
                    self._render(owner[k], k, f, recurrence.injected[f])
                if not mine:
                    finished(k)

        for i in range(len(self.actors)):
            assign(i)
        for k, frame, result in self._results():
            if frame is None:
                recurrence.add(result)
                self.report.targets.update({f: {u: a["target"] for u, a in result[f].items()} for f in result})
                waiting.append(k)
                release()
                continue
            self._record(result, recurrence.values.get(frame, {}))
            left[k] -= 1
            if left[k] == 0:
                finished(k)
        self.report.solved = recurrence.values

    def _render(self, i: int, k: int, frame: int, inject) -> None:
        targets = {n: str(p) for n, p in self.paths[frame].items()}
        actor, args = self.actors[i], (frame, targets, inject, self.starts[frame])
        if self.in_order is None:
            self.tasks[actor.render.remote(*args)] = (k, frame)
            return
        meta, self.images[frame] = actor.render_images.options(num_returns=2).remote(*args)
        self.tasks[meta] = (k, frame)

    def _results(self):
        """(piece, frame or None, result) as tasks finish, while any runs."""
        while self.tasks:
            ready, _ = self.ray.wait(list(self.tasks), num_returns=1)
            for ref in ready:
                k, frame = self.tasks.pop(ref)
                yield k, frame, _get(self.ray, ref, f"frame {frame}" if frame is not None else "first phase")

    def _record(self, result: dict, solved: Mapping[str, list] | None = None) -> None:
        report, frame = self.report, result["frame"]
        report.written.append(frame)
        report.states[frame] = result["state"]
        report.writers[frame] = result["pid"]
        report.processes.add((result["host"], result["pid"]))
        if solved is not None and any(result["state"].get(f"{u}.output") != v for u, v in solved.items()):
            report.mismatched.append(frame)
        if self.on_stats and result["stats"]:
            self.on_stats(result["stats"])
        if self.progress:
            self.progress(len(report.skipped) + len(report.written), len(self.frames))
        if self.in_order is not None:
            self.in_order.add(frame, self.images.pop(frame))


class _InOrder:
    """Items that arrive in any order, handed on in the order of ``frames``."""

    def __init__(self, frames: list[int], hand: Callable[[int, object], None]):
        self.order, self.hand = frames, hand
        self.next = 0
        self.waiting: dict[int, object] = {}

    def add(self, frame: int, item) -> None:
        self.waiting[frame] = item
        while self.next < len(self.order) and self.order[self.next] in self.waiting:
            f = self.order[self.next]
            self.next += 1
            self.hand(f, self.waiting.pop(f))


def _get(ray, refs, what: str, timeout: float | None = None):
    """ray.get, with a worker's own error (a user error, a node's bug) raised as it was, and a
    worker lost for good reported in one line."""
    from ray import exceptions as rex
    try:
        return ray.get(refs, timeout=timeout)
    except rex.GetTimeoutError:
        raise MreError(f"{what}: the workers did not start within {timeout:.0f} s (does the cluster have the "
                       "CPUs and GPUs they ask for?)", code=Code.RAY_TIMEOUT) from None
    except rex.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, MreError):
            raise _noted(cause, what) from None
        raise
    except rex.RayActorError as exc:
        raise MreError(f"{what}: its worker died and Ray's retries are used up ({_first_line(exc)}); the "
                       "frames written are kept: run again with --resume", code=Code.WORKER_LOST) from None


def _noted(exc: MreError, what: str) -> MreError:
    if not what.startswith("frame "):
        return exc
    first, *rest = exc.diagnostics
    return type(exc)(replace(first, message=f"{what}: {first.message}"), *rest)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:200] if text else type(exc).__name__


