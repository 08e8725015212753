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
    bad = ~np.all(np.isfinite(colour), axis=2)
    if encoding == "linear":
        if pixels.shape[2] == 1:
            colour = np.repeat(colour, 3, axis=2)
        elif pixels.shape[2] == 2:
            colour = np.concatenate([colour, np.zeros_like(colour[..., :1])], axis=2)
        safe = np.where(np.isfinite(colour), colour, 0.0)
        rgb = to_8bit(shoulder(safe.astype(np.float64)), "linear", dither=False)
    elif encoding == "display" and pixels.shape[2] >= 3:
        rgb = _display_bytes(colour)
    else:
        safe = np.where(np.isfinite(pixels), pixels, np.nan)  # the range ignores non-finite pixels
        rgb = preview(safe, encoding)
    rgb = np.ascontiguousarray(rgb[..., :3])
    rgb[bad] = NON_FINITE
    return rgb


def _display_bytes(colour: np.ndarray) -> np.ndarray:
    """Display colour (float32) as uint8: clipped, rounded half to even, in float32 (exact for
    half-float buffers: their values times 255 fit its mantissa), a few times faster than the
    float64 file path for the frames the live page shows."""
    unit = np.nan_to_num(colour, nan=0.0, posinf=1.0, neginf=0.0)
    np.clip(unit, 0.0, 1.0, out=unit)
    unit *= 255.0
    return np.rint(unit, out=unit).astype(np.uint8)


def png_bytes(rgb: np.ndarray) -> bytes:
    """A PNG file of uint8 HxWx3 pixels (fast compression: it is sent over loopback)."""
    out = io.BytesIO()
    write_png_stream(out, rgb, level=1)
    return out.getvalue()
