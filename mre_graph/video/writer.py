"""Frames of one or more videos, encoded in frame order beside the rendering.

:class:`VideoWriter` has the interface of :class:`mre_graph.output.writers.FrameWriter` (``submit``,
``wait``, ``close``, ``abort``, ``on_written``), so ``mre render``'s frame loop drives either. A
frame is ``{video path: Image}``: each output (each slice of a spread) is a video of its own,
opened at the first frame. One thread converts and encodes the frames in the order they were
submitted (PyAV releases the GIL for both; the encoders run threads of their own), at most
``max_pending`` frames waiting, so memory stays flat. ``on_written(frame, encode_ms)`` is called
on the submitting thread once a frame is in every video.

The videos are written to temporaries beside their targets and renamed into place together
when complete: :meth:`close` at the end; :meth:`abort` (a failed frame, Ctrl-C) completes them
with the frames encoded so far, unless a write failed (a full disk) or none was encoded, when
nothing is kept. A second interruption while they are being completed discards them.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from ..errors import Code, MreError
from ..files import AtomicGroup
from ..imageio import png_pixels
from ..output.interrupts import ShieldedCondition
from .codecs import VideoSpec, container_of, require_av
from .stream import VideoFile

if TYPE_CHECKING:
    from ..image import Image


class VideoWriter:
    """Writes each frame's images into their videos, on a thread (``threaded=False``: in the
    submitting thread)."""

    def __init__(self, spec: VideoSpec, threaded: bool = True, max_pending: int = 3,
                 on_written: Callable[[int, float], None] | None = None):
        require_av()
        self.spec = spec
        self.workers = 1 if threaded else 0
        self.max_pending = max(1, max_pending)
        self.on_written = on_written
        self.written: list[int] = []  # frames in every video, in order
        self.failed_frame: int | None = None
        self.encode_ms = 0.0
        self.kept: dict[Path, int] = {}  # the videos renamed into place, and their frame counts
        self.notes: list[str] = []
        self.sizes: dict[Path, tuple[int, int]] = {}  # each video's frame size (odd sides padded)
        self._files: dict[Path, VideoFile] = {}
        self._group = AtomicGroup()
        self._cv = ShieldedCondition()  # Ctrl-C never leaves it held
        self._queue: deque[tuple[int, dict]] = deque()
        self._busy = False
        self._done: list[tuple[int, float]] = []  # encoded, not yet reported
        self._failure: BaseException | None = None
        self._broken = False  # a write failed: no file can be kept
        self._stopping = False
        self._ended = False
        self._thread = threading.Thread(target=self._work, name="mre-video", daemon=True) if threaded else None
        if self._thread:
            self._thread.start()

    @property
    def label(self) -> str:
        return "on the encoder thread" if self.workers else "in the render loop"

    # -- the submitting side -------------------------------------------------------------------
    def submit(self, frame: int, files: Mapping[Path, "Image"]) -> None:
        """Hand over a frame's images; waits while ``max_pending`` frames are queued. Raises the
        writer's failure, or an error for a frame that does not fit the videos (another size,
        another number of slices): the frames before it stay."""
        self._raise_failure()
        files = dict(files)
        if not self._files:
            self._open(frame, files)
        else:
            try:
                self._check(files)
            except MreError:
                self.failed_frame = frame
                self.wait()  # the frames before it go into the videos
                raise
        if not self._thread:
            self._encode(frame, files)
            self._report()
            self._raise_failure()
            return
        self._wait_for(lambda: len(self._queue) + self._busy < self.max_pending or self._failure is not None)
        with self._cv:
            if self._failure is None:
                self._queue.append((frame, files))
                self._cv.notify_all()
        self._raise_failure()

    def wait(self) -> None:
        """Until every submitted frame is encoded; raises the failure, if any."""
        self._wait_for(lambda: not self._queue and not self._busy)
        self._raise_failure()

    def close(self) -> None:
        """Encode every frame, complete the videos and rename them into place."""
        try:
            self.wait()
        except BaseException:
            self.abort()
            raise
        self._stop()
        self._end(keep=True, strict=True)

    def abort(self) -> None:
        """Stop: frames still queued are dropped; the videos are completed with the frames
        encoded so far (nothing is kept after a write failure, or with no frame). Raises only
        for an interruption while completing them (their files are deleted first)."""
        try:
            self._stop()
        except BaseException:  # interrupted while the thread finishes its frame: delete, do not touch
            self._ended = True
            self._group.discard()  # the thread may still write into the unlinked files: they go with it
            raise
        self._end(keep=not self._broken, strict=False)

    def kept_note(self, frames: Sequence[int] = ()) -> str:
        """What stays of a stopped sequence, for its message (completing the videos first)."""
        self.abort()
        if not self.kept:
            return "no video was written"
        return "; ".join(f"{path} holds frames {self.written[0]}..{self.written[n - 1]}, {n} frame"
                         f"{'s' if n != 1 else ''}" for path, n in self.kept.items())

    def report(self) -> list[str]:
        """What was written, a line each: the notes (padding), then each video's frame count,
        size, rate and encoder."""
        lines = [f"note: {note}" for note in self.notes]
        for path, count in self.kept.items():
            w, h = self.sizes[path]
            lines.append(f"wrote {path} ({count} frame{'s' if count != 1 else ''}, {w}x{h} at "
                         f"{self.spec.fps_text} fps, {self.spec.describe()})")
        return lines

    @property
    def pending(self) -> int:
        with self._cv:
            return len(self._queue) + self._busy

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()

    def _open(self, frame: int, files: dict) -> None:
        for path, image in files.items():
            h, w = image.pixels.shape[:2]
            try:
                video = VideoFile(self._group.temp(path), container_of(path), self.spec, w, h)
            except OSError as exc:  # the folder or the disk (PyAV's errno errors are OSErrors too)
                self._fail(frame, path, exc)
                self._raise_failure()
            except Exception as exc:  # noqa: BLE001 - the encoder refused the size or a setting
                self._fail(frame, path, exc, f"{self.spec.codec.name} refuses {w}x{h} at {self.spec.fps_text} fps")
                self._raise_failure()
            self._files[path] = video
            self.sizes[path] = video.frame_size
            if video.padded:
                self.notes.append(f"{path}: {w}x{h} padded to {video.frame_size[0]}x{video.frame_size[1]} "
                                  f"({self.spec.codec.pix_fmt} takes no odd side: the last column/row repeated)")

    def _check(self, files: dict) -> None:
        if set(files) != set(self._files):
            raise MreError(f"the outputs give {len(files)} image(s) where the first frame gave "
                           f"{len(self._files)}: a video keeps one image a frame (a spread's slice count must "
                           "not change)", code=Code.VIDEO_SHAPE)
        for path, image in files.items():
            h, w = image.pixels.shape[:2]
            if (w, h) != self._files[path].size:
                first = self._files[path].size
                raise MreError(f"{path} gets a {w}x{h} image after {first[0]}x{first[1]} ones: "
                               "a video keeps one size", code=Code.VIDEO_SHAPE)

    def _wait_for(self, ready: Callable[[], bool]) -> None:
        while True:
            with self._cv:
                if ready() or self._thread is None or not self._thread.is_alive():
                    break
                self._cv.wait(timeout=0.5)
            self._report()
        self._report()

    def _report(self) -> None:
        with self._cv:
            done, self._done = self._done, []
        for frame, ms in done:
            self.written.append(frame)
            self.encode_ms += ms
            if self.on_written:
                self.on_written(frame, ms)

    def _raise_failure(self) -> None:
        with self._cv:
            failure = self._failure
        if failure is not None:
            raise failure

    def _stop(self) -> None:
        """Drop what is queued and let the thread finish the frame it is on."""
        with self._cv:
            self._stopping = True
            self._queue.clear()
            self._cv.notify_all()
        if self._thread and self._thread is not threading.current_thread():
            self._thread.join()
        self._report()

    def _end(self, keep: bool, strict: bool) -> None:
        """Complete and rename the videos (``keep``) or delete them, once; a failure to complete
        them deletes them and is raised when ``strict``."""
        if self._ended:
            return
        self._ended = True
        if not keep or not self.written:
            self._discard()
            return
        try:
            for path, video in self._files.items():
                try:
                    video.finish()
                except Exception as exc:  # noqa: BLE001 - the disk filled up as the index was written
                    self._fail(self.written[-1], path, exc)
                    self._discard()
                    if strict:
                        self._raise_failure()
                    return
            counts = {path: video.count for path, video in self._files.items()}
            self._group.commit()
        except BaseException:  # a second Ctrl-C while completing: nothing half-done stays
            self._discard()
            raise
        self.kept = counts

    def _discard(self) -> None:
        for video in self._files.values():
            video.close_quietly()
        self._group.discard()

    # -- the encoding side ---------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._stopping:
                    self._cv.wait()
                if self._stopping:
                    return
                frame, files = self._queue.popleft()
                self._busy = True
            self._encode(frame, files)
            with self._cv:
                self._busy = False
                self._cv.notify_all()

    def _encode(self, frame: int, files: dict) -> None:
        t0 = time.perf_counter()
        for path, image in files.items():
            try:
                self._files[path].add(_pixels(image, frame))
            except Exception as exc:  # noqa: BLE001 - handed to the submitting thread
                self._fail(frame, path, exc)
                return
        with self._cv:
            self._done.append((frame, (time.perf_counter() - t0) * 1e3))

    def _fail(self, frame: int, path: Path, exc: BaseException, what: str | None = None) -> None:
        with self._cv:
            if self._failure is None:
                self._failure = MreError(f"{path}: {what}: {_reason(exc)}", code=Code.ENCODER_REFUSED) if what else \
                    MreError(f"cannot write {path}: {_reason(exc)}", code=Code.WRITE_FAILED)
                self.failed_frame = frame
            self._broken = True
            self._queue.clear()
            self._cv.notify_all()


def _pixels(image: "Image", frame: int):
    """The PNG's 8-bit pixels of an image (quantised here, with the frame's dither, where the GPU
    did not)."""
    if image.quantised:
        return image.pixels
    return png_pixels(image.pixels, image.encoding, True, frame, keep_alpha=image.alpha == "alpha",
                      value_range=image.meta.get("range"))


def _reason(exc: BaseException) -> str:
    """FFmpeg's own words for a failure: the system's (a full disk) or the library's last error."""
    av = require_av()
    if isinstance(exc, av.FFmpegError):
        log = getattr(exc, "log", None)
        detail = f" ({log[1]}: {log[2].strip()})" if log and log[2] else ""
        return f"{exc.strerror or type(exc).__name__}{detail}"
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__
