"""Full-screen passes as compute vs fragment shaders: time and agreement, per device.

    python benchmarks/bench_pass_mode.py [--repeats 20]

Decides what `--pass-mode auto` should pick: on llvmpipe the fragment path,
on NVIDIA data-centre GPUs the compute path (see DESIGN.md).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mre_graph.benchmark import Table, machine_info, machine_tag, measure_gpu, write_report
from mre_graph.context import EvalContext
from mre_graph.gl.context import choose_pass_mode
from mre_graph.gl.gpu import GPU

HERE = Path(__file__).parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--sizes", default="512x512,1920x1080,3840x2160")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    gpu = GPU()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    modes = ["fragment", "compute"] if gpu.version_code >= 430 else ["fragment"]
    table = Table(f"Full-screen pass, rgba16f in/out, timing: {gpu.timer_kind}, median of {args.repeats}",
                  ["size", "taps", "fragment ms", "compute ms", "compute / fragment", "max |diff|"])
    rng = np.random.default_rng(0)
    contexts = {mode: EvalContext.standalone(gpu, mode, shader_path=[HERE / "shaders"]) for mode in modes}
    for w, h in sizes:
        src = contexts["fragment"].upload(rng.random((h, w, 4), np.float32), "rgba16f")
        for taps in (1, 16):
            times, images = {}, {}
            for mode, ctx in contexts.items():
                out = ctx.texture((w, h), "rgba16f")

                def run(ctx=ctx, out=out):
                    ctx.run_pass("gather16.glsl", out, inputs={"src": src}, defines={"TAPS": taps})
                samples = measure_gpu(gpu, run, repeats=args.repeats, warmup=3)
                times[mode] = samples.median
                images[mode] = out.read()
                out.release()
            diff = float(np.abs(images["fragment"] - images["compute"]).max()) if len(images) == 2 else float("nan")
            ratio = times.get("compute", float("nan")) / times["fragment"]
            table.add(f"{w}x{h}", taps, times["fragment"], times.get("compute", float("nan")), ratio, diff)
        src.release()
    info = machine_info(gpu)
    table.notes.append(f"auto picks '{choose_pass_mode(gpu.renderer, gpu.version_code)}' on this device "
                       f"({gpu.renderer})")
    write_report(f"pass-mode-{machine_tag(info)}", [table], info, args.out)


if __name__ == "__main__":
    main()
