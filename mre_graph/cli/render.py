"""``mre render``: render a patch to PNG/EXR, one frame or a sequence."""
from __future__ import annotations

import json
import re
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..errors import MreError
from ..files import atomic_group, remove_stale_temps
from ..imageio import WRITABLE, ImageError, is_readable_image, write_image
from ..distributed.cli import add_options as add_ray_options, render_on_ray, wants_ray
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
    p.add_argument("--resume", action="store_true",
                   help="skip frames whose files are already written and readable")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors (and --stats)")
    add_ray_options(p)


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
    on_ray = wants_ray(args)
    session = open_session(args, size=args.size, profile=args.profile)
    wanted = _wanted_outputs(session, args.output)
    patch_stem = Path(args.patch).stem if args.patch else "mre"
    out = Path(args.out) if args.out else Path(f"{patch_stem}.png")
    if out.suffix.lower() not in WRITABLE:
        raise MreError(f"-o {out}: cannot write '{out.suffix or 'no suffix'}' files; use .png or .exr",
                       code="bad-argument")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise MreError(f"-o {out}: the folder {folder} does not exist", code="file-not-found")
    frame_range = args.frames or range(session.graph.spec.settings.frames or 1)
    sequence = len(frame_range) > 1
    if on_ray:  # the frames go to Ray workers, written by the same helpers
        return render_on_ray(args, session, wanted, lambda frame: {
            name: frame_path(_output_path(out, name, len(wanted) > 1), frame, sequence) for name in wanted}, frame_range)
    dump_root = Path(args.dump) if args.dump else None
    for place in [folder] + ([dump_root] if dump_root else []):
        if place.is_dir():
            remove_stale_temps(place)
    stateful = _has_frame_state(session, wanted)
    progress = Progress(len(frame_range)) if sequence and sys.stderr.isatty() else None
    written: list[int] = []
    for index, frame in enumerate(frame_range):
        targets = {name: frame_path(_output_path(out, name, len(wanted) > 1), frame, sequence) for name in wanted}
        if args.resume and all(is_readable_image(p) for p in targets.values()):
            if stateful:  # FrameDelay state (adaptation) must see every frame: evaluate, do not write
                session.images(wanted, frame)
            written.append(frame)
        else:
            try:
                _render_frame(session, args, wanted, targets, frame, dump_root, sequence)
            except MreError as exc:
                noted = _with_progress_note(exc, written, frame_range, frame)
                if noted is exc:
                    raise
                raise noted from exc
            written.append(frame)
        if progress:
            progress.step(index + 1)
    if progress:
        progress.done()
    if not args.quiet:  # status on stderr: stdout carries only data (--stats)
        paths = [frame_path(_output_path(out, n, len(wanted) > 1), frame_range[0], sequence) for n in wanted]
        if sequence:
            pattern = frame_path(_output_path(out, wanted[0], len(wanted) > 1), 0, True).name.replace("0000", "####")
            print(f"mre: wrote {len(written)} frames of {len(wanted)} output(s) ({pattern}, ...)", file=sys.stderr)
        else:
            for path in paths:
                print(f"mre: wrote {path}", file=sys.stderr)
    return 0


def _wanted_outputs(session, requested: list[str]) -> list[str]:
    """The outputs to write; every one must give textures (checked before anything is written)."""
    names = session.outputs
    wanted = names if "all" in requested else (requested or names[:1])
    for name in wanted:
        if name not in names:
            raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(names)})", code="unknown-output")
        kind = session.graph.output_type(*session.graph.outputs[name]).name
        if kind not in ("texture", "any"):
            raise MreError(f"output '{name}' gives a {kind}, not an image: name texture outputs with --output "
                           f"(nothing was written)", code="not-a-texture")
    return wanted


def _has_frame_state(session, wanted: list[str]) -> bool:
    plan = session.scheduler.plan(tuple(wanted))
    return any(plan.delayed[n] for n in plan.order)


def _render_frame(session, args, wanted, targets, frame, dump_root, sequence) -> None:
    dumper = None
    if dump_root:
        from ..dump import Dumper
        dump_folder = dump_root / f"{frame:04d}" if sequence else dump_root
        dump_folder.mkdir(parents=True, exist_ok=True)
        dumper = session.scheduler.observer = Dumper(dump_folder, session.graph.outputs)
    result = session.images(wanted, frame)
    with atomic_group() as group:  # one frame's outputs appear together or not at all
        for name in wanted:
            write_output(result[name], targets[name], name, group)
    if dumper:
        dumper.contact_sheet()
    if args.stats:
        print(json.dumps(session.stats.to_dict()), flush=True)


def _with_progress_note(exc: MreError, written: list[int], frame_range: range, frame: int) -> MreError:
    """A failure in a sequence says which frame failed and which finished frames are kept."""
    if len(frame_range) <= 1:
        return exc
    kept = f"frames {written[0]}..{written[-1]} are written and kept" if written else "no frame was written"
    first, *rest = exc.diagnostics
    return type(exc)(replace(first, message=f"frame {frame}: {first.message} ({kept})"), *rest)


def write_output(spread: list, path: Path, name: str, group) -> None:
    from ..session import Image

    if not spread:
        raise MreError(f"output '{name}' is an empty spread: nothing to write", code="empty-output")
    for i, value in enumerate(spread):
        target = path if len(spread) == 1 else path.with_name(f"{path.stem}_{i}{path.suffix}")
        if not isinstance(value, Image):
            raise MreError(f"output '{name}' gave a {type(value).__name__}, not an image: nothing to write "
                           f"to {target}", code="not-a-texture")
        try:
            write_image(group.temp(target), value.pixels, encoding=value.encoding,
                        half=value.format not in ("rgba32f", "rg32f", "r32f"), alpha=value.alpha == "alpha",
                        atomic=False)
        except (ImageError, OSError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise MreError(f"cannot write {target}: {reason}", code="write-failed") from None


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
