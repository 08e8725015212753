"""SSAO speed against error on two scenes: technique x directions x steps x resolution x blur.

    python benchmarks/bench_ssao.py [--size 480x270] [--repeats 5] [--rays 512]
                                    [--highq-sizes 1280x720,1920x1080] [--highq-repeats 10]

Two scenes through FillFront (the demo scene and the tests' courtyard: creases, stairs,
overhangs, tori, touching spheres). Ground truth is ray-traced ambient occlusion at every
pixel's surface point: the cosine-weighted fraction of --rays directions not blocked
within the same radius (Embree via embreex). Each configuration's SSAO node is timed
like every node (median), and scored on each scene separately:

- bias (mean of SSAO - truth) and RMSE on *occluded* pixels (truth < 0.9) and on *open*
  ones (truth >= 0.9): a technique that is right on the open majority and too bright
  in the creases looks fine in an all-pixel RMSE;
- the balanced error sqrt((RMSE_occluded^2 + RMSE_open^2) / 2), which the Pareto fronts
  (nothing else both faster and more accurate, per scene) are taken on, against the
  fastest of the repeats (the least disturbed one where other work shares the machine; the
  median is shown too). The repeats go round all configurations in turn, so that a change
  in the machine's load hits them alike; the scoring render before them compiles. The defaults are a configuration on the front of both scenes.

High-quality timing (--highq-sizes): horizon with 16 slices x 32 steps at full resolution,
timed at each size in turn (sizes alternate within every repeat, so clock changes hit
both alike), with the technique passes' threads deinterleaved (the default) and
interleaved (the old layout). On an H100 the old layout was measured slower at 1280x720
(12-17 ms) than at 1920x1080 (8 ms). Hypothesis: with the per-pixel 4x4 interleave, the
32 threads of a warp march along up to 16 different directions with 16 different step
offsets, so each fetch instruction scatters over as many cache lines, up to the radius
apart; whether those lines collide in the texture cache depends on the image's row pitch
(1280 x 16 bytes of RGBA32F = 20 KiB, a multiple of 4 KiB, so vertically separated
fetches map to the same sets; 1920 x 16 bytes = 30 KiB does so only every other row).
The radius in pixels does scale with the height, but that makes 1080p's taps spread
wider, so it cannot explain 720p being slower. Deinterleaving (each 4x4 phase a block of
the raw texture: neighbouring threads take the same directions and offsets, 4 pixels
apart) makes a warp's fetches one compact footprint whatever the pitch. The table shows
both layouts at both sizes so the hypothesis can be confirmed on the GPU; it is skipped
on software renderers unless sizes are given (llvmpipe has no such caches).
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
from test_ssao import OCCLUDED, SCENES, ao_patch  # noqa: E402  (the scenes the tests check)

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, pareto, plot_tradeoff, write_report  # noqa: E402
from mre_graph.gl.context import is_software  # noqa: E402
from mre_graph.session import Session, get_gpu  # noqa: E402

RADIUS = 0.5
GRID = {
    "horizon": {"directions": [2, 4, 8], "steps": [2, 4, 8]},
    "hemisphere": {"directions": [8, 16, 32], "steps": [1, 2, 4]},
}


def scores(ao: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Bias and RMSE on occluded and open pixels, the balanced error, and the all-pixel RMSE."""
    err = ao - truth
    occ = truth < OCCLUDED
    out = {"occ_bias": float(err[occ].mean()), "occ_rmse": float(np.sqrt(np.mean(err[occ] ** 2))),
           "open_bias": float(err[~occ].mean()), "open_rmse": float(np.sqrt(np.mean(err[~occ] ** 2))),
           "rmse": float(np.sqrt(np.mean(err ** 2)))}
    out["balanced"] = float(np.sqrt((out["occ_rmse"] ** 2 + out["open_rmse"] ** 2) / 2))
    return out


def prepare(name: str, size: tuple[int, int], rays: int):
    """A session for one scene and its ray-traced ground truth at every pixel with geometry."""
    session = Session.from_text(ao_patch(size=size, extra=f", radius: {RADIUS}", **SCENES[name]), base_dir=HERE,
                                profile=True)
    out = session.render(["position", "normal"])
    hit = (out["position"][..., 3] == 1) & (out["normal"][..., 3] > 0)
    points = world_points(session, out["position"])[hit]
    normals = world_normals(session, out["normal"])[hit]
    scene_node = "scene/objects" if "scene/objects" in session.scheduler.states else "scene"
    scene = session.value(f"{scene_node}.scene")[0]
    truth = ambient_occlusion(RayCaster(scene.world_triangles()), points, normals, RADIUS, rays)
    return session, hit, truth


def configure(session: Session, pins: dict) -> None:
    for pin, value in pins.items():
        session.set(f"ssao.{pin}", value)


def configurations():
    for technique, grid in GRID.items():
        for directions, steps, resolution, blur in itertools.product(grid["directions"], grid["steps"],
                                                                    ("full", "half"), (True, False)):
            counts = {"directions": directions, "steps": steps} if technique == "horizon" else \
                {"samples": directions, "sample_steps": steps}
            taps = directions * steps * (2 if technique == "horizon" else 1)
            yield (technique, directions, steps, resolution, blur, taps), dict(technique=technique, resolution=resolution,
                                                                               blur=blur, **counts)


def accuracy_tables(args, size) -> tuple[list[Table], dict]:
    w, h = size
    prepared = {name: prepare(name, size, args.rays) for name in SCENES}
    configs = list(configurations())
    score = {}
    for name, (session, hit, truth) in prepared.items():
        for key, pins in configs:
            configure(session, pins)
            ao = session.render("ao")
            score[(name, key)] = scores(ao[..., 0][hit].astype(np.float64), truth)
    # timing round-robin over all configurations (other work on the machine then hits all alike)
    times = {(name, key): Samples() for name in SCENES for key, _ in configs}
    for _ in range(args.repeats):
        for name, (session, _, _) in prepared.items():
            for key, pins in configs:
                configure(session, pins)
                session.invalidate("ssao")
                session.render("ao")
                times[(name, key)].values.append(session.stats.times_ms["ssao"])
    results = {name: [(key, times[(name, key)].min, score[(name, key)], times[(name, key)].median)
                      for key, _ in configs] for name in SCENES}
    fronts = {name: pareto([(median, s["balanced"]) for _, _, s, median in rows]) for name, rows in results.items()}
    on_both = [all(fronts[name][i] for name in SCENES) for i in range(len(results["demo"]))]
    tables = []
    for name, rows in results.items():
        session, hit, truth = prepared[name]
        table = Table(f"{name} scene, {w}x{h}: time and error against ray-traced AO ({args.rays} rays/pixel, radius "
                      f"{RADIUS}), {args.repeats} repeats",
                      ["technique", "directions or samples", "steps", "resolution", "blur", "taps", "ms (min)",
                       "ms (median)", "occluded bias", "occluded RMSE", "open bias", "open RMSE", "balanced", "RMSE",
                       "Pareto"])
        order = sorted(range(len(rows)), key=lambda i: rows[i][1])
        for i in order:
            key, ms, s, median = rows[i]
            mark = ("**" if on_both[i] else "*") if fronts[name][i] else ""
            table.add(*key, ms, median, s["occ_bias"], s["occ_rmse"], s["open_bias"], s["open_rmse"], s["balanced"],
                      s["rmse"], mark)
        occluded = int((truth < OCCLUDED).sum())
        table.notes.append(f"timing: {session.gpu.timer_kind}; {int(hit.sum())} pixels with geometry, {occluded} "
                           f"occluded (ray-traced AO < {OCCLUDED}); mean ray-traced AO {truth.mean():.3f}")
        table.notes.append("Pareto: * on this scene's front of time against the balanced error, ** on both scenes'")
        tables.append(table)
        session.close()
    return tables, results


def highq_table(args, sizes: list[tuple[int, int]]) -> Table:
    from mre_graph.nodes.ssao import SSAO

    pins = dict(technique="horizon", directions=16, steps=32, resolution="full", blur=True)
    sessions = {}
    for size in sizes:
        session = Session.from_text(ao_patch(size=size, extra=f", radius: {RADIUS}"), base_dir=HERE, profile=True)
        configure(session, pins)
        sessions[size] = session
    layouts = ("deinterleaved", "interleaved")
    times = {(layout, size): Samples() for layout in layouts for size in sizes}
    default = SSAO.thread_layout
    try:
        for i in range(args.highq_repeats + 1):
            for layout in layouts:
                SSAO.thread_layout = layout
                for size, session in sessions.items():
                    session.invalidate("ssao")
                    session.render("ao")
                    if i:
                        times[(layout, size)].values.append(session.stats.times_ms["ssao"])
    finally:
        SSAO.thread_layout = default
    table = Table("horizon 16 slices x 32 steps, full resolution, blurred (demo scene): thread layout x size, "
                  f"median of {args.highq_repeats} (sizes alternate within each repeat)",
                  ["thread layout", "size", "ms (median)", "ms (min)", "ms (max)", "ns per pixel"])
    for (layout, size), t in times.items():
        table.add(layout, f"{size[0]}x{size[1]}", t.median, t.min, t.max, t.median * 1e6 / (size[0] * size[1]))
    table.notes.append("interleaved: one thread per AO pixel in image order (the layout before this change); "
                       "deinterleaved: each 4x4 interleave phase is one block of the raw texture (the default); "
                       "both give identical AO")
    for session in sessions.values():
        session.close()
    return table


def parse_sizes(text: str) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in s.split("x")) for s in text.split(",") if s]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="480x270")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rays", type=int, default=512)
    ap.add_argument("--highq-sizes", default=None,
                    help="sizes for the 16x32 timing (default 1280x720,1920x1080 on GPUs, none on llvmpipe)")
    ap.add_argument("--highq-repeats", type=int, default=10)
    ap.add_argument("--skip-accuracy", action="store_true", help="only the high-quality timing")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    size = parse_sizes(args.size)[0]
    tables, results = ([], {}) if args.skip_accuracy else accuracy_tables(args, size)
    info = machine_info(get_gpu())
    sizes = args.highq_sizes
    if sizes is None:
        sizes = "" if is_software(info.get("gl_renderer", "")) else "1280x720,1920x1080"
    if sizes:
        tables.append(highq_table(args, parse_sizes(sizes)))
    name = f"ssao-{machine_tag(info)}"
    write_report(name, tables, info, args.out)
    if results:
        plot(results, Path(args.out) / f"{name}.png")


def plot(results, path: Path) -> None:
    series = {f"{t} ({scene})": [(ms, s["balanced"], "") for key, ms, s, _ in rows if key[0] == t]
              for scene, rows in results.items() for t in ("horizon", "hemisphere")}
    plot_tradeoff(series, path, "SSAO time (ms, fastest repeat)", "balanced RMSE against ray-traced AO (occluded and open pixels)",
                  "SSAO: speed against error on two scenes")


if __name__ == "__main__":
    main()
