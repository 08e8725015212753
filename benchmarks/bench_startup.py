"""Start-up cost: `mre render` wall time of a minimal patch, and where it goes.

    python benchmarks/bench_startup.py [--repeats 7]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from mre_graph.benchmark import Table, machine_info, machine_tag, measure, write_report

MINIMAL = """\
mre: 1
settings: {size: [64, 64]}
nodes:
  p: {type: Pattern}
  e: {type: Exposure, stops: 1}
links: [p.output -> e.input]
outputs: {image: e.output}
"""

STEPS = r"""
import time, sys
t0 = time.perf_counter()
import mre_graph.session as s
t1 = time.perf_counter()
gpu = s.get_gpu()
t2 = time.perf_counter()
session = s.Session.open(sys.argv[1])
t3 = time.perf_counter()
session.render()
gpu.finish()
t4 = time.perf_counter()
print((t1 - t0) * 1e3, (t2 - t1) * 1e3, (t3 - t2) * 1e3, (t4 - t3) * 1e3)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    mre = Path(sys.executable).parent / "mre"
    command = [str(mre)] if mre.exists() else [sys.executable, "-m", "mre_graph.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        patch = Path(tmp) / "minimal.yaml"
        patch.write_text(MINIMAL)
        out = Path(tmp) / "out.png"
        wall = measure(lambda: subprocess.run(command + ["render", str(patch), "-o", str(out)], check=True),
                       repeats=args.repeats, warmup=1)
        steps = [[], [], [], []]
        for _ in range(args.repeats):
            text = subprocess.run([sys.executable, "-c", STEPS, str(patch)], check=True, capture_output=True,
                                  text=True).stdout
            for i, v in enumerate(text.split()):
                steps[i].append(float(v))
    table = Table(f"`mre render` of a minimal 64x64 patch, median of {args.repeats} runs",
                  ["what", "median ms", "min ms", "max ms"])
    table.add("`mre render` wall time (process start to exit)", wall.median, wall.min, wall.max)
    from statistics import median
    for name, values in zip(["import mre_graph.session", "create GL context", "load + validate patch",
                             "first render (compile + draw + readback)"], steps):
        table.add(name, median(values), min(values), max(values))
    from mre_graph.session import get_gpu
    info = machine_info(get_gpu())
    write_report(f"startup-{machine_tag(info)}", [table], info, args.out)


if __name__ == "__main__":
    main()
