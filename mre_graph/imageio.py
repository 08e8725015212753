"""Image files: PNG (8-bit), OpenEXR (half/float, layered) and Radiance HDR.

Arrays are float32, shape (height, width, channels), top row first. Every write
goes to a temporary file in the target folder and is renamed into place, so a
failed write never leaves a partial file or clobbers an existing one.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import sys
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .files import atomic_path

PNG_SUFFIXES = (".png",)
EXR_SUFFIXES = (".exr",)
HDR_SUFFIXES = (".hdr", ".rgbe", ".pic")
READABLE = PNG_SUFFIXES + EXR_SUFFIXES + HDR_SUFFIXES + (".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".tga")
WRITABLE = PNG_SUFFIXES + EXR_SUFFIXES


class ImageError(Exception):
    """A file could not be read or written (the message says why)."""


# -- colour ----------------------------------------------------------------------------------------
def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def _pcg(v: np.ndarray) -> np.ndarray:
    """The PCG-RXS-M-XS hash of uint32 values (Jarzynski and Olano 2020), wrapping as GLSL uints do."""
    state = v * np.uint32(747796405) + np.uint32(2891336453)
    word = ((state >> ((state >> np.uint32(28)) + np.uint32(4))) ^ state) * np.uint32(277803737)
    return (word >> np.uint32(22)) ^ word


_GOLDEN = 0x9E3779B9
_U16 = np.float32(2.0 ** -16)


def frame_seed(frame: int) -> int:
    """The dither's seed for a frame: pcg(frame)."""
    return int(_pcg(np.array([frame & 0xFFFFFFFF], np.uint32))[0])


def dither_uniforms(height: int, width: int, channels: int, frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two uniforms in [0, 1) per channel of an HxWxC image, top row first: each pixel has a hash
    of (frame, row, column), each channel one more hash of it, whose two 16-bit halves they are.
    Fixed by the frame number, different from frame to frame, and the GPU encoder
    (``shaders/encode_8bit.glsl``) computes them bit for bit (exact multiples of 2^-16)."""
    x = np.arange(width, dtype=np.uint32)
    y = np.arange(height, dtype=np.uint32)
    pixel = _pcg(_pcg(y + np.uint32(frame_seed(frame)))[:, None] + x[None, :])
    high = np.empty((height, width, channels), np.float32)
    low = np.empty_like(high)
    for c in range(channels):
        h = _pcg(pixel + np.uint32(c * _GOLDEN & 0xFFFFFFFF))
        high[..., c] = (h >> np.uint32(16)).astype(np.float32) * _U16
        low[..., c] = (h & np.uint32(0xFFFF)).astype(np.float32) * _U16
    return high, low


def dither_noise(height: int, width: int, channels: int, frame: int = 0) -> np.ndarray:
    """Triangular (TPDF) noise in (-1, 1) LSB: the difference of :func:`dither_uniforms`."""
    high, low = dither_uniforms(height, width, channels, frame)
    return high - low


def dither_round(scaled: np.ndarray, frame: int = 0) -> np.ndarray:
    """Dithered rounding of values in [0, 255], unbiased over the whole range: TPDF noise then
    round half to even where the noise cannot carry a value past 0 or 255 (1 <= v <= 254), and
    within a step of either end, where TPDF would clip (and bias), stochastic rounding
    (floor(v + u), u uniform: the mean is v)."""
    high, low = dither_uniforms(*scaled.shape, frame=frame)
    ends = (scaled < 1.0) | (scaled > 254.0)
    return np.where(ends, np.floor(scaled + high), np.rint(scaled + (high - low)))


def display_unit(pixels: np.ndarray, encoding: str = "linear", value_range=None) -> np.ndarray:
    """Float64 HxWxC values in [0, 1] as a PNG stores them: colour channels (not alpha) mapped from
    ``value_range`` (lo, hi) to [0, 1] where one is given (a normal's [-1, 1]), NaN -> 0, +inf -> 1,
    -inf -> 0, clipped, and sRGB-encoded where the pixels are linear colour."""
    out = np.array(pixels, dtype=np.float64)
    if out.ndim == 2:
        out = out[..., None]
    colour = min(out.shape[2], 3)
    if value_range is not None:
        lo, hi = (float(v) for v in value_range)
        out[..., :colour] = (out[..., :colour] - lo) / (hi - lo)
    out = np.clip(np.nan_to_num(out, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    if encoding == "linear":
        out[..., :colour] = linear_to_srgb(out[..., :colour])
    return out


def to_8bit(pixels: np.ndarray, encoding: str = "linear", dither: bool = True, frame: int = 0,
            value_range=None) -> np.ndarray:
    """Quantise to uint8 (the CPU reference of the GPU encoder): :func:`display_unit`, then round:
    with the frame's dither (:func:`dither_round`, unbiased up to both ends) or half to even."""
    scaled = display_unit(pixels, encoding, value_range) * 255.0
    rounded = dither_round(scaled, frame) if dither else np.rint(scaled)
    quantised = np.clip(rounded, 0, 255).astype(np.uint8)
    return quantised if np.ndim(pixels) == 3 else quantised[..., 0]


def to_16bit(pixels: np.ndarray, encoding: str = "linear", value_range=None) -> np.ndarray:
    """Quantise to uint16 for a 16-bit PNG: :func:`display_unit`, rounded half to even (a step of
    1/65535 is far below what dither would hide, so there is none)."""
    quantised = np.rint(display_unit(pixels, encoding, value_range) * 65535.0).astype(np.uint16)
    return quantised if np.ndim(pixels) == 3 else quantised[..., 0]


def png_channels(channels: int, keep_alpha: bool = True) -> int:
    """How many channels a PNG stores for an image of ``channels``: grey stays grey, two channels
    gain a zero third (RGB), more than four keep the first four, and a fourth is dropped when it
    is not opacity (``keep_alpha=False``: the luma a tone mapper leaves for FXAA). A kept alpha is
    dropped later still if every pixel is opaque (alpha >= 1)."""
    if channels == 1:
        return 1
    if channels <= 3:
        return 3
    return 4 if keep_alpha else 3


# -- writing ---------------------------------------------------------------------------------------
def write_image(path: str | Path, pixels: np.ndarray, encoding: str = "linear", half: bool = True,
                dither: bool = True, alpha: bool = True, atomic: bool = True, frame: int = 0,
                png_level: int = 6, value_range=None, png_bits: int = 8) -> None:
    """Write PNG or EXR chosen by the file suffix (``alpha=False`` drops a fourth channel that is
    not opacity, such as the luma a tone mapper leaves for FXAA; ``frame`` seeds the dither;
    ``value_range`` and ``png_bits``: see :func:`write_png`)."""
    path = Path(path)
    if not alpha and pixels.ndim == 3 and pixels.shape[2] == 4:
        pixels = pixels[..., :3]
    suffix = path.suffix.lower()
    if suffix in EXR_SUFFIXES:
        write_exr(path, pixels, half=half, atomic=atomic)
    elif suffix in PNG_SUFFIXES:
        write_png(path, pixels, encoding=encoding, dither=dither, atomic=atomic, frame=frame, level=png_level,
                  value_range=value_range, bits=png_bits)
    else:
        raise ImageError(f"cannot write '{path.suffix}' files (use .png or .exr): {path}")


def _channels(pixels: np.ndarray) -> np.ndarray:
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.ndim != 3 or pixels.shape[2] < 1:
        raise ImageError(f"expected an HxWxC image, got shape {pixels.shape}")
    return pixels


def _target(path: str | Path, atomic: bool):
    """Where a writer writes: a temporary renamed into place (atomic), or the path itself (the
    caller made it a temporary already)."""
    return atomic_path(path) if atomic else contextlib.nullcontext(Path(path))


def is_colour(encoding: str) -> bool:
    """Whether an encoding holds colour (tagged sRGB / Rec. 709 in files), not data."""
    return encoding in ("linear", "display")


def write_png(path: str | Path, pixels: np.ndarray, encoding: str = "linear", dither: bool = True,
              atomic: bool = True, frame: int = 0, level: int = 6, value_range=None, bits: int = 8) -> None:
    """A PNG of float pixels, quantised on the CPU (:func:`png_pixels`): 8 bits a channel, or 16
    (``bits``); ``value_range`` (lo, hi) is mapped to the PNG's range (a normal's [-1, 1]);
    ``level`` is zlib's compression level (0-9)."""
    write_png8(path, png_pixels(pixels, encoding, dither, frame, value_range=value_range, bits=bits),
               atomic=atomic, level=level, srgb=is_colour(encoding))


def png_pixels(pixels: np.ndarray, encoding: str = "linear", dither: bool = True, frame: int = 0,
               keep_alpha: bool = True, value_range=None, bits: int = 8) -> np.ndarray:
    """The uint8 (or, ``bits=16``, uint16) pixels a PNG stores for float pixels: the channels of
    :func:`png_channels` (an alpha that is opaque everywhere dropped), then :func:`to_8bit` (or
    :func:`to_16bit`). The CPU reference of the GPU encoder (:mod:`mre_graph.gl.encode`)."""
    pixels = _channels(pixels)
    c = png_channels(pixels.shape[2], keep_alpha)
    if c != pixels.shape[2]:
        pixels = np.concatenate([pixels, np.zeros_like(pixels[..., :1])], axis=2) if c > pixels.shape[2] \
            else pixels[..., :c]
    if c == 4 and np.all(pixels[..., 3] >= 1.0):
        pixels = pixels[..., :3]
    if bits == 16:
        return to_16bit(pixels, encoding, value_range)
    return to_8bit(pixels, encoding, dither, frame, value_range)


def write_png8(path: str | Path, data: np.ndarray, atomic: bool = True, level: int = 6, srgb: bool = False) -> None:
    """A PNG of uint8 (or uint16) pixels as they are (HxW, or HxWxC with 1, 3 or 4 channels),
    written by :mod:`mre_graph.png` at zlib ``level``; ``srgb`` tags them as sRGB colour."""
    from .png import write_png_stream

    data = _channels(data)
    if data.dtype not in (np.uint8, np.uint16) or data.shape[2] not in (1, 3, 4):
        raise ImageError(f"a PNG takes uint8 or uint16 pixels with 1, 3 or 4 channels, got {data.dtype} {data.shape}")
    with _target(path, atomic) as tmp, open(tmp, "wb") as stream:
        write_png_stream(stream, np.ascontiguousarray(data), level, srgb)


_CHANNEL_NAMES = {1: ["Y"], 2: ["R", "G"], 3: ["R", "G", "B"], 4: ["R", "G", "B", "A"]}


BACKGROUND_DEPTH = 1e10  # linear depth where nothing was drawn (as Blender writes it)


def linear_depth(window: np.ndarray, projection) -> np.ndarray:
    """Window depth in [0, 1] (a depth buffer) as the distance along the view axis, float32 HxWx1,
    by the perspective projection that wrote it (ndc = (A z + B) / -z); BACKGROUND_DEPTH where the
    buffer holds 1 (nothing drawn). Without a projection the window depth is kept."""
    d = np.asarray(window, np.float64)
    if projection is None:
        return d.astype(np.float32)
    p = np.asarray(projection, np.float64)
    ndc = 2.0 * d - 1.0
    denominator = ndc + p[2, 2]
    z = p[2, 3] / np.where(np.abs(denominator) > 1e-300, denominator, 1e-300)
    return np.where(d >= 1.0, BACKGROUND_DEPTH, z).astype(np.float32)


REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)  # sRGB / Rec. 709 primaries, D65
# OpenEXR's camera space is left-handed: x right, y up, z along the view (ours looks down -z)
_EXR_CAMERA = np.diag([1.0, 1.0, -1.0, 1.0])
# NDC as OpenEXR defines it: (0, 0) the top left corner of the image, (1, 1) the bottom right
_EXR_NDC = np.array([[0.5, 0, 0, 0.5], [0, -0.5, 0, 0.5], [0, 0, 1, 0], [0, 0, 0, 1]])


def exr_attributes(image) -> dict:
    """Standard OpenEXR header attributes for an :class:`~mre_graph.session.Image`: ``software``;
    ``mre:encoding`` (``linear``: scene-linear; ``display``: tone-mapped and sRGB-encoded; ``data``);
    ``chromaticities`` (Rec. 709) on colour; ``framesPerSecond`` and ``mre:frame`` where known;
    ``worldToCamera`` and ``worldToNDC`` (Imath's row-vector matrices) on the buffers of a camera."""
    from fractions import Fraction

    from .version import __version__

    meta = image.meta
    out: dict = {"software": f"MRE {__version__}", "mre:encoding": image.encoding}
    if is_colour(image.encoding):
        out["chromaticities"] = REC709_CHROMATICITIES
    if meta.get("fps"):
        rate = Fraction(meta["fps"]).limit_denominator(1001)
        out["framesPerSecond"] = Fraction(rate.numerator, rate.denominator)
    if "frame" in meta:
        out["mre:frame"] = int(meta["frame"])
    camera = meta.get("camera")
    if camera:
        view, projection = np.asarray(camera["view"], np.float64), np.asarray(camera["projection"], np.float64)
        out["worldToCamera"] = np.ascontiguousarray((_EXR_CAMERA @ view).T, np.float32)
        out["worldToNDC"] = np.ascontiguousarray((_EXR_NDC @ projection @ view).T, np.float32)
    return out


def write_exr(path: str | Path, layers: np.ndarray | Mapping[str, np.ndarray], half: bool = True,
              atomic: bool = True, names: Mapping[int, Sequence[str]] | None = None,
              attributes: Mapping | None = None) -> None:
    """Write one image, or several named layers (``{"color": ..., "position": ...}``) into one file;
    ``names`` overrides the channel names by channel count (``{1: ["Z"]}``), ``attributes`` go
    into the header."""
    if not isinstance(layers, Mapping):
        layers = {"": layers}
    dtype = np.float16 if half else np.float32
    channels: dict[str, np.ndarray] = {}
    for layer, pixels in layers.items():
        pixels = _channels(pixels)
        channel_names = (names or {}).get(pixels.shape[2]) or _CHANNEL_NAMES.get(pixels.shape[2]) \
            or [f"C{i}" for i in range(pixels.shape[2])]
        for i, name in enumerate(channel_names):
            channels[f"{layer}.{name}" if layer else name] = pixels[..., i].astype(dtype)
    write_exr_channels(path, channels, attributes, atomic)


def write_exr_channels(path: str | Path, channels: Mapping[str, np.ndarray], attributes: Mapping | None = None,
                       atomic: bool = True) -> None:
    """Write named HxW channels, each float16 or float32 as it is, into one scanline EXR (ZIP),
    ``attributes`` into its header; the file is checked whole after writing."""
    write_exr_parts(path, [("", channels)], attributes, atomic)


def write_exr_parts(path: str | Path, parts: Sequence[tuple[str, Mapping[str, np.ndarray]]],
                    attributes: Mapping | None = None, atomic: bool = True) -> None:
    """Write parts ``(name, channels)``, each of HxW channels of one size, into one EXR: a plain
    scanline file for one part, else a multi-part file (OpenEXR 2) whose display window is the
    first part's and whose other parts have data windows of their own sizes. ``attributes`` go
    into every part's header."""
    import OpenEXR

    for _, channels in parts:
        if len({np.shape(c) for c in channels.values()}) != 1:
            raise ImageError("all layers of an EXR file (or of one of its parts) must have the same size")
    # (the binding turns the arrays of the dicts it is given into its own objects: sizes first)
    h, w = np.shape(next(iter(parts[0][1].values())))
    parts = [(name, {k: np.ascontiguousarray(c) for k, c in channels.items()}) for name, channels in parts]

    def header(k: int) -> dict:
        out = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, **(attributes or {})}
        if k:
            out["displayWindow"] = (np.array([0, 0], np.int32), np.array([w - 1, h - 1], np.int32))
        return out

    with _target(path, atomic) as tmp:
        try:
            if len(parts) == 1:
                OpenEXR.File(header(0), parts[0][1]).write(str(tmp))
            else:
                OpenEXR.File([OpenEXR.Part(header(k), channels, name=name)
                              for k, (name, channels) in enumerate(parts)]).write(str(tmp))
        except OSError:
            raise
        except Exception as exc:  # the OpenEXR binding reports I/O failures as plain exceptions
            if Path(tmp).exists() and not _exr_complete(tmp):
                raise _write_failure(tmp) from None
            raise ImageError(f"cannot write {path}: {exc}") from None
        if not _exr_complete(tmp):  # its final flush fails silently (a disk full leaves a short file)
            raise _write_failure(tmp)


# lines per chunk of a scanline EXR, by compression: NONE, RLE, ZIPS, ZIP, PIZ, PXR24, B44, B44A, DWAA, DWAB
_EXR_CHUNK_LINES = (1, 1, 1, 16, 32, 16, 32, 32, 32, 256)


def _exr_complete(path: str | Path) -> bool:
    """Whether a single-part scanline EXR file is whole: its offset table filled in and its last
    chunk ending at the end of the file (other kinds of EXR file are taken as whole)."""
    import struct

    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        head = f.read(1 << 20)
        try:
            magic, version = struct.unpack_from("<ii", head, 0)
            if magic != 20000630:
                return False
            if version & 0x1a00:  # tiled, deep or multi-part
                return True
            pos, compression, window = 8, None, None
            while head[pos] != 0:
                name_end = head.index(b"\0", pos)
                type_end = head.index(b"\0", name_end + 1)
                (length,) = struct.unpack_from("<i", head, type_end + 1)
                value = head[type_end + 5:type_end + 5 + length]
                name = head[pos:name_end]
                if name == b"compression":
                    compression = value[0]
                elif name == b"dataWindow":
                    window = struct.unpack("<4i", value)
                pos = type_end + 5 + length
            if compression is None or window is None or compression >= len(_EXR_CHUNK_LINES):
                return True
            lines = _EXR_CHUNK_LINES[compression]
            chunks = -(-(window[3] - window[1] + 1) // lines)
            offsets = struct.unpack_from(f"<{chunks}Q", head, pos + 1)
        except (struct.error, IndexError, ValueError):
            return len(head) >= (1 << 20)  # a header too large to read here, else cut short
        last = max(offsets)
        if last == 0 or last + 8 > size:
            return False
        f.seek(last + 4)
        (length,) = struct.unpack("<i", f.read(4))
        return last + 8 + length == size


def _write_failure(path: str | Path) -> OSError:
    """Why a write a library did not finish failed: appending to the file again shows the
    error it met (ENOSPC: disk full, EFBIG: file size limit)."""
    try:
        with open(path, "ab") as f:
            f.write(bytes(1 << 16))
            f.flush()
    except OSError as exc:
        return OSError(exc.errno, exc.strerror)
    return OSError(errno.EIO, "the file was left incomplete")


def is_readable_image(path: str | Path) -> bool:
    """Whether a written image is complete and readable (``--resume`` keeps such frames)."""
    path = Path(path)
    try:
        if not path.is_file() or path.stat().st_size == 0:  # missing or empty: not written
            return False
        if path.suffix.lower() in EXR_SUFFIXES:
            return _exr_complete(path) and _exr_decodes(path)
        from PIL import Image
        with Image.open(path) as image:
            image.load()
        return True
    except Exception:
        return False


def _exr_decodes(path: Path) -> bool:
    """Whether every channel of every part of an EXR (one image, layers or parts) decodes to
    pixels filling its part's data window."""
    import OpenEXR

    # OpenEXR's C library prints its errors to file descriptor 2, its binding's warnings to 1
    with _quiet(1), _quiet(2), OpenEXR.File(str(path), separate_channels=True) as f:
        parts = list(f.parts)
        if not parts:
            return False
        for part in parts:
            (x0, y0), (x1, y1) = part.header["dataWindow"]
            if not part.channels:
                return False
            for channel in part.channels.values():
                pixels = channel.pixels
                if not isinstance(pixels, np.ndarray) or pixels.shape[:2] != (y1 - y0 + 1, x1 - x0 + 1):
                    return False
    return True


@contextlib.contextmanager
def _quiet(fd: int):
    """Point file descriptor ``fd`` at /dev/null for a while (a library's C code writing there)."""
    try:
        (sys.stdout if fd == 1 else sys.stderr).flush()
        saved = os.dup(fd)
    except (OSError, ValueError, AttributeError):
        yield
        return
    try:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(devnull, fd)
            finally:
                os.close(devnull)
        except OSError:
            pass
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


# -- reading ---------------------------------------------------------------------------------------
def read_image(path: str | Path) -> tuple[np.ndarray, str]:
    """Read an image; returns (float32 HxWxC pixels, 'srgb' | 'linear') telling how values are encoded."""
    path = Path(path)
    if not path.is_file():
        raise ImageError(f"file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix in EXR_SUFFIXES:
            return read_exr(path), "linear"
        if suffix in HDR_SUFFIXES:
            return read_hdr(path), "linear"
        return _read_pillow(path)
    except ImageError:
        raise
    except Exception as exc:
        raise ImageError(f"cannot read image {path}: {exc}") from None


def read_exr(path: str | Path, layer: str = "") -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as f:
        channels = {k: v.pixels for k, v in f.channels().items()}
    prefix = f"{layer}." if layer else ""
    found = {k[len(prefix):]: v for k, v in channels.items() if k.startswith(prefix) and "." not in k[len(prefix):]}
    if not found:
        raise ImageError(f"{path}: no channels{f' in layer {layer!r}' if layer else ''}")
    for names in (["R", "G", "B", "A"], ["R", "G", "B"], ["R", "G"], ["Y", "A"], ["Y"], ["X", "Y", "Z", "W"],
                  ["X", "Y", "Z"], ["Z"]):
        if all(n in found for n in names):
            return np.stack([found[n].astype(np.float32) for n in names], axis=2)
    keys = sorted(found)
    return np.stack([found[k].astype(np.float32) for k in keys], axis=2)


def _read_pillow(path: Path) -> tuple[np.ndarray, str]:
    from PIL import Image

    with Image.open(path) as image:
        if image.mode in ("I;16", "I;16B", "I;16L", "I"):
            data = np.asarray(image, dtype=np.float32) / 65535.0
            return data[..., None], "srgb"
        if image.mode not in ("L", "LA", "RGB", "RGBA"):
            image = image.convert("RGBA" if "A" in image.getbands() or image.mode == "P" else "RGB")
        data = np.asarray(image, dtype=np.float32) / 255.0
    if data.ndim == 2:
        data = data[..., None]
    return data, "srgb"


_HDR_RES = re.compile(rb"^([-+])Y\s+(\d+)\s+([-+])X\s+(\d+)$")


def read_hdr(path: str | Path) -> np.ndarray:
    """Radiance RGBE (.hdr), flat or run-length encoded scanlines; returns HxWx3 float32."""
    blob = Path(path).read_bytes()
    pos = 0
    lines = []
    while True:
        end = blob.find(b"\n", pos)
        if end < 0:
            raise ImageError(f"{path}: truncated Radiance header")
        line = blob[pos:end].strip()
        pos = end + 1
        if _HDR_RES.match(line):
            break
        lines.append(line)
    if not lines or not lines[0].startswith(b"#?"):
        raise ImageError(f"{path}: not a Radiance HDR file")
    if any(ln.startswith(b"FORMAT=") and ln != b"FORMAT=32-bit_rle_rgbe" for ln in lines):
        raise ImageError(f"{path}: only 32-bit_rle_rgbe Radiance files are supported")
    ysign, h, xsign, w = _HDR_RES.match(line).groups()
    h, w = int(h), int(w)
    data = np.frombuffer(blob, dtype=np.uint8, offset=pos)
    rgbe = np.empty((h, w, 4), np.uint8)
    i = 0
    for y in range(h):
        if 8 <= w < 32768 and i + 4 <= len(data) and data[i] == 2 and data[i + 1] == 2 and data[i + 2] < 128:
            if (int(data[i + 2]) << 8 | int(data[i + 3])) != w:
                raise ImageError(f"{path}: bad scanline width")
            i += 4
            for c in range(4):
                x = 0
                while x < w:
                    if i >= len(data):
                        raise ImageError(f"{path}: truncated pixel data")
                    count = int(data[i])
                    i += 1
                    if count > 128:
                        count -= 128
                        rgbe[y, x:x + count, c] = data[i]
                        i += 1
                    else:
                        rgbe[y, x:x + count, c] = data[i:i + count]
                        i += count
                    x += count
        else:
            n = w * 4
            if i + n > len(data):
                raise ImageError(f"{path}: truncated pixel data")
            rgbe[y] = data[i:i + n].reshape(w, 4)
            i += n
    if ysign == b"+":
        rgbe = rgbe[::-1]
    if xsign == b"-":
        rgbe = rgbe[:, ::-1]
    e = rgbe[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0).astype(np.float32)
    return rgbe[..., :3].astype(np.float32) * scale[..., None]
