"""``mre render``: render a patch to PNG/EXR, one frame or a sequence, or a sequence to video."""
from __future__ import annotations

import contextlib
import signal
import sys
import threading
from pathlib import Path

from ..errors import Code, MreError
from ..files import remove_stale_temps
from ..imageio import EXR_SUFFIXES, PNG_SUFFIXES, WRITABLE
from ..video import VIDEO_SUFFIXES, is_video
from ..distributed.cli import add_options as add_ray_options, render_on_ray, wants_ray
from ..output.interrupts import interrupt
from ..output.naming import frame_digits, frame_path, output_path, sequence_pattern, wanted_outputs
from ..output.progress import Progress
from ..output.sequence import SequenceRender, WriteOptions
from .options import frames, open_session, png_level, size, writers
from .video import add_options as add_video_options, video_spec

NAME = "render"
HELP = "render a patch to PNG/EXR, or a sequence to MP4/WebM/MOV video"


def configure(p) -> None:
    p.add_argument("patch", nargs="?", help="patch file (default: the built-in mre.yaml)")
    p.add_argument("-o", "--out", help="output file (.png or .exr; default: PATCH_STEM.png; sequences get _#### "
                                       "frame numbers), or a video of the frames (.mp4, .webm, .mov)")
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
    p.add_argument("--png-level", type=png_level, metavar="0-9",
                   help="PNG compression level (zlib; default: 1 for sequences, 6 for one frame)")
    p.add_argument("--png-bits", type=int, choices=(8, 16), default=8,
                   help="bits a PNG channel (16: for grading and data; not with --ray)")
    p.add_argument("--writers", type=writers, metavar="N",
                   help="threads encoding and writing frames (default: one per core; 0: one frame at a "
                        "time, written before the next renders; a video has one encoder thread, 0 encodes it "
                        "in the render loop)")
    p.add_argument("--encode", choices=("gpu", "cpu"), default="gpu",
                   help="where PNG and video pixels are display-encoded (sRGB, dither, 8 bits): on the GPU (default; "
                        "the CPU where the GL context has no compute shaders) or on the CPU")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors (and --stats)")
    add_video_options(p)
    add_ray_options(p)


class Terminated(KeyboardInterrupt):
    """SIGTERM, stopping a render as Ctrl-C does (exit 143 rather than 130)."""

    exit_code = 143


def interrupt_code(exc: BaseException, signals: "_Signals | None" = None) -> int:
    """The exit status of an interrupt: 130 for Ctrl-C (SIGINT), 143 for SIGTERM (128 + the
    signal); where several came (a second one while the first was being handled), the first."""
    if signals is not None and signals.first is not None:
        return 128 + signals.first
    return getattr(exc, "exit_code", 130)


def run(args) -> int:
    with _terminate_as_interrupt() as signals:  # from the start: a SIGTERM while the patch opens says so too
        try:
            return _run(args, signals)
        except KeyboardInterrupt as exc:
            print("mre: interrupted", file=sys.stderr)
            return interrupt_code(exc, signals)


def _run(args, signals: "_Signals") -> int:
    on_ray = wants_ray(args)
    if on_ray and args.png_bits != 8:
        raise MreError("--png-bits 16 does not go with --ray (its workers write 8-bit PNGs)", code=Code.BAD_ARGUMENT)
    with open_session(args, size=args.size, profile=args.profile) as session:  # closed however it ends
        return _render(args, signals, session, on_ray)


def _render(args, signals: "_Signals", session, on_ray: bool) -> int:
    out = _output_base(args)
    exr = out.suffix.lower() in EXR_SUFFIXES
    video = video_spec(args, out, session)
    notes: list[str] = []
    wanted = wanted_outputs(session, args.output, scene_linear=exr, clipped=not exr, notes=notes)
    frame_range = args.frames or range(session.graph.spec.settings.frames or 1)
    sequence = len(frame_range) > 1
    digits = frame_digits(frame_range)

    def targets(frame: int) -> dict[str, Path]:
        if video:  # every frame into the same files
            return {name: output_path(out, name, len(wanted) > 1) for name in wanted}
        return {name: frame_path(output_path(out, name, len(wanted) > 1), frame, sequence, digits)
                for name in wanted}

    if on_ray:  # the frames go to Ray workers, written by the same helpers
        code = render_on_ray(args, session, wanted, targets, frame_range, video)
        return interrupt_code(KeyboardInterrupt(), signals) if code == 130 else code
    dump_root = Path(args.dump) if args.dump else None
    for place in [out.parent if str(out.parent) else Path(".")] + ([dump_root] if dump_root else []):
        if place.is_dir():
            remove_stale_temps(place)

    render = SequenceRender(session, wanted, frame_range, targets, _write_options(args, out, sequence, video),
                            stateful=_has_frame_state(session, wanted), dump_root=dump_root, stats=args.stats,
                            resume=args.resume,
                            progress=Progress(len(frame_range)) if sequence and sys.stderr.isatty() else None)
    try:
        render.run()
    except KeyboardInterrupt as exc:
        print(f"mre: {render.interrupted_note()}", file=sys.stderr)
        return interrupt_code(exc, signals)
    if not args.quiet:  # status on stderr: stdout carries only data (--stats)
        for warning in [*notes, *render.warnings]:
            print(f"mre: note: {warning}", file=sys.stderr)
        if exr and not args.output and wanted[0] != session.outputs[0]:
            print(f"mre: note: {out.name} holds '{wanted[0]}', the first scene-linear output; the display-referred "
                  f"'{session.outputs[0]}' goes to a PNG, or into the EXR with --output {session.outputs[0]}",
                  file=sys.stderr)
        if video:
            for line in render.writer.report():
                print(f"mre: {line}", file=sys.stderr)
            if sequence:
                print(f"mre: {len(render.written)} frames{render.summary()}", file=sys.stderr)
        elif sequence:
            pattern = sequence_pattern(output_path(out, wanted[0], len(wanted) > 1), digits)
            skipped = f", skipped {render.skipped} already there," if render.skipped else ""
            plural = "s" if render.encoded != 1 else ""
            print(f"mre: wrote {render.encoded} frame{plural}{skipped} of {len(wanted)} output(s) ({pattern}, ...)"
                  f"{render.summary()}", file=sys.stderr)
        else:
            for path in dict.fromkeys(targets(frame_range[0]).values()):  # several outputs may share an EXR
                print(f"mre: wrote {path}", file=sys.stderr)
    return 0


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM stops a render as Ctrl-C does (what is finished is kept: committed frames, or a
    video completed with the frames so far), instead of killing it mid-write."""
    state = _Signals()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def terminate(signum, frame):
        state.first = signal.SIGTERM if state.first is None else state.first
        interrupt(Terminated())  # now, or as the writer's lock is given back

    def ctrl_c(signum, frame):
        state.first = signal.SIGINT if state.first is None else state.first
        interrupt(KeyboardInterrupt())

    previous = signal.signal(signal.SIGTERM, terminate)
    previous_int = signal.getsignal(signal.SIGINT)
    if previous_int is signal.default_int_handler:  # not where SIGINT is ignored (a background job)
        signal.signal(signal.SIGINT, ctrl_c)
    try:
        yield state
    finally:
        signal.signal(signal.SIGTERM, previous)
        if previous_int is signal.default_int_handler:
            signal.signal(signal.SIGINT, previous_int)


class _Signals:
    first: "signal.Signals | None" = None  # the first of SIGINT / SIGTERM that came


def _output_base(args) -> Path:
    """``-o`` (default ``PATCH_STEM.png``), checked before anything renders."""
    patch_stem = Path(args.patch).stem if args.patch else "mre"
    out = Path(args.out) if args.out else Path(f"{patch_stem}.png")
    if out.suffix.lower() not in WRITABLE + VIDEO_SUFFIXES:
        raise MreError(f"-o {out}: cannot write '{out.suffix or 'no suffix'}' files; use .png or .exr, or "
                       f"{', '.join(VIDEO_SUFFIXES)} for a video", code=Code.BAD_ARGUMENT)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise MreError(f"-o {out}: the folder {folder} does not exist", code=Code.FILE_NOT_FOUND)
    return out


def _write_options(args, out: Path, sequence: bool, video) -> WriteOptions:
    """How frames are read back and written: 8-bit for PNG and video (encoded on the GPU unless
    ``--encode cpu``), the storage type for EXR (half stays half)."""
    png = out.suffix.lower() in PNG_SUFFIXES
    if args.png_bits != 8 and not png:
        raise MreError(f"--png-bits {args.png_bits} goes with PNG outputs, not {out.suffix or 'this one'}",
                       code=Code.BAD_ARGUMENT)
    eight_bit = (png and args.png_bits == 8) or is_video(out)
    level = args.png_level if args.png_level is not None else (1 if sequence else 6)
    return WriteOptions(read="8bit" if eight_bit else "native", workers=args.writers, png_level=level,
                        png_bits=args.png_bits, gpu_encode=args.encode == "gpu", video=video)


def _has_frame_state(session, wanted: list[str]) -> bool:
    plan = session.scheduler.plan(tuple(wanted))
    return any(plan.delayed[n] for n in plan.order)
