"""A PNG's pixels as a video frame: BT.709 Y'CbCr, limited range, tagged.

The pixels are what ``mre render`` writes to a PNG: sRGB-encoded 8-bit R'G'B' (grey, RGB or
RGBA; an alpha is not carried, the colour channels are as the PNG stores them). FFmpeg's
swscale applies the BT.709 matrix and scales to limited ("TV", 16..235 / 16..240 at 8 bits)
range, the convention of 4:2:0 delivery codecs and of ProRes, and subsamples the chroma. The
frame and the stream are tagged BT.709 in primaries (those of sRGB), transfer and matrix,
with the range, so players do not guess (BT.601 guessed for small sizes is the classic cause
of shifted colours, full range guessed the cause of washed-out or crushed ones).

Subsampled chroma needs whole samples: an odd width (4:2:0 and 4:2:2) or height (4:2:0) is
padded by repeating the last column or row (the video is one pixel wider or taller; the note
says so).
"""
from __future__ import annotations

import numpy as np

BT709 = 1  # AVCOL_PRI_BT709 = AVCOL_TRC_BT709 = AVCOL_SPC_BT709 in FFmpeg's enums
LIMITED = 1  # AVCOL_RANGE_MPEG
_LAYOUTS = {3: "rgb24", 4: "rgba"}


SUBSAMPLING = {"yuv420p": (2, 2), "yuv422p10le": (2, 1)}  # chroma: one sample per (columns, rows)


def padded_size(width: int, height: int, pix_fmt: str) -> tuple[int, int]:
    """The frame size ``pix_fmt`` takes for ``width`` x ``height``: whole chroma samples."""
    sx, sy = SUBSAMPLING[pix_fmt]
    return width + (-width) % sx, height + (-height) % sy


def pad(pixels: np.ndarray, width: int, height: int) -> np.ndarray:
    """``pixels`` (HxWxC) padded to ``width`` x ``height`` by repeating the last column and row."""
    h, w = pixels.shape[:2]
    if (w, h) == (width, height):
        return pixels
    return np.pad(pixels, ((0, height - h), (0, width - w), (0, 0)), mode="edge")


def to_frame(pixels: np.ndarray, pix_fmt: str):
    """An ``av.VideoFrame`` in ``pix_fmt`` (BT.709, limited range, tagged) of 8-bit pixels,
    padded to whole chroma samples."""
    import av

    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.dtype != np.uint8 or pixels.shape[2] not in (1, 3, 4):
        raise ValueError(f"a video frame takes uint8 pixels with 1, 3 or 4 channels, got {pixels.dtype} "
                         f"{pixels.shape}")
    if pixels.shape[2] == 1:  # swscale's grey input rounds down (and tints Cr by one code): go through RGB
        pixels = np.repeat(pixels, 3, axis=2)
    pixels = np.ascontiguousarray(pad(pixels, *padded_size(pixels.shape[1], pixels.shape[0], pix_fmt)))
    frame = av.VideoFrame.from_ndarray(pixels, format=_LAYOUTS[pixels.shape[2]])
    # threads=1: the conversion runs beside the renderer, which has the cores already
    return frame.reformat(format=pix_fmt, src_color_range="JPEG", dst_colorspace="ITU709",
                          dst_color_range="MPEG", dst_color_trc=BT709, dst_color_primaries=BT709, threads=1)


def tag(codec_context) -> None:
    """Tag an encoder (and so its stream) BT.709, limited range."""
    codec_context.color_primaries = BT709
    codec_context.color_trc = BT709
    codec_context.colorspace = BT709
    codec_context.color_range = LIMITED
