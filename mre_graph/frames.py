"""Sequences at the GPU's pace: frames evaluated one after another, their read-backs in flight.

For each frame the scheduler evaluates the outputs, then every texture output is queued
for read-back (:mod:`mre_graph.gl.readback`), for PNG outputs through the GPU's 8-bit
encoder (:mod:`mre_graph.gl.encode`), and the frame is finished at once: its textures go
back to the pool while the copies run in the GPU's command order. A frame's pixels are
mapped only once ``depth - 1`` later frames were submitted, so with ``depth=2`` frame
N + 1 renders while frame N is copied. Results come out in frame order.

    with FramePipeline(session, ["image"], read="8bit") as pipeline:
        for result in pipeline.run(range(100)):
            result.images["image"][0].pixels      # uint8 HxWxC, as a PNG stores it
"""
from __future__ import annotations

import time
import weakref
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Literal, Mapping, Protocol, Sequence

from .gl.encode import DisplayEncoder, supported
from .gl.readback import BufferPool, PendingRead
from .gl.sync import fences
from .gl.textures import Texture
from .imageio import png_pixels
from .scheduler import FrameStats

if TYPE_CHECKING:
    from .gl.gpu import GPU
    from .graph import Graph
    from .scheduler import Scheduler

ReadKind = Literal["float", "native", "8bit"]
READ_KINDS: tuple[str, ...] = ("float", "native", "8bit")
_ENCODERS: "weakref.WeakKeyDictionary[GPU, DisplayEncoder]" = weakref.WeakKeyDictionary()


class Renderable(Protocol):
    """What the pipeline needs of a session (:class:`mre_graph.session.Session` is one)."""

    gpu: "GPU"
    graph: "Graph"
    scheduler: "Scheduler"


def encoder_for(gpu: "GPU") -> DisplayEncoder:
    """The 8-bit encoder of a GPU (its passes compiled once per process)."""
    encoder = _ENCODERS.get(gpu)
    if encoder is None:
        encoder = _ENCODERS[gpu] = DisplayEncoder(gpu.ctx)
    return encoder


@dataclass
class FrameResult:
    """One frame as it came back. ``images`` maps each output to its spread of
    :class:`~mre_graph.session.Image` (values stay as they are); None for a frame that was
    evaluated without being read (``submit(frame, read=False)``)."""

    frame: int
    images: dict[str, list] | None
    stats: FrameStats | None
    render_ms: float  # evaluation and queuing the read-backs (CPU wall time)
    readback_ms: float = 0.0  # waiting for the copies, mapping and decoding them


@dataclass
class _InFlight:
    frame: int
    pending: dict[str, list] | None
    stats: FrameStats | None
    render_ms: float
    fence: int | None = None


class FramePipeline:
    """Evaluates frames of a session and reads their outputs back asynchronously.

    ``read`` says how each output comes back (one kind for all, or per output name):
    ``float`` (float32), ``native`` (the storage type: float16 for half textures, what an
    EXR writer takes) or ``8bit`` (the PNG's uint8 pixels, encoded on the GPU; where the GPU
    cannot, float32 for a writer to encode, see ``Image.quantised``, unless ``cpu_quantise``
    asks for it here). ``depth`` frames are in flight at most (1: each frame is read before
    the next renders). ``fold``: a node whose output is only encoded to 8 bits here may fold
    its last pass into the encode (:meth:`EvalContext.run_pass`; the same bytes either way)."""

    def __init__(self, session: Renderable, outputs: Sequence[str], read: str | Mapping[str, str] = "float",
                 depth: int = 2, dither: bool = True, gpu_encode: bool = True, cpu_quantise: bool = False,
                 fold: bool = True):
        if depth < 1:
            raise ValueError("depth must be at least 1")
        kinds = dict(read) if isinstance(read, Mapping) else {name: read for name in outputs}
        for name in outputs:
            if kinds.get(name) not in READ_KINDS:
                raise ValueError(f"read kind for '{name}' must be one of {', '.join(READ_KINDS)}, "
                                 f"got {kinds.get(name)!r}")
        self.session = session
        self.outputs = tuple(outputs)
        self.kinds = kinds
        self.depth = depth
        self.dither = dither
        self.gpu_encode = gpu_encode
        self.cpu_quantise = cpu_quantise
        self.encoded = frozenset(name for name in self.outputs if kinds[name] == "8bit") \
            if fold and gpu_encode and session.gpu.ctx.version_code >= 430 else frozenset()
        self.buffers = BufferPool(session.gpu.ctx, keep=4 * depth * max(1, len(self.outputs)))
        self._fences = fences(session.gpu.ctx)
        self._flight: deque[_InFlight] = deque()

    # -- frames --------------------------------------------------------------------------------
    def submit(self, frame: int, read: bool = True, pinned: Mapping[str, Mapping[str, list]] | None = None
               ) -> list[FrameResult]:
        """Evaluate a frame and queue its read-backs; returns the frames whose pixels arrived
        meanwhile (the oldest first). ``read=False`` evaluates only (state such as a
        FrameDelay's must see every frame), and the frame comes out with ``images=None``.
        ``pinned``: nodes' outputs given for this frame (see :meth:`Scheduler.evaluate`)."""
        scheduler = self.session.scheduler
        t0 = time.perf_counter()
        spreads = scheduler.evaluate(self.outputs, frame, pinned=pinned, encoded=self.encoded if read else frozenset())
        stats = scheduler.stats
        pending = None
        try:
            if read:
                pending = {name: [self._start(v, self.kinds[name], frame) for v in spread]
                           for name, spread in spreads.items()}
        finally:
            scheduler.finish_frame()  # the copies are queued: the textures may be reused
        fence = self._fences.fence() if self._fences and pending else None
        self._flight.append(_InFlight(frame, pending, stats, (time.perf_counter() - t0) * 1e3, fence))
        done = []
        while len(self._flight) >= self.depth:
            done.append(self._complete(self._flight.popleft()))
        return done

    def drain(self) -> list[FrameResult]:
        """Every frame still in flight, read back, in order."""
        done = []
        while self._flight:
            done.append(self._complete(self._flight.popleft()))
        return done

    def run(self, frames: Iterable[int]) -> Iterator[FrameResult]:
        """Submit each frame and yield the results in order; a frame that fails raises after
        the frames before it were yielded."""
        for frame in frames:
            try:
                done = self.submit(frame)
            except Exception:
                yield from self.drain()
                raise
            yield from done
        yield from self.drain()

    # -- read-backs ----------------------------------------------------------------------------
    def _start(self, value: Any, kind: str, frame: int) -> Any:
        if not isinstance(value, Texture):
            return value
        from .image import Image

        encoding, fmt, alpha = value.encoding, value.format.name, value.meta.get("alpha", "alpha")
        encoder = encoder_for(self.session.gpu)
        layout = encoder.layout(value, keep_alpha=alpha == "alpha")
        meta = dict(value.meta, frame=frame, fps=self.session.graph.spec.settings.fps)
        if kind == "8bit" and self.gpu_encode and supported(self.session.gpu.ctx, value) and encoder.ready(layout):
            buffer = self.buffers.take(layout.buffer_bytes)
            encoder.encode(value, buffer, layout, encoding == "linear", self.dither, frame, value.meta.get("range"))
            return PendingRead(buffer, layout.buffer_bytes,
                               lambda raw: Image(layout.pixels(raw), encoding, fmt, alpha, quantised=True, meta=meta),
                               self.buffers)
        native = kind == "native" and value.format.dtype != "f1"
        buffer = self.buffers.take(value.nbytes)
        value.read_into(buffer)
        decode = value.decode
        if kind == "8bit" and self.cpu_quantise:
            dither = self.dither
            value_range = meta.get("range")
            return PendingRead(buffer, value.nbytes, lambda raw: Image(
                png_pixels(decode(raw), encoding, dither, frame, alpha == "alpha", value_range), encoding, fmt, alpha,
                quantised=True, meta=meta), self.buffers)
        return PendingRead(buffer, value.nbytes, lambda raw: Image(decode(raw, native), encoding, fmt, alpha,
                                                                   meta=meta), self.buffers)

    def _complete(self, item: _InFlight) -> FrameResult:
        if item.pending is None:
            return FrameResult(item.frame, None, item.stats, item.render_ms)
        t0 = time.perf_counter()
        if item.fence is not None:
            self._fences.wait(item.fence)  # without the GIL: the writer threads go on meanwhile
        images: dict[str, list] = {}
        seconds = time.perf_counter() - t0
        for name, spread in item.pending.items():
            values = []
            for value in spread:
                if isinstance(value, PendingRead):
                    values.append(value.result())
                    seconds += value.seconds
                else:
                    values.append(value)
            images[name] = values
        return FrameResult(item.frame, images, item.stats, item.render_ms, seconds * 1e3)

    def close(self) -> None:
        """Drop what is in flight unread and free the buffers."""
        while self._flight:
            item = self._flight.popleft()
            if item.fence is not None:
                self._fences.delete(item.fence)
            for spread in (item.pending or {}).values():
                for value in spread:
                    if isinstance(value, PendingRead):
                        value.cancel()
        self.buffers.release()

    def __enter__(self) -> "FramePipeline":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
