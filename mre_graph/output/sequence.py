"""The frame loop of ``mre render``: frames through the read-back pipeline into the writers.

Each frame is evaluated and its outputs queued for read-back (:mod:`mre_graph.frames`);
frames whose pixels arrived go to the writer threads (:mod:`mre_graph.output.writers`), which
commit them in frame order. Progress and ``--stats`` lines count frames written, not
frames submitted. A failure at frame N first lets the frames before it finish, so the
error can say which frames are written and kept.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from ..video.writer import VideoWriter

from ..errors import Location, MreError
from ..frames import FramePipeline, FrameResult
from ..imageio import is_readable_image
from ..video.codecs import VideoSpec
from .naming import frame_digits
from .progress import Progress
from .writers import FrameWriter, frame_files


@dataclass(frozen=True)
class WriteOptions:
    """How ``mre render`` reads frames back and writes them."""

    read: str  # "8bit" (PNG, video) or "native" (EXR: half stays half; 16-bit PNG)
    workers: int | None = None  # writer threads; None: one per core; 0: in the render loop
    png_level: int = 6
    png_bits: int = 8  # 16: PNGs quantised on the writer threads from the native read-back
    gpu_encode: bool = True
    video: VideoSpec | None = None  # the targets are videos, every frame into the same files

    def writer(self, on_written: Callable[[int, float], None]) -> "FrameWriter | VideoWriter":
        """The writer of these options: PNG/EXR files a frame, or videos."""
        if self.video is not None:
            from ..video.writer import VideoWriter
            return VideoWriter(self.video, threaded=self.workers != 0, on_written=on_written)
        return FrameWriter(self.workers, png_level=self.png_level, on_written=on_written, png_bits=self.png_bits)


def with_progress_note(exc: MreError, kept: str, frame_range: range, frame: int | None) -> MreError:
    """A failure in a sequence says which frame failed (None: none did, the end went wrong) and
    what is kept (``kept``: the writer's ``kept_note``)."""
    if len(frame_range) <= 1:
        return exc
    first, *rest = exc.diagnostics
    where = f"frame {frame}: " if frame is not None else ""
    return type(exc)(replace(first, message=f"{where}{first.message} ({kept})"), *rest)


class SequenceRender:
    """Renders ``frames`` of ``wanted`` outputs to the files ``targets(frame)`` names."""

    def __init__(self, session, wanted: list[str], frames: range, targets: Callable[[int], dict[str, Path]],
                 options: WriteOptions, stateful: bool = False, dump_root: Path | None = None,
                 stats: bool = False, resume: bool = False, progress: "Progress | None" = None):
        self.session = session
        self.wanted = wanted
        self.frames = frames
        self.targets = targets
        self.options = options
        self.stateful = stateful
        self.dump_root = dump_root
        self.stats = stats
        self.warnings: dict[str, None] = {}  # what nodes warned of (ctx.warn), in order, once each
        self.resume = resume
        self.progress = progress
        self.written: list[int] = []  # frames on disk: written by this run, or kept by --resume
        self._on_disk: set[int] = set()  # the same, to look up
        self.encoded = 0  # frames this run wrote
        self.totals = {"render_ms": 0.0, "readback_ms": 0.0, "encode_ms": 0.0}
        self._results: dict[int, FrameResult] = {}
        self._start = 0.0
        self._end: float | None = None
        self.pipeline: FramePipeline | None = None
        self.writer: "FrameWriter | VideoWriter | None" = None

    # -- the loop ------------------------------------------------------------------------------
    def run(self) -> None:
        options = self.options
        self.writer = options.writer(self._on_written)
        depth = 1 if self.writer.workers == 0 else 2
        self.pipeline = FramePipeline(self.session, self.wanted, read=options.read, depth=depth,
                                      gpu_encode=options.gpu_encode)
        self._start = time.perf_counter()
        try:
            for frame in self.frames:
                if self.resume and all(is_readable_image(p) for p in self.targets(frame).values()):
                    if not self.stateful:
                        self._kept(frame)
                        continue
                    self._submit(frame, read=False)  # FrameDelay state must see every frame
                else:
                    self._submit(frame, read=True)
            self._hand(self.pipeline.drain())
            self._wait()
            try:
                self.writer.close()  # a video is completed here: its index written, renamed into place
            except MreError as exc:
                raise with_progress_note(exc, self.kept_note(), self.frames, None) from exc
            self._end = time.perf_counter()
        finally:
            self.writer.abort()
            self._settle_writer()
            self.pipeline.close()
            if self.progress:
                self.progress.done()  # an error goes on a line of its own

    def _submit(self, frame: int, read: bool) -> None:
        dumper = self._dumper(frame)
        try:
            try:
                done = self.pipeline.submit(frame, read)
            except MreError as exc:
                self._settle()  # the frames before this one are finished first
                noted = with_progress_note(exc, self.kept_note(), self.frames, frame)
                if noted is exc:
                    raise
                raise noted from exc
            if dumper:
                dumper.contact_sheet()  # the frame's dump is renamed into place, complete
        except BaseException:
            if dumper:
                dumper.discard()  # a failed frame leaves no partial dump folder
            raise
        self._hand(done)

    def _where(self, name: str) -> Location | None:
        """Where the patch declares output ``name`` (file:line:col of its entry)."""
        ref = self.session.graph.spec.outputs.get(name)
        return ref.loc if ref is not None else None

    def _dumper(self, frame: int):
        if not self.dump_root:
            return None
        from ..dump import Dumper
        folder = self.dump_root / f"{frame:0{max(4, frame_digits(self.frames))}d}" if len(self.frames) > 1 \
            else self.dump_root
        dumper = Dumper(folder, self.session.graph.outputs)
        dumper.make_folder()
        self.session.scheduler.observer = dumper
        return dumper

    def _hand(self, results: list[FrameResult]) -> None:
        """Frames that came back go to the writer (an evaluated-only frame is already on disk)."""
        for result in results:
            if result.images is None:
                self._kept(result.frame)
                continue
            targets = self.targets(result.frame)
            try:
                files = frame_files({name: result.images[name] for name in self.wanted},
                                    {name: targets[name] for name in self.wanted}, self._where)
            except MreError as exc:
                self._wait()  # the frames before this one; those after it are not written
                raise with_progress_note(exc, self.kept_note(), self.frames, result.frame) from exc
            self._results[result.frame] = result
            try:
                self.writer.submit(result.frame, files)
            except MreError as exc:
                self._fail_write(exc)

    def _settle(self) -> None:
        """Read back and write what is in flight (a later failure waits for these frames)."""
        self._hand(self.pipeline.drain())
        self._wait()

    def _wait(self) -> None:
        try:
            self.writer.wait()
        except MreError as exc:
            self._fail_write(exc)

    def _fail_write(self, exc: MreError):
        self.writer.abort()
        frame = self.writer.failed_frame if self.writer.failed_frame is not None else self.frames[0]
        noted = with_progress_note(exc, self.kept_note(), self.frames, frame)
        if noted is exc:
            raise exc
        raise noted from exc

    # -- what was written ----------------------------------------------------------------------
    def kept_note(self) -> str:
        """What a stopped sequence leaves: 'frames 0..6 are written and kept', or which frames
        each video holds (completing the videos first)."""
        if self.writer is None:
            return "no frame was written"
        return self.writer.kept_note(self.written)

    @property
    def skipped(self) -> int:
        """Frames ``--resume`` found already written and did not write again."""
        return len(self.written) - self.encoded

    def interrupted_note(self) -> str:
        """The line an interrupted render ends with: which frames are on disk, and how to go on
        ('interrupted after 12 of 100 frames: f_0000.png ... f_0011.png kept (complete files
        only); rerun with --resume to go on'); a video says what it holds."""
        if self.options.video is not None or self.writer is None:
            return f"interrupted ({self.kept_note()})"
        done = sorted(self.written)
        head = f"interrupted after {len(done)} of {len(self.frames)} frame{'s' if len(self.frames) != 1 else ''}"
        if not done:
            return f"{head}: no frame was written"
        first, last = self.targets(done[0]), self.targets(done[-1])
        files = ", ".join(first[name].name if done[0] == done[-1] else f"{first[name].name} ... {last[name].name}"
                          for name in self.wanted)
        return f"{head}: {files} kept (complete files only); rerun with --resume to go on"

    def _settle_writer(self) -> None:
        """After ``abort``: let the writer threads finish the file each is busy with (deleting its
        temporary: an interrupted render leaves none) and count the frames committed meanwhile."""
        if isinstance(self.writer, FrameWriter):  # a video completes or drops itself
            self.writer.settle()

    def _kept(self, frame: int) -> None:
        self.written.append(frame)
        self._on_disk.add(frame)
        self._step()

    def _on_written(self, frame: int, encode_ms: float) -> None:
        if frame in self._on_disk:  # reported again after a signal cut the first report short
            return
        self.written.append(frame)
        self._on_disk.add(frame)
        self.encoded += 1
        result = self._results.pop(frame, None)
        if result is None:  # the report a signal cut short had taken it: the frame is on disk
            self._step()
            return
        if result.stats is not None:
            self.warnings.update(dict.fromkeys(w for notes in result.stats.notes.values()
                                               for w in notes.get("warnings", ())))
        self.totals["render_ms"] += result.render_ms
        self.totals["readback_ms"] += result.readback_ms
        self.totals["encode_ms"] += encode_ms
        if self.stats and result.stats is not None:
            line = result.stats.to_dict()
            line.update(render_ms=round(result.render_ms, 4), readback_ms=round(result.readback_ms, 4),
                        encode_ms=round(encode_ms, 4), fps=round(self.fps, 4))
            print(json.dumps(line), flush=True)
        self._step()

    def _step(self) -> None:
        if self.progress:
            self.progress.step(len(self.written))

    @property
    def fps(self) -> float:
        """Frames this run wrote per second of wall time so far."""
        return self.encoded / max(self.elapsed, 1e-9)

    @property
    def elapsed(self) -> float:
        return (self._end or time.perf_counter()) - self._start

    def summary(self) -> str:
        """' in 4.1 s: 14.6 frames/s (per frame: render 30 ms, read-back 4 ms, encode 120 ms on 2 writers)'."""
        if not self.encoded:
            return ""
        n = self.encoded
        t = self.totals
        where = self.writer.label if self.writer else "in the render loop"
        return (f" in {self.elapsed:.1f} s: {self.fps:.3g} frames/s (per frame: render "
                f"{t['render_ms'] / n:.1f} ms, read-back {t['readback_ms'] / n:.1f} ms, encode "
                f"{t['encode_ms'] / n:.1f} ms {where})")
