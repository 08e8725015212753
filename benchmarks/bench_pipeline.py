"""The whole pipeline (patches/mre.yaml): frame and per-node times at three sizes with every
node dirty and with only the camera moving; re-evaluation after small edits; peak pooled
texture memory against the minimal live set; and the spread of FillFront's time.

    python benchmarks/bench_pipeline.py [--sizes 512x512,1920x1080,3840x2160] [--repeats 7]

Frame times are wall clock from the first node to glFinish (no read-back), medians of
``--repeats``; beside them, the frame's GPU time (one timer query around the whole frame, on
GPUs) and its CPU issue time (wall clock until the scheduler returns, before glFinish; the
process's CPU time beside it: a driver that waits by spinning counts in both). Per-node times
come from separate profiled frames (timer queries on GPUs, wall clock after glFinish on llvmpipe).
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report
from mre_graph.gl.textures import Texture
from mre_graph.resources import resource_dir
from mre_graph.session import Session

PATCH = resource_dir("patches") / "mre.yaml"
EDITS = {  # what a user changes between frames, and the pin that carries it
    "nothing": None,
    "camera only": ("camera.position", lambda i: [7.0 + 0.01 * (i % 7), 4.5, 9.0]),
    "a fog pin": ("fog_density.value", lambda i: 0.012 + 0.001 * (i % 5)),
    "a tone-map pin": ("exposure.value", lambda i: 0.1 * (i % 5)),
}


class FrameTimes:
    """Samples of one kind of frame: wall to glFinish, GPU (timer query), CPU issue, process CPU."""

    def __init__(self) -> None:
        self.wall, self.gpu, self.issue, self.cpu = Samples(), Samples(), Samples(), Samples()
        self.waited = Samples()  # of the issue time: waiting for the GPU in read-backs (the luminance Pipet)

    @property
    def median(self) -> float:
        return self.wall.median

    @property
    def min(self) -> float:
        return self.wall.min

    @property
    def max(self) -> float:
        return self.wall.max


def frame_ms(session: Session, times: FrameTimes, before=None) -> None:
    gpu = session.gpu
    if before:
        before()
    gpu.finish()
    query = session.gpu.ctx.query(time=True) if gpu.timer_kind == "gpu-query" else None
    t0, c0 = time.perf_counter(), time.process_time()
    if query is not None:
        with query:
            session.scheduler.evaluate(("image",), 0)
    else:
        session.scheduler.evaluate(("image",), 0)
    t1, c1 = time.perf_counter(), time.process_time()
    session.scheduler.finish_frame()
    gpu.finish()
    times.wall.values.append((time.perf_counter() - t0) * 1e3)
    times.issue.values.append((t1 - t0) * 1e3)
    times.waited.values.append(session.stats.waited_ms)
    times.cpu.values.append((c1 - c0) * 1e3)
    if query is not None:
        times.gpu.values.append(query.elapsed / 1e6)


def frames(session: Session, repeats: int, before) -> FrameTimes:
    times = FrameTimes()
    for i in range(repeats):
        frame_ms(session, times, lambda i=i: before(i))
    return times


def node_times(session: Session, repeats: int) -> tuple[dict[str, Samples], dict[str, Samples]]:
    """Each node's GPU time and CPU issue time in profiled all-dirty frames."""
    profiled = Session.open(PATCH, size=session.size, pass_mode=session.pass_mode, profile=True)
    per: dict[str, Samples] = {}
    cpu: dict[str, Samples] = {}
    try:
        for i in range(repeats + 1):
            profiled.invalidate()
            profiled.scheduler.evaluate(("image",), 0)
            profiled.scheduler.finish_frame()
            if i:
                for nid, ms in profiled.stats.times_ms.items():
                    per.setdefault(nid, Samples()).values.append(ms)
                    cpu.setdefault(nid, Samples()).values.append(profiled.stats.cpu_ms.get(nid, float("nan")))
    finally:
        profiled.close()
    return per, cpu


def live_set(session: Session, edit=None, lead: int = 5) -> tuple[int, int, str, float]:
    """(peak pooled bytes, minimal live bytes, what sits idle at the peak, textures made) of one
    frame after ``edit`` (default: every node dirty), the last of ``lead`` + 1 such frames in a row.
    The minimal live set is the largest, over the nodes in evaluation order, of what must exist
    while a node runs: the outputs produced so far that a later node still reads, that the frame
    returns, or that the cache keeps for the next frame (outputs of nodes that do not depend on
    time), the outputs of the nodes the frame does not re-run, plus the node's own scratch
    textures at their peak."""
    edit = edit or (lambda i: session.invalidate())
    scheduler, pool = session.scheduler, session.scheduler.pool
    for i in range(lead):
        edit(i)
        scheduler.evaluate(("image",), 0)
        scheduler.finish_frame()
    plan = scheduler.plan(("image",))
    last_reader = {n: i for i, n in enumerate(plan.order)}
    for i, nid in enumerate(plan.order):
        for _, src, _ in plan.inputs[nid] + plan.lazy[nid]:
            last_reader[src] = max(last_reader[src], i)
    for nid in plan.order:
        if nid in plan.held or nid not in plan.volatile:  # returned, or kept by the cache
            last_reader[nid] = len(plan.order)
    output_bytes: dict[str, int] = {}
    scratch: dict[str, int] = {}
    live = {"now": 0, "peak": 0, "node": None, "allocated": 0, "idle": ""}
    acquire, release = pool.acquire, pool.release

    def tracked_acquire(*args, **kwargs):
        tex = acquire(*args, **kwargs)
        live["now"] += tex.nbytes
        live["peak"] = max(live["peak"], live["now"])
        if pool.allocated_bytes > live["allocated"]:  # a new high-water mark: what sits idle in the pool
            live["allocated"] = pool.allocated_bytes
            idle = {f"{k[0][0]}x{k[0][1]} {k[1]}": sum(t.nbytes for t in v) for k, v in pool._free.items() if v}
            live["idle"] = ", ".join(f"{k} {b / 2 ** 20:.1f} MB" for k, b in sorted(idle.items(), key=lambda kv: -kv[1])
                                     [:4]) or "nothing"
        return tex

    def tracked_release(tex):
        release(tex)
        if tex.refs == 0:
            live["now"] -= tex.nbytes

    evaluate = scheduler._evaluate

    def per_node(st, ctx, args):
        live["peak"] = live["now"] = 0
        out = evaluate(st, ctx, args)
        made = sum(v.nbytes for spread in out.values() for v in spread if isinstance(v, Texture))
        output_bytes[st.g.id] = made
        scratch[st.g.id] = max(0, live["peak"] - made)
        return out
    pool.acquire, pool.release, scheduler._evaluate = tracked_acquire, tracked_release, per_node
    created = pool.created
    try:
        edit(lead)
        scheduler.evaluate(("image",), 0)
        peak = session.stats.texture_bytes["peak"]
        scheduler.finish_frame()
    finally:
        del pool.acquire, pool.release, scheduler._evaluate
    order = [n for n in plan.order if n in output_bytes]
    cached = sum(v.nbytes for nid in plan.order if nid not in output_bytes
                 for spread in scheduler.states[nid].outputs.values() for v in spread if isinstance(v, Texture))
    minimal = 0
    for i, nid in enumerate(order):
        alive = sum(output_bytes[m] for j, m in enumerate(order[:i + 1]) if last_reader[m] >= plan.order.index(nid))
        minimal = max(minimal, cached + alive + scratch[nid])
    return peak, minimal, live["idle"], pool.created - created


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="512x512,1920x1080,3840x2160")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    session = Session.open(PATCH, size=sizes[0])
    info = machine_info(session.gpu)
    info["pass_mode"] = session.pass_mode
    totals = Table("Whole pipeline, patches/mre.yaml: frame time (ms), wall clock to glFinish, no read-back",
                   ["size", "all dirty median", "all dirty min", "all dirty max", "camera only median",
                    "camera only min", "camera only max", "camera / all"])
    split = Table("Whole pipeline, patches/mre.yaml: GPU time (one timer query over the frame) and CPU issue "
                  "time (wall until the scheduler returns; of it, the waits for the GPU in read-backs; process CPU "
                  "time beside it), medians (ms)",
                  ["size", "frame", "wall to glFinish", "GPU", "CPU issue", "of it waiting in read-backs",
                   "issuing (less the waits)", "process CPU", "goal (GPU)"])
    per_node_tables, dirty, memory = [], [], Table(
        "Memory: peak pooled texture bytes against the minimal live set, per pool policy and kind of frame",
        ["size", "policy", "frames", "peak pooled MB", "minimal live MB", "ratio", "frame ms", "textures made",
         "idle in the pool at the peak (largest)"])
    fill_front = Table("FillFront's spread, all-dirty frames (ms)", ["size", "first frame", "min", "median", "p90",
                                                                     "max", "samples"])
    for w, h in sizes:
        session.size = (w, h)
        session.render("image")  # warm: programs compiled, pool filled
        reps = args.repeats if w * h <= 1920 * 1080 else max(3, args.repeats // 2)
        cam = EDITS["camera only"]
        all_dirty = frames(session, reps, lambda i: session.invalidate())
        camera = frames(session, reps, lambda i: session.set(cam[0], cam[1](i)))
        totals.add(f"{w}x{h}", all_dirty.median, all_dirty.min, all_dirty.max, camera.median, camera.min, camera.max,
                   camera.median / all_dirty.median)
        goal = {(1920, 1080): "< 2 ms", (3840, 2160): "< 6 ms"}.get((w, h), "-")
        for name, t in (("all dirty", all_dirty), ("camera only", camera)):
            split.add(f"{w}x{h}", name, t.wall.median, t.gpu.median if t.gpu.values else "n/a (no timer queries)",
                      t.issue.median, t.waited.median,
                      statistics.median(i - w for i, w in zip(t.issue.values, t.waited.values)), t.cpu.median, goal)
        per, cpu = node_times(session, reps)
        t = Table(f"Per node at {w}x{h}, every node dirty, timing: {session.gpu.timer_kind} (median of {reps})",
                  ["node", "type", "median ms", "min ms", "max ms", "share of the sum", "CPU issue ms"])
        total = sum(s.median for s in per.values())
        total_cpu = sum(s.median for s in cpu.values())
        for nid, s in sorted(per.items(), key=lambda kv: -kv[1].median):
            t.add(nid, session.graph.nodes[nid].cls.type_name, s.median, s.min, s.max, s.median / total,
                  cpu[nid].median)
        gap = (f"the scheduler and pool between nodes and the waits for the GPU (read-backs) take the other "
               f"{max(0.0, all_dirty.issue.median - total_cpu):.3g} ms of issuing" if session.gpu.timer_kind == "gpu-query"
               else "on a software rasteriser the rasterising runs inside the GL calls and their flushes, so issue "
                    "and GPU time are not separable here")
        t.notes.append(f"sum of node medians: {total:.4g} ms of GPU time, {total_cpu:.4g} ms of CPU issue time; the "
                       f"unprofiled all-dirty frame took {all_dirty.wall.median:.4g} ms wall to glFinish "
                       f"({all_dirty.issue.median:.4g} ms issuing): {gap}")
        noted = session.stats.notes  # how nodes chose to run (FillFront's raster and any fallback)
        if noted:
            t.notes.append("the nodes noted: " + "; ".join(f"{nid}: " + ", ".join(f"{k} {v}" for k, v in n.items())
                                                          for nid, n in sorted(noted.items())))
        per_node_tables.append(t)
        if (w, h) == (1920, 1080) or (w, h) == sizes[min(1, len(sizes) - 1)]:
            d = Table(f"Re-evaluation at {w}x{h} after an edit (median of {reps} frames)",
                      ["edit", "frame ms", "vs all dirty", "nodes that ran"])
            for name, edit in EDITS.items():
                before = (lambda i: None) if edit is None else (lambda i, e=edit: session.set(e[0], e[1](i)))
                s = frames(session, reps, before)
                d.add(name, s.median, s.median / all_dirty.median, ", ".join(session.stats.ran) or "-")
            d.add("everything", all_dirty.median, 1.0, f"all {len(session.graph.nodes)} nodes")
            dirty.append(d)
        lean = Session.open(PATCH, size=(w, h), pass_mode=session.pass_mode, memory="lean")
        lean.render("image")
        lean_frames = frames(lean, reps, lambda i: lean.invalidate())
        for policy, s, ms in (("reuse", session, all_dirty.median), ("lean", lean, lean_frames.median)):
            for kind, edit in (("all dirty", None), ("camera only", lambda i, s=s: s.set(cam[0], cam[1](i)))):
                peak, minimal, idle, made = live_set(s, edit)
                memory.add(f"{w}x{h}", policy, kind, peak / 2 ** 20, minimal / 2 ** 20, peak / minimal,
                           ms if kind == "all dirty" else camera.median if s is session else "-", made, idle)
        lean.close()
        first, later = spread(w, h, session.pass_mode, 60 if w * h <= 1920 * 1080 else 15)
        fill_front.add(f"{w}x{h}", first, min(later), statistics.median(later),
                       sorted(later)[int(0.9 * (len(later) - 1))], max(later), len(later))
    fill_front.notes.append("each sample re-runs FillFront alone (profiled: timer query on GPUs, wall clock after "
                            "glFinish on llvmpipe); 'first frame' includes allocating its targets and compiling")
    memory.notes.append("minimal live set: for each node in order, the outputs still to be read (or returned, or "
                        "cached for the next frame) plus the node's own scratch textures at their peak; the goal: "
                        "peak <= 1.25 x minimal. Each row is the last of six such frames in a row. reuse keeps "
                        "released textures for later requests of their size and format (OpenGL textures of other "
                        "sizes or formats cannot share memory) and, in a steady stream of edits, the re-run nodes' "
                        "small scratch for their next run; lean frees them when the last frame asked for that shape "
                        "no more. textures made: in that frame (a steady stream should make few)")
    session.close()
    split.notes.append("goal for the camera-only frame's CPU issue on the GPU machine: < 2 ms (the issuing, less the "
                       "waits: the luminance Pipet reads the frame's average back mid-frame, and that read waits for "
                       "the GPU to finish what came before it; a driver that waits by spinning counts it as process "
                       "CPU too)")
    write_report(f"pipeline-{machine_tag(info)}", [totals, split, *per_node_tables, *dirty, memory, fill_front], info,
                 args.out)


def spread(w: int, h: int, pass_mode: str, samples: int) -> tuple[float, list[float]]:
    """FillFront alone, many times, from a fresh session: its first run and the rest."""
    s = Session.open(PATCH, size=(w, h), pass_mode=pass_mode, profile=True)
    try:
        times = []
        for i in range(samples + 1):
            s.invalidate("front")
            s.render("color")
            times.append(s.stats.times_ms["front"])
        return times[0], times[1:]
    finally:
        s.close()


if __name__ == "__main__":
    main()
