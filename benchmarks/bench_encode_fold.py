"""A node's last pass folded into the 8-bit encode, against the pass run on its own.

    python benchmarks/bench_encode_fold.py [--sizes 512x512,1920x1080] [--repeats 10] [--out DIR]

Frames read back as 8-bit PNG pixels (FramePipeline, depth 1, so each frame's time includes
its read-back), with ``fold`` on and off in one run, side by side:

- **ToneMap -> FXAA**: an HDR image re-exposed every frame (the ToneMap's ev changes), so that
  ToneMap and FXAA run each frame; folded, FXAA's pass runs inside the encode.
- **the default patch** (`patches/mre_orbit.yaml`, the camera moving): the whole frame, where
  the fold saves one pass among ~30.

Times are wall clock per frame (submit to pixels), median with min and max. Folding applies
where passes run as compute shaders (the pass mode data-centre GPUs pick), so both sides of the
comparison run compute passes; beside them, the same frames with fragment passes (what llvmpipe
picks, where the engine does not fold).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent

from mre_graph.benchmark import Table, machine_info, machine_tag, measure, write_report  # noqa: E402
from mre_graph.frames import FramePipeline  # noqa: E402
from mre_graph.imageio import write_exr  # noqa: E402
from mre_graph.resources import resource_dir  # noqa: E402
from mre_graph.session import Session  # noqa: E402

POST = """\
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  img: {{type: LoadImage, path: hdr.exr, format: rgba16f}}
  tone: {{type: ToneMap}}
  aa: {{type: FXAA}}
links: [img.output -> tone.input, tone.output -> aa.input]
outputs: {{image: aa.output}}
"""


def frame_ms(session: Session, fold: bool, change, repeats: int):
    """Per-frame wall times of 8-bit frames, each changing something first."""
    step = [0]
    with FramePipeline(session, ["image"], read="8bit", depth=1, fold=fold) as pipeline:
        def one() -> None:
            step[0] += 1
            change(step[0])
            pipeline.submit(step[0])
        return measure(one, repeats=repeats, warmup=3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="512x512,1920x1080")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    table = Table(f"8-bit frames, last pass folded into the encode or not (median of {args.repeats})",
                  ["case", "size", "folded ms", "min", "max", "on its own ms", "min", "max", "folded / on its own",
                   "fragment passes ms"])
    gpu = None
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in sizes:
            image = np.random.default_rng(0).lognormal(-1.0, 1.5, (h, w, 4)).astype(np.float32)
            write_exr(Path(tmp) / "hdr.exr", image, half=True)
            cases = [("ToneMap -> FXAA", lambda mode: Session.from_text(POST.format(w=w, h=h), base_dir=Path(tmp),
                                                                        pass_mode=mode),
                      lambda s, k: s.set("tone.ev", 0.01 * (k % 50))),
                     ("mre_orbit.yaml, camera moving",
                      lambda mode: Session.open(resource_dir("patches") / "mre_orbit.yaml", size=(w, h),
                                                pass_mode=mode),
                      lambda s, k: None)]
            for name, opening, change in cases:
                results = {}
                for mode, fold in (("compute", True), ("compute", False), ("fragment", False)):
                    session = opening(mode)
                    gpu = session.gpu
                    results[mode, fold] = frame_ms(session, fold, lambda k, s=session: change(s, k), args.repeats)
                    session.close()
                a, b, c = results["compute", True], results["compute", False], results["fragment", False]
                table.add(name, f"{w}x{h}", a.median, a.min, a.max, b.median, b.min, b.max, a.median / b.median,
                          c.median)
                print(f"{name} {w}x{h}: {a.median:.2f} / {b.median:.2f} ms (fragment {c.median:.2f})", flush=True)
    table.notes.append("folded: FXAA's pass runs inside the 8-bit encode (one pass and one full-size half-float "
                       "texture write and read less); on its own: the pass writes its texture and the encode reads it; "
                       "both with compute passes, where the engine folds")
    table.notes.append("fragment passes: the same frames with fragment passes, on their own (the engine does not "
                       "fold them: that would move the pass into a compute shader)")
    table.notes.append("mre_orbit.yaml: the orbit moves the camera with time, so every node re-runs each frame")
    info = machine_info(gpu)
    write_report(f"encode-fold-{machine_tag(info)}", [table], info, args.out)


if __name__ == "__main__":
    sys.exit(main())
