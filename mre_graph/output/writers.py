"""Writing frames' files in parallel: a bounded pool of writer threads, commits in frame order.

A job is one frame's files, ``{path: Image}``. A worker encodes them (PNG through zlib,
EXR through OpenEXR: both release the GIL, so threads run them in parallel) into
temporaries beside their targets; the frames are then renamed into place together
(:class:`mre_graph.files.AtomicGroup`), one frame after another in the order they were
submitted, so what a crash leaves visible is a run of complete frames. At most
``max_pending`` frames are submitted and not yet committed: ``submit`` waits for room, and
memory stays flat however long the sequence. ``on_written(frame, encode_ms)`` is called on
the submitting thread (from ``submit`` and ``wait``) for each frame committed, in order.

    with FramePipeline(session, ["image"], read="8bit") as frames, \
            FrameWriter(workers=4, png_level=1, on_written=progress) as writer:
        for result in frames.run(range(100)):
            writer.submit(result.frame, {Path(f"out_{result.frame:04d}.png"): result.images["image"][0]})
"""
from __future__ import annotations

import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

from ..errors import Code, Diagnostic, Location, MreError
from ..files import AtomicGroup
from ..image import Image
from ..imageio import (EXR_SUFFIXES, ImageError, exr_attributes, is_colour, write_exr_channels, write_exr_parts,
                      write_image, write_png8)
from .interrupts import ShieldedCondition
from .layers import Layers, exr_channels, layered_attributes, layered_parts, pass_name


def default_workers() -> int:
    """One writer thread per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def write_file(path: str | Path, image: "Image | Layers", frame: int = 0, png_level: int = 6,
               dither: bool = True, png_bits: int = 8) -> None:
    """Write one image where ``path`` says, in place (callers hand a temporary): a PNG (8-bit:
    already quantised pixels as they are, float pixels quantised on the CPU with the frame's
    dither, or to 16 bits with ``png_bits=16``; a texture's ``meta["range"]``, such as a normal's
    [-1, 1], mapped to the PNG's range) or an EXR (:func:`~mre_graph.output.layers.exr_channels`;
    :class:`Layers`: one multi-layer file)."""
    path = Path(path)
    exr = path.suffix.lower() in EXR_SUFFIXES
    if isinstance(image, Layers):
        if not exr:
            raise ValueError(f"{path}: several outputs in one file go to EXR files only")
        write_exr_parts(path, layered_parts(image), layered_attributes(image), atomic=False)
        return
    if image.quantised:
        if exr:
            raise ValueError(f"{path}: 8-bit pixels go to PNG files, not EXR")
        write_png8(path, image.pixels, atomic=False, level=png_level, srgb=is_colour(image.encoding))
        return
    if exr:
        write_exr_channels(path, exr_channels(image), exr_attributes(image), atomic=False)
        return
    write_image(path, image.pixels, encoding=image.encoding, dither=dither, alpha=image.alpha == "alpha",
                atomic=False, frame=frame, png_level=png_level, value_range=image.meta.get("range"),
                png_bits=png_bits)


def write_files(files: Mapping[Path, "Image"], group: AtomicGroup, frame: int = 0, png_level: int = 6,
                dither: bool = True, png_bits: int = 8) -> None:
    """Write a frame's files into the temporaries of ``group``; a failure is an MreError naming
    the file (``write-failed``)."""
    for target, image in files.items():
        try:
            write_file(group.temp(target), image, frame, png_level, dither, png_bits)
        except (ImageError, OSError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise MreError(f"{target}: cannot write: {reason}", code=Code.WRITE_FAILED) from None


@dataclass(eq=False)
class _Job:
    frame: int
    files: Mapping[Path, "Image"]
    group: AtomicGroup = field(default_factory=AtomicGroup)
    done: bool = False
    error: BaseException | None = None
    encode_ms: float = 0.0

    def __post_init__(self) -> None:
        self.paths = tuple(self.files)


class FrameWriter:
    """Writes frames' files on ``workers`` threads (0: in the submitting thread, one frame at a
    time), at most ``max_pending`` frames at once, committed in submission order.

    The first failure stops the writer: frames before it are committed, the failing one and
    those after it are discarded (their temporaries deleted), and ``submit``/``wait`` raise it;
    ``failed_frame`` names its frame. ``written`` lists the frames committed, in order."""

    def __init__(self, workers: int | None = None, max_pending: int | None = None, png_level: int = 6,
                 dither: bool = True, on_written: Callable[[int, float], None] | None = None, png_bits: int = 8):
        self.workers = default_workers() if workers is None else max(0, int(workers))
        self.max_pending = max(1, max_pending if max_pending is not None else self.workers + 2)
        self.png_level, self.png_bits = png_level, png_bits
        self.dither = dither
        self.on_written = on_written
        self.written: list[int] = []
        self.committed: list[int] = []  # every frame committed, recorded under the lock as it is
        self.failed_frame: int | None = None
        self.encode_ms = 0.0  # summed over the frames committed
        self.peak_pending = 0
        self._cv = ShieldedCondition()  # Ctrl-C never leaves it held
        self._jobs: deque[_Job] = deque()  # submitted, not committed or discarded, in order
        self._queue: deque[_Job] = deque()  # waiting for a worker
        self._committed: list[_Job] = []  # committed, not yet reported
        self._failure: BaseException | None = None
        self._stopping = False
        self._threads = [threading.Thread(target=self._work, name=f"mre-writer-{i}", daemon=True)
                         for i in range(self.workers)]
        for thread in self._threads:
            thread.start()

    # -- the submitting side -------------------------------------------------------------------
    def submit(self, frame: int, files: Mapping[Path, "Image"]) -> None:
        """Hand over a frame's files; waits while ``max_pending`` frames are in flight. Raises
        the writer's failure, if it failed."""
        self._wait_for(lambda: len(self._jobs) < self.max_pending or self._failure is not None)
        job = _Job(frame, dict(files))
        with self._cv:
            if self._failure is None:
                self._jobs.append(job)
                self.peak_pending = max(self.peak_pending, len(self._jobs))
                if self.workers:
                    self._queue.append(job)
                    self._cv.notify_all()
        self._raise_failure()
        if not self.workers:
            self._encode(job)
            with self._cv:
                self._finish(job)
            self._report()
            self._raise_failure()

    def wait(self) -> None:
        """Until every submitted frame is committed or discarded; raises the failure, if any."""
        self._wait_for(lambda: not self._jobs)
        self._raise_failure()

    def abort(self) -> None:
        """Stop: frames not committed yet are discarded (a worker busy with one deletes its
        temporaries when it is done); committed ones stay."""
        with self._cv:
            self._stopping = True
            self._queue.clear()
            for job in self._jobs:
                if job.done:
                    job.group.discard()
            self._jobs.clear()
            self._cv.notify_all()

    def close(self) -> None:
        """Wait for every frame, then stop the threads."""
        try:
            self.wait()
        finally:
            self.abort()
            for thread in self._threads:
                thread.join()

    def settle(self, timeout: float = 60.0) -> None:
        """After :meth:`abort`: let each thread finish the file it is busy with (a stopped render
        leaves no temporary) and report the frames committed meanwhile."""
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=timeout)
        self._report()
        # a signal can stop the submitting thread inside a report, between taking committed frames
        # and reporting them: what was committed is on disk, and reported here
        with self._cv:
            reported = set(self.written)
            missed = [frame for frame in self.committed if frame not in reported]
        for frame in missed:
            self.written.append(frame)
            if self.on_written:
                self.on_written(frame, 0.0)

    def __enter__(self) -> "FrameWriter":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()

    @property
    def label(self) -> str:
        """Where frames are encoded, for the summary line."""
        if not self.workers:
            return "in the render loop"
        return f"on {self.workers} writer{'s' if self.workers != 1 else ''}"

    def kept_note(self, frames: Sequence[int]) -> str:
        """What stays of a stopped sequence, for its message: every frame committed."""
        done = sorted(frames)
        return f"frames {done[0]}..{done[-1]} are written and kept" if done else "no frame was written"

    @property
    def pending(self) -> int:
        """Frames submitted and not yet committed or discarded."""
        with self._cv:
            return len(self._jobs)

    def _wait_for(self, ready: Callable[[], bool]) -> None:
        """Wait (reporting committed frames meanwhile) until ``ready()``, checked under the lock."""
        while True:
            with self._cv:
                if ready() or self._stopping:
                    break
                self._cv.wait(timeout=0.5)
            self._report()
        self._report()

    def _report(self) -> None:
        with self._cv:
            jobs, self._committed = self._committed, []
        for job in jobs:  # the callback first: cut short by a signal, settle() reports the frame again
            if self.on_written:
                self.on_written(job.frame, job.encode_ms)
            self.written.append(job.frame)
            self.encode_ms += job.encode_ms

    def _raise_failure(self) -> None:
        with self._cv:
            failure = self._failure
        if failure is not None:
            raise failure

    # -- the workers ---------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._stopping:
                    self._cv.wait()
                if self._stopping:
                    return
                job = self._queue.popleft()
                skip = self._failure is not None
            if not skip:
                self._encode(job)
            with self._cv:
                self._finish(job)

    def _encode(self, job: _Job) -> None:
        t0 = time.perf_counter()
        try:
            write_files(job.files, job.group, job.frame, self.png_level, self.dither, self.png_bits)
        except BaseException as exc:  # noqa: BLE001 - handed to the submitting thread
            job.error = exc
            job.group.discard()
        job.files = {}  # written: the pixels may go
        job.encode_ms = (time.perf_counter() - t0) * 1e3

    def _finish(self, job: _Job) -> None:
        """(With the lock.) Mark a job done and commit, in order, every frame that can be."""
        job.done = True
        if self._stopping:
            job.group.discard()
        while self._jobs and self._jobs[0].done:
            head = self._jobs.popleft()
            if self._failure is None and head.error is not None:
                self._failure, self.failed_frame = head.error, head.frame
            if self._failure is not None:
                head.group.discard()
                continue
            try:
                head.group.commit()
            except OSError as exc:
                head.group.discard()
                target = head.paths[0] if head.paths else f"frame {head.frame}"
                self._failure = MreError(f"{target}: cannot write: {exc.strerror or exc}", code=Code.WRITE_FAILED)
                self.failed_frame = head.frame
                continue
            self.committed.append(head.frame)
            self._committed.append(head)
        if self._failure is not None:  # what still waits for a worker will not be written
            for queued in self._queue:
                queued.done = True
            self._queue.clear()
            while self._jobs and self._jobs[0].done:
                self._jobs.popleft().group.discard()
        self._cv.notify_all()


def output_files(spread: list, path: Path, name: str, where: Location | None = None) -> dict[Path, object]:
    """One output's files: ``path`` for a single slice, ``path_I`` for each slice of a spread
    (``where``: the output's entry in the patch, named by an empty spread's error)."""
    if not spread:
        raise MreError(Diagnostic(f"output '{name}' is an empty spread: nothing to write", where,
                                  code=Code.EMPTY_OUTPUT))
    files: dict[Path, object] = {}
    for i, value in enumerate(spread):
        target = path if len(spread) == 1 else path.with_name(f"{path.stem}_{i}{path.suffix}")
        if not isinstance(value, Image):
            raise MreError(f"output '{name}' gave a {type(value).__name__}, not an image: nothing to write "
                           f"to {target}", code=Code.NOT_A_TEXTURE)
        files[target] = value
    return files


def frame_files(images: Mapping[str, list], targets: Mapping[str, Path],
                where: Callable[[str], Location | None] = lambda name: None) -> dict[Path, "Image | Layers"]:
    """One frame's files: each output's (:func:`output_files`), and where several outputs share a
    target (an EXR: see :func:`~mre_graph.output.naming.output_path`), one :class:`Layers` file
    with a pass for each output (each slice of a spread: ``NAME_I``)."""
    by_target: dict[Path, list[str]] = {}
    for name, target in targets.items():
        by_target.setdefault(Path(target), []).append(name)
    files: dict[Path, object] = {}
    for target, names in by_target.items():
        if len(names) == 1:
            files.update(output_files(images[names[0]], target, names[0], where(names[0])))
            continue
        passes: dict[str, Image] = {}
        for name in names:
            slices = list(output_files(images[name], target, name, where(name)).values())
            for k, image in enumerate(slices):
                passes[pass_name(name if len(slices) == 1 else f"{name}_{k}", image, passes)] = image
        files[target] = Layers(passes)
    return files


def write_output(spread: list, path: Path, name: str, group: AtomicGroup) -> None:
    """Write one output's spread (``path``, or ``path_I`` per slice) into an atomic group."""
    write_files(output_files(spread, path, name), group)
