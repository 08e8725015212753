"""Luminance + Adaptation: the GPU-resident path against the seed's Pipet read-back path.

    python benchmarks/bench_luminance.py [--sizes 640x360,1920x1080,3840x2160] [--repeats 20] [--out DIR]

The input is an HDR image re-exposed every frame (an Exposure node, so that GPU work is
queued in front of the luminance nodes, as a render would queue it). Per path:

- GPU time of each node (timer queries on GPUs, wall clock after glFinish on llvmpipe),
  median over --repeats frames: Luminance (the reduction chain to 1x1) and Adaptation
  (one 1x1 pass) on the GPU path; Luminance, Pipet (a gather and a read-back), Split and
  Adaptation (float maths) on the Pipet path; also Luminance in `percentile` mode.
- CPU time of the frame without profiling: how long the scheduler takes to return. On a
  GPU the GPU-resident path only submits; the Pipet read-back waits for everything queued
  before it (the stall), reported separately as the Pipet node's CPU time. (On llvmpipe
  the driver renders during the calls, so there both frames include the rendering.)
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report  # noqa: E402
from mre_graph.imageio import write_exr  # noqa: E402
from mre_graph.session import Session  # noqa: E402

HEAD = """\
mre: 1
settings: {{size: [{w}, {h}], fps: 60}}
nodes:
  img: {{type: LoadImage, path: hdr.exr, format: rgba16f}}
  expose: {{type: Exposure, stops: 0.5}}
  average: {{type: Luminance, mode: {mode}}}
  adapt: {{type: Adaptation}}
  last: {{type: FrameDelay, initial: -1}}
"""
GPU_PATH = HEAD + """\
links: [img.output -> expose.input, expose.output -> average.input, average.output -> adapt.target,
        adapt.output -> last.input, last.output -> adapt.previous]
outputs: {{lum: adapt.output}}
"""
PIPET_PATH = HEAD + """\
  pipet: {{type: Pipet}}
  split: {{type: Split}}
links: [img.output -> expose.input, expose.output -> average.input, average.output -> pipet.input,
        pipet.color -> split.input, split.x -> adapt.target, adapt.output -> last.input, last.output -> adapt.previous]
outputs: {{lum: adapt.output}}
"""
PATHS = {"GPU-resident": (GPU_PATH, ["average", "adapt"]),
         "Pipet read-back": (PIPET_PATH, ["average", "pipet", "split", "adapt"])}


def frames(session: Session, repeats: int, nodes: list[str]) -> tuple[dict[str, Samples], Samples]:
    """Per-node times and the frame's CPU time over ``repeats`` frames (after two warm-up frames)."""
    per_node = {n: Samples() for n in nodes}
    frame_cpu = Samples()
    for i in range(repeats + 2):
        session.invalidate(["expose", *nodes])
        session.gpu.finish()
        t0 = time.perf_counter()
        session.scheduler.evaluate(("lum",), frame=i)
        elapsed = (time.perf_counter() - t0) * 1e3
        session.scheduler.finish_frame()
        session.gpu.finish()
        if i >= 2:
            frame_cpu.values.append(elapsed)
            for n in nodes:
                per_node[n].values.append(session.stats.times_ms[n])
    return per_node, frame_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="640x360,1920x1080,3840x2160")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    gpu_table = Table(f"GPU time per node (median of {args.repeats} frames)",
                      ["size", "path", "node", "median ms", "min ms", "max ms"])
    cpu_table = Table(f"CPU time without profiling (median of {args.repeats} frames)",
                      ["size", "path", "frame ms", "of it the Pipet node (read-back stall) ms"])
    gpu = None
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in sizes:
            image = np.random.default_rng(0).lognormal(-1.0, 2.0, (h, w, 4)).astype(np.float32)
            write_exr(Path(tmp) / "hdr.exr", image, half=True)
            runs = [(name, patch, nodes, "log_average") for name, (patch, nodes) in PATHS.items()]
            runs.append(("GPU-resident, percentile mode (reads back)", GPU_PATH, ["average", "adapt"], "percentile"))
            for name, patch, nodes, mode in runs:
                text = patch.format(w=w, h=h, mode=mode)
                for profile in (True, False):
                    session = Session.from_text(text, base_dir=Path(tmp), profile=profile)
                    gpu = session.gpu
                    per_node, frame_cpu = frames(session, args.repeats, nodes)
                    session.close()
                    if profile:
                        for n in nodes:
                            s = per_node[n]
                            gpu_table.add(f"{w}x{h}", name, n, s.median, s.min, s.max)
                        total = sum(per_node[n].median for n in nodes)
                        gpu_table.add(f"{w}x{h}", name, "total", total, float("nan"), float("nan"))
                    else:
                        stall = per_node["pipet"].median if "pipet" in per_node else float("nan")
                        cpu_table.add(f"{w}x{h}", name, frame_cpu.median, stall)
    info = machine_info(gpu)
    gpu_table.notes.append(f"timing: {gpu.timer_kind}; the Exposure node in front is not counted")
    gpu_table.notes.append("goal on an H100 at 1920x1080: Luminance + Adaptation <= 0.05 ms on the GPU-resident path")
    cpu_table.notes.append("frame: the scheduler's evaluate() call. On a GPU it returns once the GPU-resident path "
                           "is submitted, while the Pipet read-back waits for the GPU to finish what was queued; "
                           "on llvmpipe the driver renders while the calls are made, so both paths pay the "
                           "rendering in the frame and the stall is only the read-back itself")
    write_report(f"luminance-{machine_tag(info)}", [gpu_table, cpu_table], info, args.out)


if __name__ == "__main__":
    sys.exit(main())
