"""Argument types and the options every command shares."""
from __future__ import annotations

import argparse
import re
from fractions import Fraction

from ..errors import Code, MreError
from ..gl.context import BACKENDS, PASS_MODES
from ..patch import MAX_SIZE


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 1, like every other user error
        raise MreError(f"{message} (see `{self.prog} --help`)", code=Code.BAD_ARGUMENT)


VALUE_OPTIONS = ("--size", "--frames", "--set", "-o", "--out", "--output", "--png-level", "--png-bits", "--writers",
                 "--fps", "--crf")
MAX_FPS = 1000


def glue_negative_values(argv: list[str]) -> list[str]:
    """``--size -5x10`` as ``--size=-5x10``: argparse would take the value for an option and say
    'expected one argument' instead of what is wrong with the value."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg in VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-") and len(argv[i + 1]) > 1 \
                and not argv[i + 1].startswith("--"):
            out.append(f"{arg}={argv[i + 1]}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"bad size '{text}': write WIDTHxHEIGHT with positive numbers, e.g. 640x360")
    w, h = int(match.group(1)), int(match.group(2))
    if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
        raise argparse.ArgumentTypeError(f"bad size '{text}': width and height must be 1..{MAX_SIZE}")
    return w, h


def frames(text: str) -> range:
    match = re.fullmatch(r"\s*(\d+)\s*(?::\s*(\d+)\s*)?", text)
    if not match:
        raise argparse.ArgumentTypeError(f"bad frames '{text}': write N (frames 0..N-1) or A:B (A to B inclusive)")
    if match.group(2) is None:
        n = int(match.group(1))
        if n < 1:
            raise argparse.ArgumentTypeError("--frames N needs N >= 1")
        return range(n)
    a, b = int(match.group(1)), int(match.group(2))
    if b < a:
        raise argparse.ArgumentTypeError(f"bad frames '{text}': B must not be below A")
    return range(a, b + 1)


def png_level(text: str) -> int:
    if not re.fullmatch(r"\s*[0-9]\s*", text):
        raise argparse.ArgumentTypeError(f"bad PNG level '{text}': write 0 (no compression) to 9 (smallest)")
    return int(text)


def writers(text: str) -> int:
    if not re.fullmatch(r"\s*\d{1,4}\s*", text):
        raise argparse.ArgumentTypeError(f"bad writer count '{text}': write a number of threads, 0 to write "
                                         "each frame before the next renders")
    return int(text)


def fps(text: str) -> Fraction:
    """A frame rate: ``30``, ``29.97`` or ``30000/1001`` (kept as a fraction: a video's time base)."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*(?:/\s*(\d+)\s*)?", text)
    value = None
    if match and (match.group(2) is None or int(match.group(2)) > 0):
        value = (Fraction(match.group(1)) / Fraction(match.group(2) or 1)).limit_denominator(1001)
    if value is None or not 0 < value <= MAX_FPS:
        raise argparse.ArgumentTypeError(f"bad frame rate '{text}': write frames a second above 0 and at most "
                                         f"{MAX_FPS}, e.g. 30, 29.97 or 30000/1001")
    return value


def crf(text: str) -> int:
    if not re.fullmatch(r"\s*\d{1,3}\s*", text):
        raise argparse.ArgumentTypeError(f"bad quality '{text}': write a whole number, lower is better (libx264: "
                                         "0..51, default 18)")
    return int(text)


def add_common(p: argparse.ArgumentParser, gl: bool = True) -> None:
    p.add_argument("--plugins", action="append", default=[], metavar="DIR", help="folder of plugin nodes (repeatable)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks for errors")
    if gl:
        p.add_argument("--backend", choices=BACKENDS, default="auto", help="OpenGL context backend (default: EGL)")
        p.add_argument("--pass-mode", choices=PASS_MODES, default="auto",
                       help="full-screen passes as compute or fragment shaders (auto: by device)")


def open_session(args, size=None, profile=False):
    """The session a GL command works on: the patch (or the default one) with ``--set`` applied."""
    from ..resources import default_patch
    from ..session import Session

    session = Session.open(args.patch or str(default_patch()), size=size, plugins=args.plugins,
                           backend=args.backend, pass_mode=args.pass_mode, profile=profile)
    for assignment in getattr(args, "set", []):
        session.set_from_text(assignment)
    return session
