"""How a buffer is shown on screen: a sensible 8-bit view of any texture.

- ``linear`` colour: sRGB-encoded as ``mre render`` writes it, except that values
  above 0.8 roll off smoothly towards 1 instead of clipping, so HDR highlights keep
  their shape (the view is for looking, not for grading);
- ``display`` colour: as stored;
- ``data`` (positions, normals, depth, moments, masks): the finite range of the
  colour channels remapped to 0..1, so normals and view-space positions read as
  colour gradients;
- one channel is grey, two are red/green; alpha is not shown;
- NaN and infinite pixels are magenta, whatever the encoding.
"""
from __future__ import annotations

import functools
import io

import numpy as np

from .dump import preview
from .imageio import to_8bit
from .png import write_png_stream

KNEE = 0.8  # linear values up to here are shown exactly as a PNG of the image would be
NON_FINITE = np.array([255, 0, 255], np.uint8)


def shoulder(x: np.ndarray) -> np.ndarray:
    """Identity up to KNEE, then a rational roll-off towards 1 (Reinhard's t / (1 + t) on what
    lies above the knee: continuous with slope 1, and values up to about 50 stay apart)."""
    room = 1.0 - KNEE
    t = (np.maximum(x, KNEE) - KNEE) / room
    return np.where(x > KNEE, KNEE + room * t / (1.0 + t), x)


def display_view(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """uint8 HxWx3 view of float pixels (HxWxC, C = 1..4) as described in the module."""
    pixels = np.asarray(pixels, np.float32)
    colour = pixels[..., : min(pixels.shape[2], 3)]
    finite = np.isfinite(colour)
    bad = ~finite[..., 0]  # a pixel with any non-finite channel; channel by channel, not a reduction
    for k in range(1, colour.shape[2]):  # over the short last axis (a few times slower on small images)
        bad |= ~finite[..., k]
    if encoding == "linear":
        rgb = _linear_bytes(np.where(finite, colour, np.float32(0.0)))
        if pixels.shape[2] == 1:
            rgb = np.repeat(rgb, 3, axis=2)
        elif pixels.shape[2] == 2:
            rgb = np.concatenate([rgb, np.zeros_like(rgb[..., :1])], axis=2)
    elif encoding == "display" and pixels.shape[2] >= 3:
        rgb = _display_bytes(colour)
    else:
        safe = np.where(np.isfinite(pixels), pixels, np.nan)  # the range ignores non-finite pixels
        rgb = preview(safe, encoding)
    rgb = np.ascontiguousarray(rgb[..., :3])
    rgb[bad] = NON_FINITE
    return rgb


def _linear_reference(x: np.ndarray) -> np.ndarray:
    """The linear view of finite float32 values, in float64: the shoulder, then the PNG path."""
    return to_8bit(shoulder(np.asarray(x, np.float64)).reshape(1, -1, 1), "linear", dither=False).reshape(x.shape)


BUCKET_SHIFT = 15  # a float32's sign, exponent and top 8 mantissa bits pick its bucket (2**17 of them)


@functools.cache
def _linear_table() -> tuple[np.ndarray, np.ndarray] | None:
    """The linear view as a table over float32 bit patterns: for each bucket, the byte of its
    lowest value and the exact float32 at which the next byte begins. Where every bucket spans
    at most one step, ``byte = low[b] + (x >= next[b])`` equals :func:`_linear_reference` for every
    finite float32 (the view is monotone); None otherwise (then the reference is used)."""
    starts = np.full(257, np.inf, np.float32)  # starts[k]: the least float32 >= 0 shown as k
    starts[0] = -np.inf
    lo = np.zeros(255, np.int64)
    hi = np.full(255, np.float32(np.finfo(np.float32).max).view(np.uint32), np.int64)
    wanted = np.arange(1, 256)
    while np.any(lo < hi):  # bisection over the bit patterns of non-negative floats (ordered as values)
        mid = (lo + hi) // 2
        reached = _linear_reference(mid.astype(np.uint32).view(np.float32)) >= wanted
        hi, lo = np.where(reached, mid, hi), np.where(reached, lo, mid + 1)
    starts[1:256] = lo.astype(np.uint32).view(np.float32)
    buckets = np.arange(1 << (32 - BUCKET_SHIFT), dtype=np.uint32) << BUCKET_SHIFT
    lowest, highest = buckets.view(np.float32), (buckets | ((1 << BUCKET_SHIFT) - 1)).view(np.float32)
    finite = np.isfinite(lowest) & np.isfinite(highest)
    low = np.zeros(len(buckets), np.uint8)
    with np.errstate(invalid="ignore", over="ignore"):
        low[finite] = _linear_reference(lowest[finite])
        top = _linear_reference(highest[finite])
    if np.any(top.astype(np.int16) - low[finite] > 1):
        return None
    return low, starts[low.astype(np.intp) + 1]


def _linear_bytes(colour: np.ndarray) -> np.ndarray:
    """Finite linear colour (float32) as the view's bytes, by :func:`_linear_table`: exact, and the
    whole view of a 640x360 HDR buffer three times faster than by the float64 path a PNG file
    takes (15 against 44 ms on a 2-core CPU)."""
    colour = np.ascontiguousarray(colour, np.float32)
    table = _linear_table()
    if table is None:
        return _linear_reference(colour)
    low, following = table
    bucket = colour.view(np.uint32) >> BUCKET_SHIFT
    out = low[bucket]
    out += colour >= following[bucket]
    return out


def _display_bytes(colour: np.ndarray) -> np.ndarray:
    """Display colour (float32) as uint8: clipped, rounded half to even, in float32 (exact for
    half-float buffers: their values times 255 fit its mantissa), a few times faster than the
    float64 file path for the frames the live page shows."""
    unit = np.nan_to_num(colour, nan=0.0, posinf=1.0, neginf=0.0)
    np.clip(unit, 0.0, 1.0, out=unit)
    unit *= 255.0
    return np.rint(unit, out=unit).astype(np.uint8)


def png_bytes(rgb: np.ndarray, level: int = 1) -> bytes:
    """A PNG file of uint8 HxWx3 pixels (fast compression: it is sent over loopback; level 0
    stores them uncompressed)."""
    out = io.BytesIO()
    write_png_stream(out, rgb, level=level)
    return out.getvalue()
