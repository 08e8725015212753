"""SSAO speed against error: technique x directions x steps x resolution x blur.

    python benchmarks/bench_ssao.py [--size 480x270] [--repeats 5] [--rays 512]

The demo scene through FillFront; ground truth is ray-traced ambient occlusion at
every pixel's surface point: the cosine-weighted fraction of --rays directions not
blocked within the same radius (Embree via embreex). Each configuration's SSAO node
is timed like every node (median), and its RMSE against the ground truth is taken
over all pixels with geometry. Rows on the Pareto front (nothing else both faster
and more accurate) are marked; the defaults are chosen from it.
"""
from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "tests"))

from raycast import RayCaster, ambient_occlusion, world_normals, world_points  # noqa: E402
from test_ssao import ao_patch  # noqa: E402  (the scene the tests check)

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, plot_tradeoff, write_report  # noqa: E402
from mre_graph.session import Session  # noqa: E402

RADIUS = 0.5
GRID = {
    "horizon": {"directions": [2, 4, 8], "steps": [2, 4, 8]},
    "hemisphere": {"directions": [8, 16, 32], "steps": [1, 2, 4]},
}


def pareto(rows: list[tuple[float, float]]) -> list[bool]:
    return [not any(t2 <= t and e2 <= e and (t2, e2) != (t, e) for t2, e2 in rows) for t, e in rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="480x270")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rays", type=int, default=512)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    session = Session.from_text(ao_patch(size=(w, h), extra=f", radius: {RADIUS}"), base_dir=HERE, profile=True)
    out = session.render(["position", "normal"])
    hit = (out["position"][..., 3] == 1) & (out["normal"][..., 3] > 0)
    points = world_points(session, out["position"])[hit]
    normals = world_normals(session, out["normal"])[hit]
    scene = session.value("scene/objects.scene")[0]
    truth = ambient_occlusion(RayCaster(scene.world_triangles()), points, normals, RADIUS, args.rays)
    results = []
    for technique, grid in GRID.items():
        for directions, steps, resolution, blur in itertools.product(grid["directions"], grid["steps"],
                                                                    ("full", "half"), (True, False)):
            counts = (("directions", directions), ("steps", steps)) if technique == "horizon" else \
                (("samples", directions), ("sample_steps", steps))
            for pin, value in (("technique", technique), *counts, ("resolution", resolution), ("blur", blur)):
                session.set(f"ssao.{pin}", value)
            times = Samples()
            for i in range(args.repeats + 1):
                session.invalidate("ssao")
                ao = session.render("ao")
                if i:
                    times.values.append(session.stats.times_ms["ssao"])
            err = float(np.sqrt(np.mean((ao[..., 0][hit].astype(np.float64) - truth) ** 2)))
            taps = directions * steps * (2 if technique == "horizon" else 1)
            results.append((technique, directions, steps, resolution, blur, taps, times.median, err))
    front = pareto([(r[6], r[7]) for r in results])
    table = Table(f"SSAO at {w}x{h}: time and RMSE against ray-traced AO ({args.rays} rays/pixel, radius "
                  f"{RADIUS}), median of {args.repeats}",
                  ["technique", "directions or samples", "steps", "resolution", "blur", "taps", "ms", "RMSE",
                   "Pareto"])
    for r, on_front in sorted(zip(results, front), key=lambda x: x[0][6]):
        table.add(*r, "*" if on_front else "")
    info = machine_info(session.gpu)
    table.notes.append(f"timing: {session.gpu.timer_kind}; {int(hit.sum())} pixels with geometry; "
                       f"mean ray-traced AO {truth.mean():.3f}")
    name = f"ssao-{machine_tag(info)}"
    write_report(name, [table], info, args.out)
    plot(results, front, Path(args.out) / f"{name}.png")


def plot(results, front, path: Path) -> None:
    series = {t: [(r[6], r[7], "") for r in results if r[0] == t] for t in ("horizon", "hemisphere")}
    plot_tradeoff(series, path, "SSAO time (ms)", "RMSE against ray-traced AO", "SSAO: speed against error",
                  front=[(r[6], r[7]) for r, on in zip(results, front) if on])


if __name__ == "__main__":
    main()
