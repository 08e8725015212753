"""A sequence worker: one process, one GL context on one device, one session of the patch.

The driver wraps :class:`FrameWorker` as a Ray actor. Each ``render`` call is one frame:
the frame's state is injected (exact mode) or warmed up (preroll), the outputs are
rendered and written straight into the output folder, atomically (a frame's files appear
together or not at all), so a worker that dies loses at most the frame it was on and Ray's
retry renders that frame again. For a video, ``render_images`` returns the frame's 8-bit
pixels instead, for the driver to encode in frame order. Writing from the workers keeps the driver off the data
path: on a cluster the folder must be shared (the same path on every machine), which the
worker checks when it starts.
"""
from __future__ import annotations

import os
import socket
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import Code, MreError
from ..files import atomic_group
from ..gl.textures import Texture

EGL_DEVICE_VARIABLE = "MRE_EGL_DEVICE"


@dataclass(frozen=True)
class Fault:
    """For tests: the worker's process exits while writing ``frame`` (its temporary files
    written, none renamed), once: ``marker`` is created first, and a worker that finds it
    carries on."""

    frame: int
    marker: str


@dataclass(frozen=True)
class Job:
    """What every worker needs to open the same session and render its frames."""

    patch: str
    outputs: tuple[str, ...]
    size: tuple[int, int] | None = None
    sets: tuple[str, ...] = ()
    plugins: tuple[str, ...] = ()
    backend: str = "auto"
    pass_mode: str = "auto"
    delays: tuple[str, ...] = ()  # the FrameDelays of the plan
    latched: tuple[str, ...] = ()  # NODE.PIN of what they latch (a preroll's warm-up frames)
    updates: tuple[str, ...] = ()  # exact mode: the Adaptations whose inputs the first phase collects
    first: int = 0  # the range's first frame: every FrameDelay starts there
    frontier: tuple[str, ...] = ()  # exact mode: NODE.PIN the first phase holds for the second
    preroll: int = 0
    stats: bool = False
    png_level: int = 6  # as the serial run writes them (mre render: 1 for sequences)
    gpu_encode: bool = True  # PNG pixels display-encoded on the GPU (--encode)
    folder_marker: str | None = None  # a file in the output folder that every worker must see
    threads: int = 1  # llvmpipe threads of a worker without a GPU
    fault: Fault | None = field(default=None, compare=False)


def egl_device(gpu_ids: list) -> int | None:
    """The EGL device of a worker: ``MRE_EGL_DEVICE`` if set, else its first Ray GPU id (Ray's
    ids are the machine's GPU indices, which NVIDIA's EGL lists in the same, PCI, order on
    machines of one GPU model), else None: the default device (llvmpipe without a GPU)."""
    override = os.environ.get(EGL_DEVICE_VARIABLE, "").strip()
    if override:
        return int(override)
    for gid in gpu_ids:
        try:
            return int(gid)
        except (TypeError, ValueError):  # a GPU named by UUID: leave the choice to the driver
            return None
    return None


class FrameWorker:
    """One session on one device; renders frames of a sequence one call at a time."""

    def __init__(self, job: Job, gpu_ids: list | None = None):
        self.job = job
        self.error: BaseException | None = None
        self.warm: tuple[int, int] | None = None  # (chunk start, next frame whose state is ready)
        self.held: dict[int, dict[str, list]] = {}  # exact mode: frame -> the frontier's outputs (first phase)
        self.device = egl_device(gpu_ids or [])
        self.pipeline = None  # read-backs and encoding as the serial run does them
        if not gpu_ids:
            os.environ.setdefault("LP_NUM_THREADS", str(job.threads))
        try:
            self.session = self._open()
        except MreError as exc:  # kept and raised by every call, so the driver gets the user error
            self.error = exc

    def _open(self):
        job = self.job
        if job.folder_marker and not Path(job.folder_marker).exists():
            folder = Path(job.folder_marker).parent
            raise MreError(f"the output folder {folder} is not visible from the worker on {socket.gethostname()}: "
                           "--ray writes frames from the workers, so the folder must be shared (the same path on "
                           "every machine)", code=Code.FOLDER_NOT_SHARED)
        from ..session import Session
        session = Session.open(job.patch, size=job.size, plugins=job.plugins, backend=job.backend,
                               pass_mode=job.pass_mode, device=self.device)
        for assignment in job.sets:
            session.set_from_text(assignment)
        return session

    def _check(self) -> None:
        if self.error is not None:
            raise self.error

    def describe(self) -> dict:
        """Where this worker runs: host, process, EGL device and GL renderer."""
        self._check()
        gpu = self.session.gpu
        return {"host": socket.gethostname(), "pid": os.getpid(), "device": self.device,
                "renderer": gpu.renderer, "pass_mode": self.session.pass_mode}

    def prepare(self, frames: list[int], hold: list[int]) -> dict[int, dict[str, dict[str, list]]]:
        """Exact mode's first phase: each frame's Adaptation inputs, every FrameDelay on its first
        frame (``previous`` is its ``initial``), rendering only what does not depend on the state;
        for the frames in ``hold`` the frontier's outputs are kept for :meth:`render`."""
        self._check()
        self.warm = None
        session, keep = self.session, set(hold)
        result = {}
        for frame in frames:
            for delay in self.job.delays:
                session.set_delayed(delay, None)
            result[frame], kept = session.scheduler.input_spreads(
                list(self.job.updates), frame, self.job.frontier if frame in keep else ())
            if kept:
                self._drop(frame)
                self.held[frame] = kept
        return result

    def render(self, frame: int, targets: dict[str, str], inject: dict[str, list | None] | None,
               chunk_start: int) -> dict:
        """Render one frame and write its outputs. ``inject`` (exact mode) gives what each
        FrameDelay outputs on this frame; None (preroll) warms the state up from
        ``chunk_start - preroll`` (or the range's first frame) unless it is ready."""
        from ..output.writers import frame_files, write_files
        result = self._evaluate(frame, targets, inject, chunk_start)
        with atomic_group() as group:
            write_files(frame_files({name: result.images[name] for name in self.job.outputs},
                                    {name: Path(targets[name]) for name in self.job.outputs}), group, frame,
                        self.job.png_level)
            self._maybe_fail(frame)
        return self._done(frame, chunk_start)

    def render_images(self, frame: int, targets: dict[str, str], inject: dict[str, list | None] | None,
                      chunk_start: int) -> tuple[dict, dict[str, list]]:
        """Render one frame as :meth:`render` does, and return its images instead of writing them
        (a video's frames are encoded by the driver, in frame order): (what ``render`` returns,
        output -> spread of the 8-bit Images a PNG would store)."""
        result = self._evaluate(frame, targets, inject, chunk_start)
        self._maybe_fail(frame)
        return self._done(frame, chunk_start), result.images

    def _evaluate(self, frame: int, targets: dict[str, str], inject: dict[str, list | None] | None,
                  chunk_start: int):
        from ..frames import FramePipeline
        from ..imageio import PNG_SUFFIXES
        from ..video import is_video
        self._check()
        session = self.session
        if inject is None:
            self._warm_up(chunk_start, frame)
        else:
            for delay, spread in inject.items():
                session.set_delayed(delay, spread)
        try:  # after a restart nothing is held: the whole frame is rendered, to the same pixels
            if self.pipeline is None:
                eight_bit = [n for n in self.job.outputs
                             if Path(targets[n]).suffix.lower() in PNG_SUFFIXES or is_video(targets[n])]
                kinds = {name: "8bit" if name in eight_bit else "native" for name in self.job.outputs}
                self.pipeline = FramePipeline(session, self.job.outputs, read=kinds, depth=1,
                                              gpu_encode=self.job.gpu_encode)
            result, = self.pipeline.submit(frame, pinned=self._pinned(frame))
        finally:
            self._drop(frame)
        return result

    def _done(self, frame: int, chunk_start: int) -> dict:
        self.warm = (chunk_start, frame + 1)
        session = self.session
        return {"frame": frame, "state": self._state(), "pid": os.getpid(), "host": socket.gethostname(),
                "stats": session.stats.to_dict() if self.job.stats and session.stats else None}

    def _pinned(self, frame: int) -> dict[str, dict[str, list]] | None:
        held = self.held.get(frame)
        if held is None:
            return None
        pinned: dict[str, dict[str, list]] = {}
        for name, spread in held.items():
            node, _, pin = name.rpartition(".")
            pinned.setdefault(node, {})[pin] = spread
        return pinned

    def _drop(self, frame: int) -> None:
        for spread in self.held.pop(frame, {}).values():
            for value in spread:
                if isinstance(value, Texture):
                    value.release()

    def _reset(self) -> None:
        for delay in self.job.delays:
            self.session.set_delayed(delay, None)

    def _warm_up(self, chunk_start: int, frame: int) -> None:
        """Evaluate only what the FrameDelays latch over the frames before ``frame`` that this
        session has not seen: from the warm-up's start after a reset, else from where it is."""
        if not self.job.delays:
            return
        if self.warm is not None and self.warm[0] == chunk_start and self.warm[1] <= frame:
            start = self.warm[1]
        else:
            self._reset()
            start = max(self.job.first, chunk_start - self.job.preroll)
        scheduler = self.session.scheduler
        for f in range(start, frame):
            scheduler.evaluate(self.job.latched, f)
            scheduler.finish_frame()

    def _state(self) -> dict[str, list]:
        """What each FrameDelay latched at the end of the frame, where it is a number (or a
        list of numbers), for the driver's check and report."""
        state = {}
        for name in self.job.latched:
            spread = self.session.value(name)
            if spread is not None and all(_is_plain(v) for v in spread):
                state[name] = list(spread)
        return state

    def _maybe_fail(self, frame: int) -> None:
        fault = self.job.fault
        if fault is not None and fault.frame == frame and not os.path.exists(fault.marker):
            Path(fault.marker).touch()
            os._exit(17)  # as a machine that goes away: no clean-up, temporary files left behind


def _is_plain(value) -> bool:
    if isinstance(value, (list, tuple)):
        return all(_is_plain(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)
