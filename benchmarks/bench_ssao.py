"""SSAO speed against error on four scenes at two radii: technique x directions x steps x resolution x blur.

    python benchmarks/bench_ssao.py [--size 480x270] [--repeats 5] [--rays 256]
                                    [--highq-sizes 1280x720,1920x1080] [--highq-repeats 10]

The tests' four scenes through FillFront (tests/test_ssao.py): the demo scene, the courtyard
(creases, stairs, overhangs, tori, touching spheres), and two scan-like meshes
(tests/scanned.py): a long-eared animal in a room corner and a vessel with a spout and a ring
handle, the last held out of tuning. Each at radius 0.5 and 1.0. Ground truth is ray-traced
ambient occlusion at every pixel's surface point: the cosine-weighted fraction of --rays
stratified directions not blocked within the radius (Embree via embreex). Each configuration's
SSAO node is timed like every node, and scored on each case separately:

- bias (mean of SSAO - truth) and RMSE on *occluded* pixels (truth < 0.9) and on *open*
  ones (truth >= 0.9): a technique that is right on the open majority and too bright
  in the creases looks fine in an all-pixel RMSE;
- the balanced error sqrt((RMSE_occluded^2 + RMSE_open^2) / 2), which the Pareto fronts
  (nothing else both faster and more accurate, per case) are taken on, against the median
  of the repeats (min and max beside it). The repeats go round all configurations in turn,
  so that a change in the machine's load hits them alike; the scoring render before them
  compiles. Hemisphere runs with FillFront's back faces linked (the patches' wiring), and
  once at its defaults without them (thickness guessed). Each table's notes say whether
  the defaults meet the accuracy goal there.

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
from test_ssao import HELD_OUT, OCCLUDED, SCENES, ao_patch, write_meshes  # noqa: E402  (the tests' scenes)

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, pareto, plot_tradeoff, write_report  # noqa: E402
from mre_graph.gl.context import is_software  # noqa: E402
from mre_graph.session import Session, get_gpu  # noqa: E402

RADII = (0.5, 1.0)
RADIUS = RADII[0]  # the high-quality timing's
GRID = {
    "horizon": {"directions": [2, 4, 8], "steps": [2, 4, 8]},
    "hemisphere": {"directions": [8, 16, 32], "steps": [1, 4, 8, 16]},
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


def open_scene(name: str, size: tuple[int, int], radius: float, back: bool, folder: Path) -> Session:
    return Session.from_text(ao_patch(size=size, extra=f", radius: {radius}", back=back, **SCENES[name]),
                             base_dir=folder, profile=True)


def prepare(name: str, size: tuple[int, int], radius: float, rays: int, folder: Path):
    """Sessions for one scene (with and without FillFront's back faces linked) and the ray-traced
    ground truth at every pixel with geometry."""
    session = open_scene(name, size, radius, True, folder)
    out = session.render(["position", "normal"])
    hit = (out["position"][..., 3] == 1) & (out["normal"][..., 3] > 0)
    points = world_points(session, out["position"])[hit]
    normals = world_normals(session, out["normal"])[hit]
    scene_node = "scene/objects" if "scene/objects" in session.scheduler.states else "scene"
    scene = session.value(f"{scene_node}.scene")[0]
    truth = ambient_occlusion(RayCaster(scene.world_triangles()), points, normals, radius, rays)
    return {True: session, False: open_scene(name, size, radius, False, folder)}, hit, truth


def configure(session: Session, pins: dict) -> None:
    for pin, value in pins.items():
        session.set(f"ssao.{pin}", value)


def configurations():
    """(row key, pins, whether the back faces are linked): the grid with back faces, and the
    hemisphere defaults guessing thickness instead."""
    for technique, grid in GRID.items():
        for directions, steps, resolution, blur in itertools.product(grid["directions"], grid["steps"],
                                                                    ("full", "half"), (True, False)):
            counts = {"directions": directions, "steps": steps} if technique == "horizon" else \
                {"samples": directions, "sample_steps": steps}
            taps = directions * steps * (2 if technique == "horizon" else 1)
            yield ((technique, directions, steps, resolution, blur, taps),
                   dict(technique=technique, resolution=resolution, blur=blur, **counts), True)
    yield ("hemisphere, thickness guessed", 16, 8, "half", True, 128), dict(technique="hemisphere"), False


def accuracy_tables(args, size) -> tuple[list[Table], dict]:
    import tempfile
    w, h = size
    folder = Path(tempfile.mkdtemp(prefix="mre-ssao-"))
    write_meshes(folder)
    cases = [(name, radius) for name in SCENES for radius in RADII]
    prepared = {case: prepare(*case[:1], size, case[1], args.rays, folder) for case in cases}
    configs = list(configurations())
    score = {}
    for case, (sessions, hit, truth) in prepared.items():
        for key, pins, back in configs:
            configure(sessions[back], pins)
            ao = sessions[back].render("ao")
            score[(case, key)] = scores(ao[..., 0][hit].astype(np.float64), truth)
    # timing round-robin over all configurations (other work on the machine then hits all alike)
    times = {(case, key): Samples() for case in cases for key, _, _ in configs}
    for _ in range(args.repeats):
        for case, (sessions, _, _) in prepared.items():
            for key, pins, back in configs:
                configure(sessions[back], pins)
                sessions[back].invalidate("ssao")
                sessions[back].render("ao")
                times[(case, key)].values.append(sessions[back].stats.times_ms["ssao"])
    results = {case: [(key, times[(case, key)].median, score[(case, key)], times[(case, key)])
                      for key, _, _ in configs] for case in cases}
    fronts = {case: pareto([(median, s["balanced"]) for _, median, s, _ in rows]) for case, rows in results.items()}
    on_all = [all(fronts[case][i] for case in cases) for i in range(len(configs))]
    tables = []
    for case, rows in results.items():
        name, radius = case
        sessions, hit, truth = prepared[case]
        held = " (held out of tuning)" if name == HELD_OUT else ""
        table = Table(f"{name} scene{held}, {w}x{h}, radius {radius}: time and error against ray-traced AO "
                      f"({args.rays} rays/pixel), median of {args.repeats} repeats",
                      ["technique", "directions or samples", "steps", "resolution", "blur", "taps", "ms (median)",
                       "ms (min)", "ms (max)", "occluded bias", "occluded RMSE", "open bias", "open RMSE", "balanced",
                       "RMSE", "Pareto"])
        order = sorted(range(len(rows)), key=lambda i: rows[i][1])
        for i in order:
            key, median, s, t = rows[i]
            mark = ("**" if on_all[i] else "*") if fronts[case][i] else ""
            table.add(*key, median, t.min, t.max, s["occ_bias"], s["occ_rmse"], s["open_bias"], s["open_rmse"],
                      s["balanced"], s["rmse"], mark)
        occluded = int((truth < OCCLUDED).sum())
        default = score[(case, ("hemisphere", 16, 8, "half", True, 128))]
        goal = "met" if default["rmse"] <= 0.03 and abs(default["occ_bias"]) < 0.02 else "MISSED"
        table.notes.append(f"defaults (hemisphere 16 x 8, half, blurred, back faces linked): RMSE {default['rmse']:.4f}, "
                           f"occluded bias {default['occ_bias']:+.4f}; goal RMSE <= 0.03 and |bias| < 0.02: {goal}")
        table.notes.append(f"timing: {sessions[True].gpu.timer_kind}; {int(hit.sum())} pixels with geometry, "
                           f"{occluded} occluded (ray-traced AO < {OCCLUDED}); mean ray-traced AO {truth.mean():.3f}")
        table.notes.append("Pareto: * on this case's front of median time against the balanced error, ** on every "
                           "scene's and radius' front")
        tables.append(table)
        for session in sessions.values():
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
    series = {f"{t} ({scene}, r {radius})": [(ms, s["balanced"], "") for key, ms, s, _ in rows if key[0] == t]
              for (scene, radius), rows in results.items() for t in ("horizon", "hemisphere")}
    plot_tradeoff(series, path, "SSAO time (ms, fastest repeat)", "balanced RMSE against ray-traced AO (occluded and open pixels)",
                  "SSAO: speed against error on four scenes at two radii")


if __name__ == "__main__":
    main()
