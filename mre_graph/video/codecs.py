"""Which FFmpeg encoder a video container gets, its settings, and the ``av`` import.

Each container lists the encoders it takes in the order of preference; ``-o NAME.mp4`` gets
the first one this build of PyAV has (H.264: libx264, else OpenH264), ``.webm`` VP9 (else
AV1), ``.mov`` ProRes 422 HQ (an intra codec for editing). Delivery codecs get 4:2:0 8-bit
Y'CbCr and constant quality (``crf``); ProRes gets 4:2:2 10-bit at its profile's rate.
Software encoders only: a hardware one (NVENC, V4L2) depends on the machine, not the build.
"""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Callable

from ..errors import Code, MreError

INSTALL = "pip install '.[video]'"  # as the README installs: from the checkout


@dataclass(frozen=True)
class Codec:
    """One encoder and how MRE drives it."""

    name: str  # the FFmpeg encoder
    label: str  # what it makes, for messages
    pix_fmt: str  # the Y'CbCr layout the encoder is given
    options: tuple[tuple[str, str], ...] = ()
    crf: tuple[int, int, int] | None = None  # (default, lowest, highest); None: no constant-quality mode
    bits_per_pixel: float | None = None  # the bit rate of an encoder without crf, per pixel and frame
    intra: bool = False  # every frame a key frame (editing codecs)


CODECS: dict[str, Codec] = {c.name: c for c in (
    Codec("libx264", "H.264", "yuv420p", (("preset", "medium"),), crf=(18, 0, 51)),
    Codec("libopenh264", "H.264", "yuv420p", bits_per_pixel=0.12),
    # b=0: constant quality (libvpx and libaom otherwise cap the rate at a default bit rate)
    Codec("libvpx-vp9", "VP9", "yuv420p", (("b", "0"), ("row-mt", "1"), ("cpu-used", "4")), crf=(24, 0, 63)),
    Codec("libsvtav1", "AV1", "yuv420p", (("preset", "8"),), crf=(30, 1, 63)),
    Codec("libaom-av1", "AV1", "yuv420p", (("b", "0"), ("row-mt", "1"), ("cpu-used", "6")), crf=(28, 0, 63)),
    Codec("prores_ks", "ProRes 422 HQ", "yuv422p10le", (("profile", "3"), ("vendor", "apl0")), intra=True),
    Codec("prores_aw", "ProRes 422 HQ", "yuv422p10le", (("profile", "3"),), intra=True),
)}

CONTAINERS: dict[str, tuple[str, ...]] = {
    ".mp4": ("libx264", "libopenh264", "libvpx-vp9", "libsvtav1", "libaom-av1"),
    ".webm": ("libvpx-vp9", "libsvtav1", "libaom-av1"),
    ".mov": ("prores_ks", "prores_aw", "libx264"),
}
FORMATS = {".mp4": "mp4", ".webm": "webm", ".mov": "mov"}
# moov atom first: a browser starts playing an .mp4 before it has the whole file
MUXER_OPTIONS: dict[str, dict[str, str]] = {".mp4": {"movflags": "+faststart"}}


def require_av():
    """The ``av`` module, or a one-line error saying how to install it."""
    try:
        import av
    except ImportError:
        raise MreError(f"video output needs PyAV (FFmpeg's libraries in one wheel): {INSTALL}",
                       code=Code.MISSING_DEPENDENCY) from None
    return av


@functools.lru_cache(maxsize=None)
def has_encoder(name: str) -> bool:
    """Whether this build of PyAV has the encoder ``name``."""
    av = require_av()
    try:
        av.codec.Codec(name, "w")
    except (av.codec.codec.UnknownCodecError, ValueError):
        return False
    return True


def container_of(path: Path) -> str:
    return path.suffix.lower()


def choose(suffix: str, requested: str | None, has: Callable[[str], bool] = has_encoder) -> Codec:
    """The encoder for a container: ``requested`` (``--codec``) if the container takes it and the
    build has it, else the first of the container's list the build has."""
    names = CONTAINERS[suffix]
    present = [n for n in names if has(n)]
    offer = f"for {suffix} this build has: {', '.join(present)}" if present else \
        f"this build of PyAV has none of the encoders {suffix} takes ({', '.join(names)})"
    if requested is None:
        if not present:
            raise MreError(f"cannot write {suffix} video: {offer}", code=Code.NO_ENCODER)
        return CODECS[present[0]]
    if requested not in CODECS:
        raise MreError(f"--codec {requested}: not an encoder MRE writes ({offer})", code=Code.BAD_CODEC)
    if requested not in names:
        raise MreError(f"--codec {requested}: {CODECS[requested].label} does not go in {suffix} ({offer})",
                       code=Code.BAD_CODEC)
    if requested not in present:
        raise MreError(f"--codec {requested}: this build of PyAV has no such encoder ({offer})", code=Code.BAD_CODEC)
    return CODECS[requested]


@dataclass(frozen=True)
class VideoSpec:
    """What a video is written with: the encoder, the frame rate and the quality."""

    codec: Codec
    fps: Fraction
    crf: int | None = None  # None: the codec's default (when it has a constant-quality mode)

    @property
    def quality(self) -> int | None:
        return self.crf if self.crf is not None else (self.codec.crf[0] if self.codec.crf else None)

    def encoder_options(self) -> dict[str, str]:
        options = dict(self.codec.options)
        if self.quality is not None:
            options["crf"] = str(self.quality)
        return options

    def bit_rate(self, width: int, height: int) -> int | None:
        """The bit rate of an encoder without crf (bits a second); None: the encoder decides."""
        if self.codec.bits_per_pixel is None:
            return None
        return int(self.codec.bits_per_pixel * width * height * float(self.fps))

    @property
    def fps_text(self) -> str:
        """``30``, ``29.97``."""
        rate = self.fps
        return str(rate.numerator) if rate.denominator == 1 else f"{float(rate):.3f}".rstrip("0")

    def describe(self) -> str:
        """``H.264 (libx264, crf 18)``."""
        how = f", crf {self.quality}" if self.quality is not None else ""
        return f"{self.codec.label} ({self.codec.name}{how})"


def video_spec(path: Path, codec: str | None, fps: Fraction, crf: int | None,
               has: Callable[[str], bool] = has_encoder) -> VideoSpec:
    """The spec of ``-o path`` with ``--codec``/``--fps``/``--crf``, checked before anything renders."""
    chosen = choose(container_of(path), codec, has)
    if crf is not None:
        if chosen.crf is None:
            kind = "an intra codec of fixed quality" if chosen.intra else "rate-controlled by bit rate"
            raise MreError(f"--crf does not apply to {chosen.name} ({chosen.label}: {kind})", code=Code.BAD_ARGUMENT)
        lo, hi = chosen.crf[1:]
        if not lo <= crf <= hi:
            raise MreError(f"--crf {crf}: {chosen.name} takes {lo}..{hi} (lower is better; default "
                           f"{chosen.crf[0]})", code=Code.BAD_ARGUMENT)
    return VideoSpec(chosen, fps, crf)


def quiet_libraries() -> None:
    """FFmpeg's errors go into the exceptions PyAV raises (the last error logged is appended),
    not onto stderr; SVT-AV1 prints its banner and errors itself unless told not to."""
    import logging

    av = require_av()
    os.environ.setdefault("SVT_LOG", "0")  # fatal only: its errors reach the exception, as FFmpeg's
    logger = logging.getLogger("libav")
    if not logger.handlers:
        logger.addHandler(logging.NullHandler())
        logger.propagate = False
    if av.logging.get_level() is None:
        av.logging.set_level(av.logging.ERROR)

