"""Rendering a frame range on Ray: chunks of frames on workers, one progress count, nothing lost.

The driver plans (which FrameDelays, which mode), starts one :class:`FrameWorker` actor a
share of the cluster, runs exact mode's first pass and solves the state serially, then
hands out chunks of frames: each actor gets up to two chunks at a time, one task a frame,
so a worker that dies loses only its unfinished frame; Ray restarts the actor and retries
that frame (``max_restarts`` / ``max_task_retries``). Frames are written by the workers.
"""
from __future__ import annotations

import logging
import os
import socket
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping, Sequence

from ..errors import MreError
from ..files import process_alive, remove_stale_temps, temp_path
from ..imageio import is_readable_image
from . import chunks as chunking
from .feedback import Loop, delayed_nodes, exact_loops, latched_sources, solve
from .worker import FrameWorker, Job

MODES = ("exact", "preroll")
START_TIMEOUT_S = 600.0  # workers that cannot be placed (too few resources) fail after this

Progress = Callable[[int, int], None]  # (frames done, frames in the range)


@dataclass
class SequenceReport:
    """What a distributed render did."""

    written: list[int]  # frames this run wrote
    skipped: list[int]  # frames already there and readable (--resume)
    mode: str
    workers: list[dict]  # host, pid, EGL device, GL renderer of each worker
    chunk: int
    timings: dict[str, float] = field(default_factory=dict)  # start_s, first_pass_s, render_s, total_s
    states: dict[int, dict[str, list]] = field(default_factory=dict)  # frame -> what its FrameDelays latched
    solved: dict[int, dict[str, list]] = field(default_factory=dict)  # exact: frame -> Adaptation output
    targets: dict[int, dict[str, list]] = field(default_factory=dict)  # exact: frame -> first-pass target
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
                  progress: Progress | None = None, on_stats: Callable[[dict], None] | None = None
                  ) -> SequenceReport:
    """Render ``frames`` of the patch ``job`` names on Ray, each frame's outputs to ``targets(frame)``.

    ``graph`` and ``plan`` are the driver's view of the patch (with ``--set`` applied) for
    choosing how state is carried; workers open their own sessions from ``job``."""
    if mode not in MODES:
        raise MreError(f"unknown --ray-mode '{mode}' (choose from {', '.join(MODES)})", code="bad-argument")
    t0 = time.perf_counter()
    loops = exact_loops(graph, plan) if mode == "exact" else []
    job = replace(job, delays=tuple(delayed_nodes(plan)), latched=tuple(latched_sources(plan)),
                  updates=tuple(loop.update for loop in loops), first=frames[0])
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
    actors: list = []
    try:
        res = ray.cluster_resources()
        share = chunking.share(res.get("CPU", 1.0), res.get("GPU", 0.0), cluster.workers)
        report.chunk = cluster.chunk or chunking.default_chunk(len(frames), share.workers, mode == "preroll")
        job = replace(job, folder_marker=str(marker), threads=share.threads)
        actors += _start(ray, job, share, cluster.retries)
        report.workers = _get(ray, [a.describe.remote() for a in actors], "starting the workers",
                              timeout=START_TIMEOUT_S)
        report.processes |= {(w["host"], w["pid"]) for w in report.workers}
        report.timings["start_s"] = time.perf_counter() - t0
        injected = None
        if loops:
            t1 = time.perf_counter()
            # a frame's state needs the targets of the frames before it: none after the last to render
            injected = _first_pass(ray, actors, graph, plan, loops, frames[:frames.index(todo[-1]) + 1], report)
            report.timings["first_pass_s"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        _second_pass(ray, actors, frames, todo, paths, injected, report, loops, progress, on_stats,
                     job.first_pass_size is not None)
        report.timings["render_s"] = time.perf_counter() - t2
    finally:
        for actor in actors:  # a Ray that outlives this call gets its CPUs and GPUs back
            ray.kill(actor, no_restart=True)
        marker.unlink(missing_ok=True)
        _wait_for_exit({pid for host, pid in report.processes if host == socket.gethostname()})
        for folder in folders:  # what a worker that died mid-frame left behind
            remove_stale_temps(folder)
        if started:
            ray.shutdown()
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
        raise MreError("--ray needs Ray: pip install 'mre-graph[ray]'", code="missing-dependency") from None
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
                       code="ray-unreachable") from None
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


def _first_pass(ray, actors, graph, plan, loops: list[Loop], frames: range, report: SequenceReport):
    """Every frame's Adaptation inputs (chunks on the workers), then the serial recurrence."""
    inputs: dict = {}
    pieces = chunking.split(frames, report.chunk)
    _dispatch(ray, actors, pieces, lambda actor, piece: [actor.probe.remote(list(piece))],
              lambda piece, result: inputs.update(result), "first pass")
    injected, report.solved = solve(graph, plan, loops, inputs, frames)
    report.targets = {f: {u: args["target"] for u, args in inputs[f].items()} for f in frames}
    return injected


def _second_pass(ray, actors, frames: range, todo: list[int], paths, injected, report: SequenceReport,
                 loops: list[Loop], progress: Progress | None, on_stats, approximate: bool) -> None:
    wanted = set(todo)
    pieces = [[f for f in piece if f in wanted] for piece in chunking.split(frames, report.chunk)]
    starts = {f: piece[0] for piece in chunking.split(frames, report.chunk) for f in piece}

    def submit(actor, piece):
        return [actor.render.remote(f, {n: str(p) for n, p in paths[f].items()},
                                    None if injected is None else injected[f], starts[f]) for f in piece]

    def done(piece, result):
        frame = result["frame"]
        report.written.append(frame)
        report.states[frame] = result["state"]
        report.writers[frame] = result["pid"]
        report.processes.add((result["host"], result["pid"]))
        for loop in loops:
            solved = report.solved.get(frame, {}).get(loop.update)
            if result["state"].get(f"{loop.update}.output") != solved and not approximate:
                report.mismatched.append(frame)
        if on_stats and result["stats"]:
            on_stats(result["stats"])
        if progress:
            progress(len(report.skipped) + len(report.written), len(frames))

    _dispatch(ray, actors, [p for p in pieces if p], submit, done, "frame", per_task=True)
    report.written.sort()
    report.mismatched = sorted(set(report.mismatched))


def _dispatch(ray, actors, pieces: Sequence, submit, done, what: str, per_task: bool = False) -> None:
    """Hand out pieces of work, up to two per actor, the next to whichever finishes first.
    ``submit(actor, piece)`` returns the piece's task refs; ``done(piece, result)`` takes each
    result as it arrives."""
    queue = deque(pieces)
    owner: dict = {}  # ref -> (actor index, piece index, frame or None)
    left: dict[int, int] = {}  # piece index -> tasks still running
    load = [0] * len(actors)
    order = {id(p): i for i, p in enumerate(pieces)}

    def feed(i: int) -> None:
        while queue and load[i] < 2:
            piece = queue.popleft()
            k = order[id(piece)]
            refs = submit(actors[i], piece)
            left[k] = len(refs)
            load[i] += 1
            for j, ref in enumerate(refs):
                owner[ref] = (i, k, piece[j] if per_task else None)

    for i in range(len(actors)):
        feed(i)
    while owner:
        ready, _ = ray.wait(list(owner), num_returns=1)
        for ref in ready:
            i, k, frame = owner.pop(ref)
            result = _get(ray, ref, f"{what} {frame}" if frame is not None else what)
            done(pieces[k], result)
            left[k] -= 1
            if left[k] == 0:
                load[i] -= 1
                feed(i)


def _get(ray, refs, what: str, timeout: float | None = None):
    """ray.get, with a worker's own error (a user error, a node's bug) raised as it was, and a
    worker lost for good reported in one line."""
    from ray import exceptions as rex
    try:
        return ray.get(refs, timeout=timeout)
    except rex.GetTimeoutError:
        raise MreError(f"{what}: the workers did not start within {timeout:.0f} s (does the cluster have the "
                       "CPUs and GPUs they ask for?)", code="ray-timeout") from None
    except rex.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, MreError):
            raise _noted(cause, what) from None
        raise
    except rex.RayActorError as exc:
        raise MreError(f"{what}: its worker died and Ray's retries are used up ({_first_line(exc)}); the "
                       "frames written are kept: run again with --resume", code="worker-lost") from None


def _noted(exc: MreError, what: str) -> MreError:
    if not what.startswith("frame "):
        return exc
    first, *rest = exc.diagnostics
    return type(exc)(replace(first, message=f"{what}: {first.message}"), *rest)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:200] if text else type(exc).__name__


