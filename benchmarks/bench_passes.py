"""Where a frame's GPU time goes, command by command: patches/mre.yaml (every node dirty, and
camera-only) with each compute dispatch, full-screen pass and draw of the frame timed alone by a
timer query, grouped by node and shader. Each query waits for its command, so the commands do not
overlap as they do in a real frame: the per-command figures add up to more than the frame's own
GPU time (bench_pipeline.py, which also times each node in the frame); work issued outside
these commands (clears, copies, mipmaps, uploads) is not in the table.

    python benchmarks/bench_passes.py [--size 1920x1080] [--repeats 5]
"""
from __future__ import annotations

import argparse
import collections
import contextlib
import time
from pathlib import Path
from typing import Callable

from mre_graph.gl.gpu import Program
from mre_graph.benchmark import Table, machine_info, machine_tag, write_report
from mre_graph.resources import resource_dir
from mre_graph.session import Session

PATCH = resource_dir("patches") / "mre.yaml"
TIMED = ("compute", "run_pass", "draw", "draw_indirect")  # the GPU methods that issue work


class CommandTimer:
    """Wraps the session's GPU methods that issue work; each call is timed by its own query."""

    def __init__(self, session: Session):
        self.session, self.node = session, "-"
        self.times: dict[tuple[str, str, str], list[float]] = collections.defaultdict(list)
        self.on = False
        gpu = session.gpu
        self.query = gpu.timer_kind == "gpu-query"
        for name in TIMED:
            setattr(gpu, name, self._timed(name, getattr(gpu, name)))
        scheduler = session.scheduler
        scheduler._evaluate = self._node(scheduler._evaluate)

    def _measure(self, fn: Callable[[], object]) -> float:
        gpu = self.session.gpu
        if self.query:
            query = gpu.ctx.query(time=True)
            with query:
                fn()
            return query.elapsed / 1e6
        gpu.finish()
        t0 = time.perf_counter()
        fn()
        gpu.finish()
        return (time.perf_counter() - t0) * 1e3

    def _timed(self, kind: str, method):
        def wrapper(*args, **kwargs):
            if not self.on:
                return method(*args, **kwargs)
            program = next(a for a in args if isinstance(a, Program))
            shader = kwargs.get("shader") or (program.files[0] if program.files else "")
            key = (self.node, kind, Path(shader).name if shader else "?")
            self.times[key].append(self._measure(lambda: method(*args, **kwargs)))
        return wrapper

    def _node(self, evaluate):
        def wrapper(st, ctx, args):
            outer, self.node = self.node, st.g.id
            try:
                return evaluate(st, ctx, args)
            finally:
                self.node = outer
        return wrapper

    @contextlib.contextmanager
    def recording(self):
        self.times.clear()
        self.on = True
        try:
            yield
        finally:
            self.on = False


def frames(session: Session, timer: CommandTimer, edit: Callable[[int], None], repeats: int) -> None:
    for i in range(3):  # warm: programs compiled, pool filled
        edit(i)
        session.scheduler.evaluate(("image",), 0)
        session.scheduler.finish_frame()
    with timer.recording():
        for i in range(repeats):
            edit(i)
            session.scheduler.evaluate(("image",), 0)
            session.scheduler.finish_frame()


def median(values: list[float]) -> float:
    s = sorted(values)
    return s[len(s) // 2] if len(s) % 2 else 0.5 * (s[len(s) // 2 - 1] + s[len(s) // 2])


def table(title: str, timer: CommandTimer, repeats: int) -> Table:
    t = Table(title, ["node", "command", "shader", "calls / frame", "ms / frame (sum of medians)", "ms / call median",
                      "share of the commands"])
    rows = []
    for (node, kind, shader), values in timer.times.items():
        calls = len(values) / repeats
        rows.append((node, kind, shader, calls, median(values) * calls, median(values)))
    total = sum(r[4] for r in rows) or 1.0
    for node, kind, shader, calls, per_frame, per_call in sorted(rows, key=lambda r: -r[4]):
        t.add(node, kind, shader, calls, per_frame, per_call, per_frame / total)
    t.notes.append(f"sum of the commands: {total:.3f} ms a frame, each timed alone ({repeats} frames)")
    return t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    session = Session.open(PATCH, size=size)
    try:
        timer = CommandTimer(session)

        def all_dirty(i: int) -> None:
            session.invalidate()

        def camera(i: int) -> None:
            session.set("camera.position", [7.0 + 0.01 * (i % 7), 4.5, 9.0])
        tables = []
        for name, edit in (("every node dirty", all_dirty), ("camera only", camera)):
            frames(session, timer, edit, args.repeats)
            tables.append(table(f"patches/mre.yaml at {args.size}, {name}: GPU time per command "
                                f"(timing: {session.gpu.timer_kind})", timer, args.repeats))
        info = machine_info(session.gpu)
    finally:
        session.close()
    for t in tables:
        print(t.markdown())
    write_report(f"passes-{machine_tag(info)}", tables, info, args.out)


if __name__ == "__main__":
    main()
