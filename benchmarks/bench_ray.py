"""Sequences on Ray: speed-up against workers, exact mode's overhead, preroll's error.

    python benchmarks/bench_ray.py [--size 320x180] [--frames 48] [--workers 1,2] [--repeats 2] [--out DIR]

A sequence of patches/mre_orbit.yaml written as PNG frames, on this machine:

- serial: one session rendering and writing the frames in order (what `mre render
  --frames` does, without the process start);
- preroll mode with K = 0 at each worker count: the frames with no state carried across
  chunks (each adapts from its own start), the baseline of a distributed render;
- exact mode at each worker count: both phases (each chunk prepared: its frames' luminance
  targets, the rest held; then only the state-dependent part rendered once the serial
  recurrence reaches it), its overhead against that baseline, and whether the folder is
  byte-identical to the serial one;
- preroll mode with K = --preroll and the most workers;
- for each: the time to start the workers (one process, GL context and session each), the
  render, the speed-up against serial (steady, and counting the start), and the largest
  relative difference of the adapted luminance from serial.

Where the machine has GPUs (Ray detects them), workers share them: with one GPU, 2 workers
ask 0.5 GPU each, so the rows compare several actors on one GPU with one. A local Ray
instance is started once; its start is reported apart. Passes run as compute shaders by
default (``--pass-mode`` chooses).
"""
from __future__ import annotations

import argparse
import logging
import shutil
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent

from mre_graph.benchmark import Table, machine_info, machine_tag, measure, write_report  # noqa: E402
from mre_graph.output.naming import frame_path  # noqa: E402
from mre_graph.output.sequence import SequenceRender, WriteOptions  # noqa: E402
from mre_graph.distributed import Cluster, render_sequence  # noqa: E402
from mre_graph.resources import resource_dir  # noqa: E402
from mre_graph.session import Session  # noqa: E402

PATCH = resource_dir("patches") / "mre_orbit.yaml"
ADAPTED = "engine/tonemap/adapt.output"


def serial(folder: Path, frames: range, size, pass_mode: str) -> None:
    """Render and write in order with `mre render --frames`'s own frame loop (read-back pipeline,
    GPU display encoding, PNG level 1, writer threads), without the process start."""
    with Session.open(PATCH, size=size, pass_mode=pass_mode) as session:
        SequenceRender(session, ["image"], frames, lambda f: {"image": frame_path(folder / "f.png", f, True)},
                       WriteOptions(read="8bit", png_level=1), stateful=True).run()


def adapted_values(frames: range, size, pass_mode: str) -> list[float]:
    """The serial run's adapted luminance, frame by frame (untimed)."""
    values = []
    with Session.open(PATCH, size=size, pass_mode=pass_mode) as session:
        for frame in frames:
            session.render("image", frame)
            values.append(session.value(ADAPTED)[0])
    return values


def folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default=None, help="WxH (default 320x180 on llvmpipe, 1280x720 on a GPU)")
    ap.add_argument("--frames", type=int, default=None, help="frames (default 48 on llvmpipe, 240 on a GPU)")
    ap.add_argument("--workers", default=None, help="worker counts (default 1,2 on llvmpipe, 1,2,4 on a GPU)")
    ap.add_argument("--preroll", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--pass-mode", default="compute")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    try:
        import ray
    except ImportError:
        print("bench_ray: skipped: Ray is not installed (pip install '.[ray]')")
        return

    with Session.open(PATCH, size=(16, 16)) as probe:
        info = machine_info(probe.gpu)
    software = "llvmpipe" in info.get("gl_renderer", "")
    size = tuple(int(v) for v in (args.size or ("320x180" if software else "1280x720")).lower().split("x"))
    frames = range(args.frames or (48 if software else 240))
    counts = [int(v) for v in (args.workers or ("1,2" if software else "1,2,4")).split(",")]
    work = Path(tempfile.mkdtemp(prefix="bench_ray_"))
    try:
        tables = run(ray, work, size, frames, counts, args)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    info["ray"] = ray.__version__
    write_report(f"ray-{machine_tag(info)}", tables, info, args.out)


def run(ray, work: Path, size, frames: range, counts: list[int], args) -> list[Table]:
    ref = work / "serial"
    ref.mkdir()
    serial_s = measure(lambda: serial(ref, frames, size, args.pass_mode), repeats=args.repeats, warmup=1).median / 1e3
    values = adapted_values(frames, size, args.pass_mode)
    t0 = time.perf_counter()
    ray.init(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    init_s = time.perf_counter() - t0
    res = ray.cluster_resources()
    table = Table(f"mre_orbit.yaml, {len(frames)} frames at {size[0]}x{size[1]} to PNG "
                  f"(Ray {ray.__version__}; {res.get('CPU', 0):g} CPUs, {res.get('GPU', 0):g} GPUs)",
                  ["run", "workers", "start s", "render s", "total s", "fps (steady)", "speed-up steady",
                   "speed-up total", "exact's overhead", "identical", "max rel. dL"])
    table.add("serial", 1, 0.0, serial_s, serial_s, len(frames) / serial_s, 1.0, 1.0, "-", "yes", 0.0)
    configs = [("preroll", n, 0) for n in counts] + [("exact", n, None) for n in counts] + \
              [("preroll", max(counts), args.preroll)]
    baseline: dict[int, float] = {}
    try:
        for mode, workers, k in configs:
            row = best_of(ray, work, size, frames, mode, workers, k or 0, args)
            steady = row["render_s"]
            if k == 0:
                baseline[workers] = steady
            overhead = f"{steady / baseline[workers] - 1:+.1%}" if mode == "exact" and workers in baseline else "-"
            identical = folder_bytes(row["folder"]) == folder_bytes(ref)
            dl = max(abs(row["states"][f][ADAPTED][0] - values[i]) / values[i] for i, f in enumerate(frames))
            label = f"ray preroll K={k}" + (" (no state carried)" if k == 0 else "") if mode == "preroll" \
                else "ray exact"
            table.add(label, workers, row["start_s"], steady, row["total_s"], len(frames) / steady,
                      serial_s / steady, serial_s / row["total_s"], overhead, "yes" if identical else "no", dl)
    finally:
        ray.shutdown()
    table.notes += [f"local Ray instance started in {init_s:.1f} s (not in the rows); times are the best of "
                    f"{args.repeats} runs (serial: the median)",
                    "steady = the render once the workers are up (exact mode: both phases); total includes "
                    "starting the workers (a process, GL context and session each)",
                    "exact's overhead: exact mode's steady time against preroll K=0 with as many workers, the "
                    "same frames with no state carried across chunks (each chunk adapts from its own start)",
                    "max rel. dL: the largest relative difference of the adapted luminance from the serial run",
                    f"pass mode {args.pass_mode}"]
    return [table]


def best_of(ray, work: Path, size, frames: range, mode: str, workers: int, preroll: int, args) -> dict:
    best = None
    for i in range(args.repeats):
        folder = work / f"{mode}-{workers}-{preroll}-{i}"
        folder.mkdir()
        report = render_sequence(PATCH, frames, folder / "f.png", size=size, pass_mode=args.pass_mode, mode=mode,
                                 preroll=preroll, cluster=Cluster(workers=workers))
        row = {"folder": folder, "states": report.states, **report.timings}
        if best is None or row["total_s"] < best["total_s"]:
            best = row
    return best


if __name__ == "__main__":
    main()
