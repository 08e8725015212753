"""Sequences straight to video: ``mre render --frames A:B -o NAME.mp4|.webm|.mov``, through PyAV.

The frames are the 8-bit, display-encoded pixels a PNG of the same frame stores; they are
converted to BT.709 Y'CbCr (limited range) and encoded on a thread of their own, beside the
rendering, into a temporary file renamed into place once the video is complete.

- :mod:`.codecs`: which encoder each container gets, its settings, the ``av`` import;
- :mod:`.colour`: RGB pixels to tagged BT.709 Y'CbCr frames (odd sides padded);
- :mod:`.stream`: one video file being written (container, stream, encoder);
- :mod:`.writer`: frames of one or more videos in order, the interface of
  :class:`mre_graph.output.writers.FrameWriter`, committed or discarded as a whole.

PyAV is the optional extra ``video`` (``pip install '.[video]'``): nothing here imports it
before a video is asked for.
"""
from __future__ import annotations

from pathlib import Path

VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".webm", ".mov")


def is_video(path: str | Path) -> bool:
    """Whether ``path`` names a video ``mre render`` can write (by its suffix)."""
    return Path(path).suffix.lower() in VIDEO_SUFFIXES
