"""Independent pieces the tests build references with (not engine code): a Radiance writer,
a procedural sky's radiance, a translate-rotate-scale matrix."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mre_graph.render.transforms import rotate_euler, scale, translate


def write_hdr(path: str | Path, pixels: np.ndarray) -> None:
    """Radiance RGBE with run-length encoded scanlines (for tests and tooling)."""
    pixels = np.nan_to_num(np.clip(np.asarray(pixels)[..., :3].astype(np.float64), 0, None))
    h, w = pixels.shape[:2]
    peak = pixels.max(axis=2)
    mant, exp = np.frexp(peak)
    rgbe = np.zeros((h, w, 4), np.uint8)
    ok = peak > 1e-32
    scale = np.where(ok, mant * 256.0 / np.where(ok, peak, 1), 0)
    rgbe[..., :3] = np.clip(pixels * scale[..., None], 0, 255).astype(np.uint8)
    rgbe[..., 3] = np.where(ok, exp + 128, 0).astype(np.uint8)
    out = bytearray(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n" + f"-Y {h} +X {w}\n".encode())
    for y in range(h):
        out += bytes([2, 2, w >> 8, w & 255])
        for c in range(4):
            out += _rle(rgbe[y, :, c])
    Path(path).write_bytes(bytes(out))


def _rle(row: np.ndarray) -> bytes:
    out = bytearray()
    i, n = 0, len(row)
    while i < n:
        run = 1
        while i + run < n and run < 127 and row[i + run] == row[i]:
            run += 1
        if run >= 3:
            out += bytes([128 + run, row[i]])
            i += run
            continue
        start = i
        while i < n and i - start < 128 and not (i + 2 < n and row[i] == row[i + 1] == row[i + 2]):
            i += 1
        out += bytes([i - start]) + bytes(row[start:i])
    return bytes(out)


def procedural_sky(d: np.ndarray, zenith, horizon, ground, sun_direction, sun_color, sun_intensity,
                   sun_size_degrees: float, exponent: float = 0.6) -> np.ndarray:
    """Radiance of a sky gradient (horizon -> zenith), a flat ground colour below the
    horizon and a sun disc (its edge smoothed over a tenth of its radius)."""
    up = d[..., 1:2]
    sky = np.asarray(horizon) + (np.asarray(zenith) - np.asarray(horizon)) * np.power(np.clip(up, 0, 1), exponent)
    out = np.where(up >= 0, sky, np.asarray(ground, np.float64))
    s = -np.asarray(sun_direction, np.float64)
    s = s / np.linalg.norm(s)
    angle = np.degrees(np.arccos(np.clip(d @ s, -1, 1)))
    radius = max(sun_size_degrees / 2, 1e-6)
    disc = np.clip((radius - angle) / (0.1 * radius) + 0.5, 0, 1)
    return out + disc[..., None] * np.asarray(sun_color) * sun_intensity


def trs(translation=(0, 0, 0), rotation=(0, 0, 0), scaling=(1, 1, 1)) -> np.ndarray:
    """translate @ rotate @ scale."""
    return translate(translation) @ rotate_euler(rotation) @ scale(scaling)
