"""Where a camera-only frame's CPU issue time goes: patches/mre.yaml with only the camera
moving, as an orbiting user sees it. Issue time is wall clock until the scheduler returns
(before glFinish); beside it, the same frames under cProfile, by function: GL calls (moderngl's
methods, where the driver's work shows) apart from the engine's Python, and the count of GL
objects created per frame (textures, framebuffers: a steady orbit should create none).

    python benchmarks/bench_issue.py [--size 1920x1080] [--frames 60]
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from pathlib import Path

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report
from mre_graph.resources import resource_dir
from mre_graph.session import Session

PATCH = resource_dir("patches") / "mre.yaml"


def camera_frame(session: Session, i: int) -> None:
    session.set("camera.position", [7.0 + 0.01 * (i % 7), 4.5, 9.0])
    session.scheduler.evaluate(("image",), 0)
    session.scheduler.finish_frame()


def issue_times(session: Session, frames: int) -> tuple[Samples, Samples]:
    """Wall clock until the scheduler returns, and of it the time spent waiting for the GPU in
    read-backs (the luminance Pipet reads the frame's average mid-frame)."""
    wall, waited = Samples(), Samples()
    for i in range(frames):
        session.gpu.finish()
        t0 = time.perf_counter()
        session.set("camera.position", [7.0 + 0.01 * (i % 7), 4.5, 9.0])
        session.scheduler.evaluate(("image",), 0)
        wall.values.append((time.perf_counter() - t0) * 1e3)
        waited.values.append(session.stats.waited_ms)
        session.scheduler.finish_frame()
    return wall, waited


def profiled(session: Session, frames: int, top: int) -> tuple[list[tuple[str, float, float]], float]:
    """The functions that take the most own time, per frame: (name, calls, ms), and the total."""
    profile = cProfile.Profile()
    profile.enable()
    for i in range(frames):
        camera_frame(session, i)
    profile.disable()
    stats = pstats.Stats(profile).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    rows = []
    for (file, line, name), (_, calls, own, _, _) in stats.items():
        where = name if file == "~" else f"{Path(file).parent.name}/{Path(file).name}:{line}({name})"
        rows.append((where, calls / frames, own * 1e3 / frames))
    total = sum(r[2] for r in rows)
    return sorted(rows, key=lambda r: -r[2])[:top], total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    session = Session.open(PATCH, size=size)
    rules = {"small scratch kept in a steady stream (default)": True, "scratch freed after each run": False}
    measured = {rule: (Samples(), Samples(), []) for rule in rules}
    try:
        scheduler, pool = session.scheduler, session.scheduler.pool
        for i in range(5):  # warm: programs compiled, pool filled
            camera_frame(session, i)
        blocks = 6
        for block in range(blocks):  # the two scratch rules in alternating blocks of frames
            rule = list(rules)[block % 2]
            scheduler.steady_scratch = rules[rule]
            for i in range(4):  # the stream settles under this rule
                camera_frame(session, i)
            created = pool.created
            wall, waited = issue_times(session, max(1, args.frames // (blocks // 2)))
            measured[rule][0].values.extend(wall.values)
            measured[rule][1].values.extend(waited.values)
            measured[rule][2].append((pool.created - created) / len(wall.values))
        scheduler.steady_scratch = True
        ran = list(session.stats.ran)
        top, total = profiled(session, args.frames, args.top)
        info = machine_info(session.gpu)
    finally:
        session.close()
    summary = Table(f"patches/mre.yaml at {args.size}, camera-only frames: CPU issue time (ms, {args.frames} frames "
                    "a rule, in alternating blocks)",
                    ["scratch rule", "wall median", "of it waiting in read-backs", "issuing (wall less waits) median",
                     "min", "max", "textures created / frame", "nodes run", "goal (issuing, GPU machine)"])
    for rule, (wall, waited, made) in measured.items():
        issuing = Samples([w - r for w, r in zip(wall.values, waited.values)])
        summary.add(rule, wall.median, waited.median, issuing.median, issuing.min, issuing.max,
                    sum(made) / len(made), len(ran), "< 2 ms")
    summary.notes.append("nodes run: " + ", ".join(ran))
    summary.notes.append("scratch rule: what becomes of the textures a re-run node makes for itself and releases "
                         "(mre_graph/scheduler.py, _scratch_rule); the profile below runs the default")
    functions = Table(f"The same frames under cProfile: the {args.top} functions with the most own time "
                      f"(ms per frame; the profiler's own cost inflates Python, total {total:.2f} ms)",
                      ["function", "calls / frame", "own ms / frame", "share"])
    for name, calls, ms in top:
        functions.add(name, calls, ms, ms / total)
    write_report(f"issue-{machine_tag(info)}", [summary, functions], info, args.out)


if __name__ == "__main__":
    main()
