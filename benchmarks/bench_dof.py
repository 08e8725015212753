"""DoF error against the thin lens vs sample count and resolution, and time.

    python benchmarks/bench_dof.py [--size 480x270] [--ref-samples 512] [--repeats 5]
                                   [--speed-size 1920x1080] [--out DIR]

Ground truth: the accumulation-buffer thin lens (tests/thin_lens.py): the mean of
--ref-samples front-pass renders from points of the lens aperture, each with the lens
shift that keeps the focus plane fixed, the aperture matched to the node's CoC
(artist mode, focus_range 0: the thin-lens curve r = max_radius |1 - F / z|). Two
scenes: the demo scene (the defaults were tuned on it) and a held-out one (a row of
spheres in front of a wall, bright highlights behind the focus). Each configuration
(resolution x samples) is timed like every node (median) and scored by the RMSE of its
RGB against the reference over the whole image; rows on the Pareto front (nothing else
both faster and more accurate) are marked, and so is the default. Then the default is
timed at --speed-size with all its default pins, next to the same five shaders run by plain
moderngl.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from plain_moderngl import PlainPass, texture, timer  # noqa: E402
from thin_lens import accumulate, aperture_for  # noqa: E402

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, pareto, plot_tradeoff, write_report  # noqa: E402
from mre_graph.nodes.dof import RESOLUTIONS, TILE, DoF  # noqa: E402
from mre_graph.session import Session  # noqa: E402

SAMPLES = [8, 16, 24, 32, 48, 64, 96]
DEFAULT = ("half", DoF.samples.default)
FOV = 38.0

SCENES = {
    "demo (tuned on)": {
        "objects": "scene: {type: DemoScene}",
        "camera": "position: [7, 4.5, 9], target: [0, 0.8, 0]",
        "focus": 11.0,
    },
    "spheres (held out)": {
        "objects": """scene:
    type: Scene
    objects:
      - {primitive: box, size: [40, 20, 0.2], translate: [0, 0, -14], color: [0.2, 0.25, 0.35]}
      - {primitive: plane, size: [40, 0, 40], translate: [0, -0.5, 0], color: [0.4, 0.4, 0.38]}
      - {primitive: sphere, radius: 0.5, segments: 32, color: [0.9, 0.5, 0.2],
         translate: [[-2.2, 0, -1.5], [-1.2, 0, -3], [0, 0, -5], [1.3, 0, -8], [2.8, 0, -12]]}
      - {primitive: sphere, radius: 0.08, color: [30, 28, 20],
         translate: [[-3, 1.6, -13], [-1, 2, -13], [1.5, 1.8, -13], [3.5, 2.2, -13]]}""",
        "camera": "position: [0, 0.6, 2], target: [0, 0, -5]",
        "focus": 7.0,
    },
}


def patch(scene: dict, size: tuple[int, int], max_radius: float) -> str:
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  {scene['objects']}
  cam: {{type: Camera, {scene['camera']}, fov: {FOV}}}
  sun: {{type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1, ambient: [0.12, 0.12, 0.14]}}
  front: {{type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}}
  dof: {{type: DoF, mode: artist, focus_distance: {scene['focus']}, focus_range: 0, max_radius: {max_radius}}}
links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light,
        front.color -> dof.color, front.position -> dof.position]
outputs: {{image: dof.output, color: front.color, position: front.position}}
"""


def node_time(session: Session, repeats: int) -> tuple[Samples, np.ndarray]:
    times = Samples()
    for i in range(repeats + 1):
        session.invalidate("dof")
        image = session.render("image")
        if i:
            times.values.append(session.stats.times_ms["dof"])
    return times, image


def rmse(image: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((image[..., :3].astype(np.float64) - ref[..., :3]) ** 2)))


def sweep(name: str, scene: dict, size, ref_samples: int, repeats: int):
    w, h = size
    max_radius = round(12.0 * h / 270, 2)  # 12 px at 270 lines: the blur scales with the image
    session = Session.from_text(patch(scene, size, max_radius), base_dir=HERE, profile=True)
    sharp = session.render("color")
    ref = accumulate(session, "color", "cam", aperture_for(max_radius, scene["focus"], FOV, h), scene["focus"],
                     ref_samples)
    results = []
    for resolution in RESOLUTIONS:
        for samples in SAMPLES:
            session.set("dof.resolution", resolution)
            session.set("dof.samples", samples)
            times, image = node_time(session, repeats)
            results.append((name, resolution, samples, times.median, rmse(image, ref)))
    gpu = session.gpu
    session.close()
    return results, rmse(sharp, ref), max_radius, gpu


def plain_dof(session: Session, color: np.ndarray, position: np.ndarray, focus: float, max_radius: float):
    """The node's five passes at the default resolution and sample count, by plain moderngl:
    (time one run in ms, read the result, release)."""
    gpu, (h, w) = session.gpu, color.shape[:2]
    ctx, mode = gpu.ctx, session.pass_mode
    scale = RESOLUTIONS[DEFAULT[0]]
    gw, gh = -(-w // scale), -(-h // scale)
    tw, th = -(-gw // TILE), -(-gh // TILE)
    common = {"focus": focus, "cocScale": max_radius, "focusRange": 0.0, "maxRadius": max_radius}
    colors, positions = texture(ctx, (w, h), 4, "f2", data=color), texture(ctx, (w, h), 4, "f4", data=position)
    setup, background = texture(ctx, (gw, gh), 4), texture(ctx, (gw, gh), 4)
    near = texture(ctx, (gw, gh), 4, filter="linear")
    tiles, near_max, out = texture(ctx, (tw, th), 1), texture(ctx, (tw, th), 1), texture(ctx, (w, h), 4)
    mode_define = {"DOF_MODE": DoF.mode.index("artist")}
    passes = {
        "setup": PlainPass(ctx, "dof_setup.glsl", 1, mode, mode_define, ["rgba16f"]),
        "tiles": PlainPass(ctx, "dof_tiles.glsl", 1, mode, {"DOF_DILATE": 0}, ["r16f"]),
        "dilate": PlainPass(ctx, "dof_tiles.glsl", 1, mode, {"DOF_DILATE": 1}, ["r16f"]),
        "gather": PlainPass(ctx, "dof_gather.glsl", 2, mode, None, ["rgba16f", "rgba16f"]),
        "composite": PlainPass(ctx, "dof_composite.glsl", 1, mode, mode_define, ["rgba16f"]),
    }
    reach = max(1, -(-int(np.ceil(max_radius / scale)) // TILE))

    def run():
        passes["setup"].run([setup], {"colors": colors, "positions": positions}, dict(common, scale=scale))
        passes["tiles"].run([tiles], {"src": setup}, {"tile": TILE, "reach": 0})
        passes["dilate"].run([near_max], {"src": tiles}, {"tile": TILE, "reach": reach})
        passes["gather"].run([background, near], {"setup": setup, "tiles": near_max},
                             {"samples": DEFAULT[1], "tile": TILE, "maxRadiusG": max_radius / scale})
        passes["composite"].run([out], {"colors": colors, "positions": positions, "background": background,
                                        "nearField": near}, dict(common, scale=scale))
    time_it = timer(ctx, gpu.timer_kind == "gpu-query")

    def read() -> np.ndarray:
        return np.frombuffer(out.read(), np.float16).reshape(h, w, 4)[::-1].astype(np.float32)

    def release() -> None:
        for tex in (colors, positions, setup, background, near, tiles, near_max, out):
            tex.release()
    return lambda: time_it(run), read, release


def speed(size, repeats: int) -> tuple[Table, object]:
    w, h = size
    scene = SCENES["demo (tuned on)"]
    max_radius = DoF.max_radius.default  # the node's defaults throughout
    session = Session.from_text(patch(scene, size, max_radius), base_dir=HERE, profile=True)
    buffers = session.render(["color", "position"])
    run, read, release = plain_dof(session, buffers["color"], buffers["position"], scene["focus"], max_radius)
    node, plain = Samples(), Samples()
    for i in range(repeats + 2):  # in turn: a busy machine slows both alike
        session.invalidate("dof")
        image = session.render("image")
        t = run()
        if i >= 2:
            node.values.append(session.stats.times_ms["dof"])
            plain.values.append(t)
    plain_image = read()
    release()
    table = Table(f"DoF defaults ({DEFAULT[0]} resolution, {DEFAULT[1]} samples, max_radius {max_radius} px) at "
                  f"{w}x{h}, demo scene, median of {repeats} ({session.pass_mode} passes, timing: "
                  f"{session.gpu.timer_kind})",
                  ["size", "DoF node ms", "plain moderngl ms (same 5 passes)", "node / plain", "max |node - plain|"])
    table.add(f"{w}x{h}", node.median, plain.median, node.median / plain.median,
              float(np.abs(image - plain_image).max()))
    gpu = session.gpu
    session.close()
    return table, gpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="480x270")
    ap.add_argument("--ref-samples", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--speed-size", default="1920x1080")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    tables, series, front_points, gpu = [], {}, [], None
    for name, scene in SCENES.items():
        results, sharp_err, max_radius, gpu = sweep(name, scene, size, args.ref_samples, args.repeats)
        on_front = pareto([(r[3], r[4]) for r in results])
        table = Table(f"{name}, {size[0]}x{size[1]}: RMSE against the thin lens ({args.ref_samples} aperture "
                      f"renders), max_radius {max_radius} px, median of {args.repeats}",
                      ["resolution", "samples", "ms", "RMSE", "Pareto", "default"])
        for r, front in sorted(zip(results, on_front), key=lambda x: x[0][3]):
            table.add(r[1], r[2], r[3], r[4], "*" if front else "", "<-" if (r[1], r[2]) == DEFAULT else "")
        table.notes.append(f"no DoF at all (the sharp input): RMSE {sharp_err:.4g}")
        tables.append(table)
        for r in results:  # the plot's series: each resolution on the demo scene, the held-out scene in one
            label = f"{r[1]} ({name.split()[0]})" if name.startswith("demo") else name
            series.setdefault(label, []).append((r[3], r[4], "default" if (r[1], r[2]) == DEFAULT else str(r[2])))
        front_points += [(r[3], r[4]) for r, f in zip(results, on_front) if f and name.startswith("demo")]
    speed_table, gpu = speed(tuple(int(v) for v in args.speed_size.split("x")), max(args.repeats, 5))
    tables.append(speed_table)
    info = machine_info(gpu)
    name = f"dof-{machine_tag(info)}"
    write_report(name, tables, info, args.out)
    plot_tradeoff(series, Path(args.out) / f"{name}.png", "DoF time (ms)", "RMSE against the thin lens",
                  "DoF: speed against error (Pareto line: the demo scene)", front=front_points)


if __name__ == "__main__":
    main()
