"""VSM speed against error: shadow map size x blur radius x format.

    python benchmarks/bench_vsm.py [--sizes 256,512,1024,2048,4096] [--radii 0,1,2,4,8] [--repeats 3]

One scene (ground, box, floating sphere, thin pole, under a sun), one camera at
480x360. Ground truth: a shadow ray from every pixel's surface point (Embree via
embreex when installed, else NumPy). For each configuration: the time of the
shadow render and of the blur (medians, timed like every node), and the error of
FillFront's Constant_MRT_VSM visibility: the fraction of pixels on the wrong side
of 0.5 outside a 3-pixel band around shadow edges, and the mean absolute error
over all pixels (soft edges count against it). A plot is written if matplotlib
is installed.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "tests"))

from raycast import RayCaster, world_normals, world_points  # noqa: E402

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report  # noqa: E402
from mre_graph.session import Session  # noqa: E402

SUN = np.array([-0.7, -0.8, -0.35])
PATCH = """
mre: 1
settings: {size: [480, 360]}
nodes:
  cam: {type: Camera, position: [-1.5, 4.5, 4.0], target: [-0.8, 0, -0.6], fov: 55}
  sun: {type: DirectionalLight, direction: [-0.7, -0.8, -0.35]}
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [8, 0, 8], color: [1, 1, 1]}
      - {primitive: box, size: [1, 1.2, 1], translate: [-0.8, 0.6, 0.2], rotate: [0, 20, 0], color: [1, 1, 1]}
      - {primitive: sphere, radius: 0.5, segments: 48, translate: [1.0, 1.4, -0.3], color: [1, 1, 1]}
      - {primitive: cylinder, radius: 0.08, height: 2.0, segments: 16, translate: [0.5, 1.0, 1.2], color: [1, 1, 1]}
  shadowmap: {type: VSMShadowMap}
  blur: {type: Blur, technique: gaussian}
  front: {type: FillFront, shader: Constant_MRT_VSM}
links:
  - scene.scene -> shadowmap.scene
  - sun.light -> shadowmap.light
  - shadowmap.moments -> blur.input
  - blur.output -> front.shadow
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - sun.light -> front.light
outputs: {color: front.color, position: front.position, normal: front.normal}
"""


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
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    session = Session.from_text(PATCH, base_dir=HERE, profile=True)
    out = session.render(["position", "normal"])
    hit = out["position"][..., 3] == 1
    points = world_points(session, out["position"])[hit]
    normals = world_normals(session, out["normal"])[hit]
    scene = session.scheduler.states["scene"].outputs["scene"][0]
    direction = SUN / np.linalg.norm(SUN)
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
                    session.scheduler.states["shadowmap"].dirty = True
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
    name = f"vsm-{machine_tag(info)}"
    write_report(name, [table], info, args.out)
    plot(rows, Path(args.out) / f"{name}.png")


def plot(rows, path: Path) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for fmt, marker in (("rg32f", "o"), ("rg16f", "x")):
        pts = [(t, mae, s, r) for s, r, f, t, w, mae in rows if f == fmt]
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker, label=fmt)
            for t, mae, s, r in pts:
                ax.annotate(f"{s}/{r:g}", (t, mae), fontsize=6)
    ax.set_xscale("log")
    ax.set_xlabel("shadow + blur time (ms)")
    ax.set_ylabel("mean abs visibility error")
    ax.legend()
    ax.set_title("VSM: speed against error (labels: map size / blur radius)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
