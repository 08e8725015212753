"""One video being written: a container on a temporary file, one stream, its encoder.

The encoder is opened when the file is (its first frame gives the size), so that a size or
setting the encoder refuses is an error before any frame is encoded. Frames are numbered from
0 in the stream's time base of one frame (``1 / fps``). :meth:`finish` drains the encoder and
writes the container's index: only then is the file playable, and only then may it be renamed
into place. PyAV releases the GIL while it converts, encodes and writes.
"""
from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from .codecs import FORMATS, MUXER_OPTIONS, VideoSpec, quiet_libraries, require_av
from .colour import padded_size, tag, to_frame


class VideoFile:
    """Frames of ``width`` x ``height`` into ``temp`` (a ``.mp4``, ``.webm`` or ``.mov`` suffix)."""

    def __init__(self, temp: Path, suffix: str, spec: VideoSpec, width: int, height: int):
        av = require_av()
        quiet_libraries()
        self.spec = spec
        self.size = (width, height)
        self.frame_size = padded_size(width, height, spec.codec.pix_fmt)
        self.count = 0
        self.container = av.open(str(temp), "w", format=FORMATS[suffix], options=MUXER_OPTIONS.get(suffix, {}))
        try:
            self.stream = self._add_stream(spec)
        except BaseException:
            self.close_quietly()
            raise

    def _add_stream(self, spec: VideoSpec):
        stream = self.container.add_stream(spec.codec.name, rate=spec.fps, options=spec.encoder_options())
        context = stream.codec_context
        stream.width, stream.height = self.frame_size
        stream.pix_fmt = spec.codec.pix_fmt
        context.time_base = Fraction(1) / spec.fps
        context.thread_count = 0  # the encoder's own threads, as many as it finds useful
        rate = spec.bit_rate(*self.frame_size)
        if rate is not None:
            context.bit_rate = rate
        if spec.codec.intra:
            context.gop_size = 1
        tag(context)
        context.open()
        return stream

    @property
    def padded(self) -> bool:
        return self.frame_size != self.size

    def add(self, pixels: np.ndarray) -> None:
        """Encode the next frame (uint8 HxWxC, the size the file was opened with)."""
        frame = to_frame(pixels, self.spec.codec.pix_fmt)
        frame.pts = self.count
        frame.time_base = self.stream.codec_context.time_base
        self.container.mux(self.stream.encode(frame))
        self.count += 1

    def finish(self) -> None:
        """Drain the encoder and close the container (its index written): the file is complete."""
        self.container.mux(self.stream.encode(None))
        self.container.close()

    def close_quietly(self) -> None:
        """Close without caring whether the file is complete (it is about to be deleted)."""
        try:
            self.container.close()
        except Exception:  # noqa: BLE001 - a broken file is being thrown away
            pass
