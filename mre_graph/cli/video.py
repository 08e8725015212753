"""``mre render``'s video output: ``-o NAME.mp4|.webm|.mov`` with ``--fps``, ``--crf``, ``--codec``.

Everything about the options is checked before a frame renders: the container and encoder
(PyAV installed, the encoder in this build), the quality's range, and what does not go with a
video (``--resume``, ``--png-level``, ``#`` frame numbers in the name).
"""
from __future__ import annotations

import argparse
from fractions import Fraction
from pathlib import Path

from ..errors import Code, MreError
from ..video import VIDEO_SUFFIXES, is_video
from ..video.codecs import CODECS, CONTAINERS, INSTALL, VideoSpec
from ..video.codecs import video_spec as make_spec
from .options import crf, fps

VIDEO_ONLY = ("fps", "crf", "codec")


def add_options(p: argparse.ArgumentParser) -> None:
    defaults = ", ".join(f"{CONTAINERS[s][0]} for {s}" for s in VIDEO_SUFFIXES)
    g = p.add_argument_group(f"video (-o NAME{'|'.join(VIDEO_SUFFIXES)}; needs PyAV: {INSTALL})")
    g.add_argument("--fps", type=fps, metavar="RATE",
                   help="the video's frame rate: 30, 29.97, 30000/1001 (default: the patch's settings.fps, 30 "
                        "unless it sets one; animation time always follows settings.fps)")
    g.add_argument("--crf", type=crf, metavar="N",
                   help="constant quality, lower is better and larger (default: "
                        + ", ".join(f"{c.name} {c.crf[0]}" for c in CODECS.values() if c.crf) + ")")
    g.add_argument("--codec", metavar="ENCODER",
                   help=f"the FFmpeg encoder (default: {defaults}, else the next one the build has)")


def video_spec(args, out: Path, session) -> VideoSpec | None:
    """The video ``-o`` asks for (None: PNG or EXR frames), its options checked."""
    if not is_video(out):
        used = [name for name in VIDEO_ONLY if getattr(args, name, None) is not None]
        if used:
            raise MreError(f"--{used[0]} goes with a video output (-o NAME{', '.join(VIDEO_SUFFIXES)})",
                           code=Code.BAD_ARGUMENT)
        return None
    if args.resume:
        raise MreError(f"-o {out}: --resume does not go with a video (a video is written whole): render the "
                       "range again, or to PNG frames to resume", code=Code.BAD_ARGUMENT)
    if "#" in out.name:
        raise MreError(f"-o {out}: a video holds every frame of the range in one file: leave the #s out of its "
                       "name", code=Code.BAD_ARGUMENT)
    if args.png_level is not None:
        raise MreError("--png-level does not go with a video output (--crf sets its quality)", code=Code.BAD_ARGUMENT)
    rate = args.fps if args.fps is not None else Fraction(session.graph.spec.settings.fps).limit_denominator(1001)
    return make_spec(out, args.codec, rate, args.crf)
