"""``mre render --ray``: the options, and the hand-off from the render command to the driver."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from dataclasses import replace
from typing import TYPE_CHECKING, Callable, Mapping

from ..errors import Code, MreError
from . import DEFAULT_PREROLL, MODES
from .driver import Cluster, render_frames
from .worker import Job

if TYPE_CHECKING:
    from ..video.codecs import VideoSpec

RAY_ONLY = ("ray_mode", "preroll", "workers", "chunk")


def add_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("sequences on Ray (pip install '.[ray]')")
    g.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="render the frames on Ray workers: a local instance, or the cluster at ADDRESS "
                        "('auto', host:port, ray://...); put it after the patch")
    g.add_argument("--ray-mode", choices=MODES, help="how frame state (luminance adaptation) crosses chunks: "
                                                      "exact (default: identical to a serial run) or preroll")
    g.add_argument("--preroll", type=_count, metavar="K",
                   help=f"preroll mode: warm-up frames before each chunk (default {DEFAULT_PREROLL})")
    g.add_argument("--workers", type=_positive, metavar="N",
                   help="Ray workers (default: one a GPU, or one a CPU where there is none)")
    g.add_argument("--chunk", type=_positive, metavar="N", help="frames a chunk (default: chosen from the range)")


def wants_ray(args) -> bool:
    """Whether ``--ray`` was given; the Ray-only options without it are an error."""
    if getattr(args, "ray", None) is not None:
        if args.patch is None and args.ray.lower().endswith((".yaml", ".yml")):  # `mre render --ray patch.yaml`
            args.patch, args.ray = args.ray, "local"
        return True
    used = [name for name in RAY_ONLY if getattr(args, name, None) is not None]
    if used:
        raise MreError(f"--{used[0].replace('_', '-')} needs --ray", code=Code.BAD_ARGUMENT)
    return False


def render_on_ray(args, session, wanted: list[str], targets: Callable[[int], Mapping[str, Path]],
                  frame_range: range, video: "VideoSpec | None" = None) -> int:
    """Render the command's frame range on Ray with its options; ``session`` (the command's,
    --set applied) gives the driver its view of the patch; the workers open their own. A
    ``video`` is encoded here, the frames re-ordered first: the file of a serial run."""
    from ..resources import default_patch
    for flag, value in (("--dump", args.dump), ("--profile", args.profile)):
        if value:
            raise MreError(f"{flag} does not go with --ray (render without --ray for it)", code=Code.BAD_ARGUMENT)
    mode = args.ray_mode or ("preroll" if args.preroll is not None else "exact")
    if args.preroll is not None and mode != "preroll":
        raise MreError("--preroll goes with --ray-mode preroll", code=Code.BAD_ARGUMENT)
    plan = session.scheduler.plan(tuple(wanted))
    job = Job(str(args.patch or default_patch()), tuple(wanted), args.size, tuple(args.set), tuple(args.plugins),
              args.backend, args.pass_mode, preroll=DEFAULT_PREROLL if args.preroll is None else args.preroll,
              stats=args.stats, png_level=args.png_level if args.png_level is not None else
              (1 if len(frame_range) > 1 else 6), gpu_encode=args.encode == "gpu")
    session.close()
    from ..output.progress import Progress
    bar = Progress(len(frame_range)) if len(frame_range) > 1 and sys.stderr.isatty() and not args.quiet else None
    writer = _VideoSink(video, wanted, targets) if video else None
    try:
        report = render_frames(job, session.graph, plan, frame_range, targets, mode,
                               Cluster(args.ray, args.workers, args.chunk), args.resume,
                               (lambda done, total: bar.step(done)) if bar else None,
                               (lambda stats: print(json.dumps(stats), flush=True)) if args.stats else None,
                               writer.submit if writer else None)
        if writer:
            writer.video.close()
    except MreError as exc:
        if writer is None:
            raise
        raise _with_note(exc, writer.video.kept_note()) from exc
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, or SIGTERM through the handler ray.init installs
        if writer is None:
            raise
        if bar:
            bar.done()
        print(f"mre: interrupted ({writer.video.kept_note()})", file=sys.stderr)
        return 130
    finally:
        if writer:
            writer.video.abort()
    if bar:
        bar.done()
    if writer:
        if not args.quiet:
            for line in writer.video.report():
                print(f"mre: {line}", file=sys.stderr)
            print(f"mre: {len(report.written)} frames rendered on Ray ({len(report.workers)} worker(s), {mode} "
                  "mode)", file=sys.stderr)
        return 0
    if not args.quiet:
        how = f"{len(report.workers)} worker(s), {mode} mode" if report.workers else "nothing to render"
        kept = f", {len(report.skipped)} already there" if report.skipped else ""
        print(f"mre: wrote {len(report.written)} frames of {len(wanted)} output(s) on Ray ({how}{kept})",
              file=sys.stderr)
        if report.mismatched:
            print(f"mre: warning: on {len(report.mismatched)} frame(s) (first {report.mismatched[0]}) a worker's "
                  "adapted luminance differed from the first phase's: the workers' devices do not render alike",
                  file=sys.stderr)
    return 0


class _VideoSink:
    """The driver's end of a video on Ray: each frame's images, in frame order, into the videos."""

    def __init__(self, spec: "VideoSpec", wanted: list[str], targets: Callable[[int], Mapping[str, Path]]):
        from ..video.writer import VideoWriter
        self.video = VideoWriter(spec)
        self.wanted, self.targets = wanted, targets

    def submit(self, frame: int, images: dict) -> None:
        from ..output.writers import frame_files
        targets = self.targets(frame)
        self.video.submit(frame, frame_files({name: images[name] for name in self.wanted},
                                             {name: Path(targets[name]) for name in self.wanted}))


def _with_note(exc: MreError, note: str) -> MreError:
    first, *rest = exc.diagnostics
    return type(exc)(replace(first, message=f"{first.message} ({note})"), *rest)


def _positive(text: str) -> int:
    value = _count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got '{text}'")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got '{text}'")
    return value
