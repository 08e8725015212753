"""An independent BT.709 reference for the video tests: float64 NumPy, no FFmpeg conversion.

R'G'B' (8-bit, full range, as a PNG stores it) to limited-range Y'CbCr is, in 8-bit code
values, ``Y = 16 + 219 (Kr R + Kg G + Kb B)``, ``Cb = 128 + 224 (B - Y') / (2 (1 - Kb))``,
``Cr = 128 + 224 (R - Y') / (2 (1 - Kr))`` with R, G, B in [0, 1], ``Kr = 0.2126``,
``Kb = 0.0722`` (ITU-R BT.709-6, table 3 / 4); 10-bit codes are those times 4.
"""
from __future__ import annotations

import numpy as np

KR, KB = 0.2126, 0.0722
KG = 1.0 - KR - KB


def planes(frame) -> list[np.ndarray]:
    """A decoded ``av.VideoFrame``'s Y', Cb, Cr planes as float64, in 8-bit code units."""
    name = frame.format.name
    deep = name.endswith(("10le", "12le"))
    scale = {"10le": 4.0, "12le": 16.0}.get(name[-4:], 1.0)
    dtype = np.uint16 if deep else np.uint8
    out = []
    for plane in frame.planes[:3]:
        item = np.dtype(dtype).itemsize
        data = np.frombuffer(plane, dtype).reshape(plane.height, plane.line_size // item)[:, :plane.width]
        out.append(data.astype(np.float64) / scale)
    return out


def ycbcr(rgb8: np.ndarray, subsampling: tuple[int, int]) -> list[np.ndarray]:
    """The exact Y', Cb, Cr of 8-bit R'G'B' pixels (HxWx3), chroma averaged over each block of
    ``subsampling`` = (columns, rows) pixels, as a 4:2:0 or 4:2:2 stream carries it."""
    x = rgb8.astype(np.float64) / 255.0
    y = KR * x[..., 0] + KG * x[..., 1] + KB * x[..., 2]
    cb = (x[..., 2] - y) / (2 * (1 - KB))
    cr = (x[..., 0] - y) / (2 * (1 - KR))
    sx, sy = subsampling
    h, w = y.shape

    def box(c: np.ndarray) -> np.ndarray:
        return c.reshape(h // sy, sy, w // sx, sx).mean(axis=(1, 3))
    return [16 + 219 * y, 128 + 224 * box(cb), 128 + 224 * box(cr)]


def _upsample(c: np.ndarray, h: int, w: int) -> np.ndarray:
    """Chroma at block centres, interpolated bilinearly to every pixel (edges held)."""
    def axis(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        factor = n_out // n_in
        pos = np.clip((np.arange(n_out) + 0.5) / factor - 0.5, 0, n_in - 1)
        lo = np.floor(pos).astype(int)
        hi = np.minimum(lo + 1, n_in - 1)
        return lo, hi, pos - lo
    y0, y1, wy = axis(h, c.shape[0])
    x0, x1, wx = axis(w, c.shape[1])
    top = c[y0][:, x0] * (1 - wx) + c[y0][:, x1] * wx
    bottom = c[y1][:, x0] * (1 - wx) + c[y1][:, x1] * wx
    return top * (1 - wy[:, None]) + bottom * wy[:, None]


def rgb(ycbcr_planes: list[np.ndarray]) -> np.ndarray:
    """R'G'B' in [0, 255] (float64, HxWx3) of limited-range BT.709 planes: the inverse matrix."""
    y, cb, cr = ycbcr_planes
    h, w = y.shape
    e_y = (y - 16) / 219
    e_cb = (_upsample(cb, h, w) - 128) / 224
    e_cr = (_upsample(cr, h, w) - 128) / 224
    r = e_y + 2 * (1 - KR) * e_cr
    b = e_y + 2 * (1 - KB) * e_cb
    g = (e_y - KR * r - KB * b) / KG
    return np.clip(np.stack([r, g, b], axis=-1) * 255, 0, 255)


def psnr(a: np.ndarray, b: np.ndarray, peak: float) -> float:
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(peak ** 2 / mse)
