"""PNG encoding of 8- and 16-bit pixels: one filter for every row, then zlib at a chosen level.

Pillow picks a filter per row by trying all five, which costs about as much as zlib's
level 1 itself. Rendered, dithered frames gain nothing from that: the Sub filter (each
byte minus the same channel of the pixel to its left) on every row, computed in one
NumPy subtraction, gave a rendered 1080p frame 2-5 % smaller than Pillow's at levels 1
to 9, in 44 % of Pillow's time at level 1 (benchmarks/bench_throughput.py). NumPy and zlib release the
GIL, so writer threads encode in parallel.
"""
from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"
COLOUR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}  # grey, grey + alpha, RGB, RGBA
SUB_FILTER = 1
IDAT_BYTES = 1 << 24  # the compressed stream in chunks of 16 MiB (a chunk holds < 2 GiB)


def _write_chunk(stream: BinaryIO, kind: bytes, data: bytes | memoryview) -> None:
    stream.write(struct.pack(">I", len(data)) + kind)
    stream.write(data)
    stream.write(struct.pack(">I", zlib.crc32(data, zlib.crc32(kind))))


def filtered_rows(pixels: np.ndarray) -> np.ndarray:
    """The image data PNG compresses: each row prefixed by its filter type (Sub), every byte
    minus the byte one pixel to its left (modulo 256; the first pixel as it is)."""
    h, w, c = pixels.shape
    rows = pixels.reshape(h, w * c)
    out = np.empty((h, w * c + 1), np.uint8)
    out[:, 0] = SUB_FILTER
    out[:, 1:c + 1] = rows[:, :c]
    np.subtract(rows[:, c:], rows[:, :-c], out=out[:, c + 1:])
    return out


# sRGB colour: the sRGB chunk (perceptual intent) and, for readers that do not know it, the gAMA
# and cHRM values the PNG specification gives for sRGB (1 / 2.2; Rec. 709 primaries, D65 white)
SRGB_GAMMA = 45455
SRGB_CHROMATICITIES = (31270, 32900, 64000, 33000, 30000, 60000, 15000, 6000)


def write_png_stream(stream: BinaryIO, pixels: np.ndarray, level: int = 6, srgb: bool = False) -> None:
    """Write uint8 or uint16 pixels (HxWxC, top row first, C = 1..4) as a PNG to an open binary
    stream; ``srgb`` tags them as sRGB colour (data such as normals stays untagged)."""
    if pixels.ndim != 3 or pixels.dtype not in (np.uint8, np.uint16) or pixels.shape[2] not in COLOUR_TYPES:
        raise ValueError(f"a PNG takes uint8 or uint16 HxWxC pixels with 1 to 4 channels, got {pixels.dtype} "
                         f"{pixels.shape}")
    h, w, c = pixels.shape
    depth = pixels.dtype.itemsize * 8
    if depth == 16:  # big-endian samples; the filter works on bytes, a pixel being 2C of them
        pixels = pixels.astype(">u2").view(np.uint8).reshape(h, w, 2 * c)
    data = zlib.compress(filtered_rows(pixels), int(level))
    stream.write(SIGNATURE)
    _write_chunk(stream, b"IHDR", struct.pack(">IIBBBBB", w, h, depth, COLOUR_TYPES[c], 0, 0, 0))
    if srgb:
        _write_chunk(stream, b"sRGB", b"\x00")
        _write_chunk(stream, b"gAMA", struct.pack(">I", SRGB_GAMMA))
        _write_chunk(stream, b"cHRM", struct.pack(">8I", *SRGB_CHROMATICITIES))
    view = memoryview(data)
    for start in range(0, len(data), IDAT_BYTES):
        _write_chunk(stream, b"IDAT", view[start:start + IDAT_BYTES])
    _write_chunk(stream, b"IEND", b"")
