"""VSM speed against error: shadow map size x blur radius x format; point lights; far from the origin.

    python benchmarks/bench_vsm.py [--sizes 256,512,1024,2048,4096] [--radii 0,1,2,4,8] [--repeats 3]
                                   [--face-sizes 256,512,1024]

One scene (ground, box, floating sphere, thin pole, under a sun), one camera at
480x360. Ground truth: a shadow ray from every pixel's surface point (Embree via
embreex when installed, else NumPy). For each configuration: the time of the
shadow render and of the blur (medians, timed like every node), and the error of
FillFront's Constant_MRT_VSM visibility: the fraction of pixels on the wrong side
of 0.5 outside a 3-pixel band around shadow edges, and the mean absolute error
over all pixels (soft edges count against it). A plot is written if matplotlib
is installed.

Point lights (second table): the tests' stairs-and-boxes scene with the light inside
its bounds, every pixel compared (no frustum to hide behind): one 90-degree frustum
(``projection: frustum``, points outside it count as lit) against the cube map
(``projection: auto`` picks it there), per face size; and a slab close to a light above
a floor (the case a near plane at half the distance to the bounds clipped). Third table:
the first scene (sun) and the stairs (point light) moved to 1e4 and 1e5 from the origin
with camera and light: the wrong fraction should stay that of the origin.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "tests"))

from raycast import RayCaster, world_normals, world_points  # noqa: E402
from test_vsm import (OBJECTS, SLAB_SCENE, STAIRS_CAMERA, STAIRS_LIGHT, STAIRS_SCENE, SUN, _moved,  # noqa: E402
                      ground_truth, point_patch, shadow_patch)  # (the scenes the tests check)

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, plot_tradeoff, write_report  # noqa: E402
from mre_graph.session import Session  # noqa: E402

def band(truth: np.ndarray, hit: np.ndarray, r: int = 3) -> np.ndarray:
    lit = np.where(hit, truth, 0.5)
    padded = np.pad(lit, r, mode="edge")
    lo, hi = lit.copy(), lit.copy()
    h, w = lit.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            window = padded[r + dy:r + dy + h, r + dx:r + dx + w]
            lo, hi = np.minimum(lo, window), np.maximum(hi, window)
    return lo != hi


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="256,512,1024,2048,4096")
    ap.add_argument("--radii", default="0,1,2,4,8")
    ap.add_argument("--formats", default="rg32f,rg16f")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--face-sizes", default="256,512,1024")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    session = Session.from_text(shadow_patch(image=(480, 360)), base_dir=HERE, profile=True)
    out = session.render(["position", "normal"])
    hit = out["position"][..., 3] == 1
    points = world_points(session, out["position"])[hit]
    normals = world_normals(session, out["normal"])[hit]
    scene = session.value("scene.scene")[0]
    direction = np.array(SUN) / np.linalg.norm(SUN)
    occluded = RayCaster(scene.world_triangles()).occluded(points + normals * 2e-3, -direction * np.ones_like(points))
    truth = np.full(hit.shape, np.nan)
    truth[hit] = np.where(occluded, 0.0, 1.0)
    outside = hit & ~band(truth, hit)
    table = Table(f"VSM: time and error against ray-cast shadows, 480x360 view, median of {args.repeats}",
                  ["map size", "blur radius", "format", "shadow ms", "blur ms", "total ms",
                   "wrong % (outside 3 px band)", "mean abs error"])
    rows = []
    for fmt in args.formats.split(","):
        for size in (int(v) for v in args.sizes.split(",")):
            for radius in (float(v) for v in args.radii.split(",")):
                session.set("shadowmap.size", size)
                session.set("shadowmap.format", fmt)
                session.set("blur.radius", radius)
                shadow_t, blur_t = Samples(), Samples()
                for i in range(args.repeats + 1):
                    session.invalidate("shadowmap")
                    color = session.render("color")
                    if i:  # the first run compiles and allocates
                        shadow_t.values.append(session.stats.times_ms["shadowmap"])
                        blur_t.values.append(session.stats.times_ms["blur"])
                vis = color[..., 0].astype(np.float64)
                wrong = float(np.mean((vis[outside] > 0.5) != (truth[outside] > 0.5))) * 100
                mae = float(np.mean(np.abs(vis[hit] - truth[hit])))
                total = shadow_t.median + blur_t.median
                table.add(size, radius, fmt, shadow_t.median, blur_t.median, total, wrong, mae)
                rows.append((size, radius, fmt, total, wrong, mae))
    info = machine_info(session.gpu)
    table.notes.append(f"timing: {session.gpu.timer_kind}; ground truth: {int(hit.sum())} pixels, "
                       f"{int((truth == 0).sum())} in shadow")
    session.close()
    tables = [table, point_light_table(args), far_table(args)]
    name = f"vsm-{machine_tag(info)}"
    write_report(name, tables, info, args.out)
    plot(rows, Path(args.out) / f"{name}.png")


def errors(session: Session, origin=(0.0, 0.0, 0.0), **light) -> tuple[float, float, int]:
    """(wrong % outside a 3 px band, mean abs error, pixels in shadow) of a session's colour."""
    out = session.render(["color", "position", "normal"])
    hit, truth = ground_truth(session, out, origin=origin, **light)
    outside = hit & ~band(truth, hit)
    vis = out["color"][..., 0].astype(np.float64)
    wrong = float(np.mean((vis[outside] > 0.5) != (truth[outside] > 0.5))) * 100
    return wrong, float(np.mean(np.abs(vis[hit] - truth[hit]))), int((truth == 0).sum())


def timed(session: Session, repeats: int) -> float:
    t = Samples()
    for i in range(repeats + 1):
        session.invalidate("shadowmap")
        session.render("color")
        if i:
            t.values.append(session.stats.times_ms["shadowmap"] + session.stats.times_ms["blur"])
    return t.median


def point_light_table(args) -> Table:
    table = Table(f"Point lights: time and error against ray-cast shadows, 480x360 view, every pixel, median of "
                  f"{args.repeats}", ["scene", "projection", "map size (cube: per face)", "kind", "near", "far",
                                      "shadow + blur ms", "wrong % (outside 3 px band)", "mean abs error"])
    cases = [("stairs, light inside", STAIRS_SCENE, STAIRS_LIGHT, STAIRS_CAMERA),
             ("slab near the light", SLAB_SCENE, np.array([0.5, 4.0, 0.5]), "position: [0, 9, 7], target: [0, 0, 0], fov: 60")]
    for label, objects, pos, camera in cases:
        for projection in ("frustum", "cube"):
            for size in (int(v) for v in args.face_sizes.split(",")):
                session = Session.from_text(point_patch(objects, pos, projection, size=size, camera=camera,
                                                        image=(480, 360)), base_dir=HERE, profile=True)
                ms = timed(session, args.repeats)
                wrong, mae, _ = errors(session, light_pos=pos)
                space = session.value("shadowmap.moments")[0].meta["shadow"]
                table.add(label, projection, size, space.kind, space.near, space.far, ms, wrong, mae)
                session.close()
    table.notes.append("frustum: 90 degrees towards the scene's centre, points outside count as lit; cube: six faces "
                       "with an 8-texel guard band in a 3 x 2 atlas, blurred face by face (Blur radius 2)")
    return table


def far_table(args) -> Table:
    table = Table("Far from the origin: the scene, camera and light moved by (d, 0, d), 1024 map (cube: 512 a face)",
                  ["scene", "light", "offset d", "wrong % (outside 3 px band)", "mean abs error"])
    for offset in (0.0, 1e4, 1e5):
        o = np.array([offset, 0.0, offset])
        eye, target = np.array([-1.5, 4.5, 4.0]) + o, np.array([-0.8, 0.0, -0.6]) + o
        session = Session.from_text(shadow_patch(objects=_moved(OBJECTS, o), image=(480, 360),
                                                 camera=f"position: {eye.tolist()}, target: {target.tolist()}, fov: 55"),
                                    base_dir=HERE)
        wrong, mae, _ = errors(session, origin=o, light_dir=np.array(SUN) / np.linalg.norm(SUN))
        table.add("ground, box, sphere, pole", "sun", offset, wrong, mae)
        session.close()
        camera = STAIRS_CAMERA.replace("[3.5, 5.5, 6.5]", str((np.array([3.5, 5.5, 6.5]) + o).tolist())).replace(
            "[0, 0.5, -0.8]", str((np.array([0, 0.5, -0.8]) + o).tolist()))
        session = Session.from_text(point_patch(_moved(STAIRS_SCENE, o), STAIRS_LIGHT + o, "cube", camera=camera,
                                                image=(480, 360)), base_dir=HERE)
        wrong, mae, _ = errors(session, origin=o, light_pos=STAIRS_LIGHT + o)
        table.add("stairs", "point (cube)", offset, wrong, mae)
        session.close()
    table.notes.append("draws are camera- (and light-) relative, composed in float64: the figures should not move")
    return table


def plot(rows, path: Path) -> None:
    series = {fmt: [(t, mae, f"{size}/{radius:g}") for size, radius, f, t, wrong, mae in rows if f == fmt]
              for fmt in ("rg32f", "rg16f")}
    plot_tradeoff(series, path, "shadow + blur time (ms)", "mean abs visibility error",
                  "VSM: speed against error (labels: map size / blur radius)")


if __name__ == "__main__":
    main()
