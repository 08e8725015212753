"""``mre render``: render a patch to PNG/EXR, one frame or a sequence."""
from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from ..errors import MreError
from ..imageio import WRITABLE, ImageError, write_image
from .options import frames, open_session, size

NAME = "render"
HELP = "render a patch to PNG/EXR"


def configure(p) -> None:
    p.add_argument("patch", nargs="?", help="patch file (default: the built-in mre.yaml)")
    p.add_argument("-o", "--out", help="output file (.png or .exr; default: PATCH_STEM.png); "
                                       "sequences get _#### frame numbers")
    p.add_argument("--size", type=size, help="render size WxH (overrides the patch)")
    p.add_argument("--set", action="append", default=[], metavar="NODE.PIN=VALUE", help="set a pin (YAML value)")
    p.add_argument("--output", action="append", default=[], metavar="NAME",
                   help="which patch output to write (repeatable; 'all' for every one; default: the first)")
    p.add_argument("--frames", type=frames, help="N (0..N-1) or A:B (inclusive)")
    p.add_argument("--dump", metavar="DIR", help="write every evaluated texture and a contact sheet")
    p.add_argument("--stats", action="store_true", help="print one JSON line of stats per frame")
    p.add_argument("--profile", action="store_true", help="time each node on the GPU (slower)")


def frame_path(out: Path, frame: int, sequence: bool) -> Path:
    """Where a frame goes: ``#`` runs in the name are the frame number, else ``_####``."""
    name = out.name
    if "#" in name:
        return out.with_name(re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", name, count=1))
    if sequence:
        return out.with_name(f"{out.stem}_{frame:04d}{out.suffix}")
    return out


def _output_path(base: Path, name: str, several: bool) -> Path:
    return base.with_name(f"{base.stem}_{name}{base.suffix}") if several else base


def run(args) -> int:
    session = open_session(args, size=args.size, profile=args.profile)
    names = session.outputs
    wanted = names if "all" in args.output else (args.output or names[:1])
    for name in wanted:
        if name not in names:
            raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(names)})", code="unknown-output")
    patch_stem = Path(args.patch).stem if args.patch else "mre"
    out = Path(args.out) if args.out else Path(f"{patch_stem}.png")
    if out.suffix.lower() not in WRITABLE:
        raise MreError(f"-o {out}: cannot write '{out.suffix or 'no suffix'}' files; use .png or .exr",
                       code="bad-argument")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise MreError(f"-o {out}: the folder {out.parent} does not exist", code="file-not-found")
    settings = session.graph.spec.settings
    frame_range = args.frames or range(settings.frames or 1)
    sequence = len(frame_range) > 1
    dump_root = Path(args.dump) if args.dump else None
    if dump_root:
        dump_root.mkdir(parents=True, exist_ok=True)
    progress = Progress(len(frame_range)) if sequence and sys.stderr.isatty() else None
    for index, frame in enumerate(frame_range):
        dumper = None
        if dump_root:
            from ..dump import Dumper
            folder = dump_root / f"{frame:04d}" if sequence else dump_root
            folder.mkdir(parents=True, exist_ok=True)
            dumper = session.scheduler.observer = Dumper(folder)
        result = session.images(wanted, frame)
        for name in wanted:
            write_output(result[name], frame_path(_output_path(out, name, len(wanted) > 1), frame, sequence), name)
        if dumper:
            dumper.contact_sheet()
        if args.stats:
            print(json.dumps(session.stats.to_dict()), flush=True)
        if progress:
            progress.step(index + 1)
    if progress:
        progress.done()
    return 0


def write_output(spread: list, path: Path, name: str) -> None:
    from ..session import Image

    if not spread:
        raise MreError(f"output '{name}' is an empty spread: nothing to write", code="empty-output")
    for i, value in enumerate(spread):
        target = path if len(spread) == 1 else path.with_name(f"{path.stem}_{i}{path.suffix}")
        if not isinstance(value, Image):
            raise MreError(f"output '{name}' is a value ({value!r}), not a texture: nothing to write to {target}",
                           code="not-a-texture")
        try:
            write_image(target, value.pixels, encoding=value.encoding,
                        half=value.format not in ("rgba32f", "rg32f", "r32f"))
        except (ImageError, OSError) as exc:
            raise MreError(f"cannot write {target}: {exc}", code="write-failed") from None


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int):
        self.total = total
        self.start = time.perf_counter()

    def step(self, done: int) -> None:
        width = 30
        filled = int(width * done / self.total)
        rate = done / max(time.perf_counter() - self.start, 1e-9)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} frames {rate:.1f} fps")
        sys.stderr.flush()

    def done(self) -> None:
        sys.stderr.write("\n")
