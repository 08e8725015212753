"""Glare speed against error: resolution x levels x streak samples, on two scenes.

    python benchmarks/bench_glare.py [--size 1920x1080] [--repeats 5] [--out DIR]

Scenes (both at --size): `demo`, the demo scene with a glowing lamp (patches/glare.yaml's
front pass), on which the defaults are tuned, and `lights`, a held-out procedural night
scene (point lights from 2 to 5e3, neon bars, a sun disc) that played no part in choosing.

Error is against the ideal glare those pins describe, in float64 by FFT at full
resolution: the bright part convolved with a sum of isotropic Gaussians, one per level
from half resolution down to 1x1 (widths from the chain's own per-level variance, weights
(1 - radius) radius^i), plus the exact continuous streak rays (one-sided exponential
line kernels, blurred as the finest level is); reflective edges. Reported: relative RMSE
of the Glare node's added light. Times: the Glare node as the scheduler times nodes
(timer queries on GPUs, wall clock after glFinish on llvmpipe), median of --repeats.

Also measured at --size: the bandwidth floor (a one-tap copy pass of the same image: any
additive full-resolution effect must read and write that much) and, on the same context
and in the same pass mode, a plain moderngl script running the node's plan of shaders
(benchmarks/plain_moderngl.py: textures made once, no pool, no scheduler).
"""
from __future__ import annotations

import argparse
import importlib
import itertools
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))

from glare_reference import bright  # noqa: E402
from plain_moderngl import PlainPass, texture  # noqa: E402

from mre_graph.context import EvalContext  # noqa: E402
from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, pareto, measure_gpu, plot_tradeoff, write_report  # noqa: E402,E501
from mre_graph.imageio import write_exr  # noqa: E402
from mre_graph.resources import resource_dir  # noqa: E402
from mre_graph.session import Session, open_patch  # noqa: E402

glare = importlib.import_module("mre_graph.nodes.glare")
DEFAULTS = {name: pin.default for name, pin in glare.Glare.pins.inputs.items() if name != "input"}
GRID = {"resolution": ["half", "quarter"], "levels": [4, 6, 8, 11], "streak_samples": [4, 6, 8, 12]}
PATCH = """\
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  img: {{type: LoadImage, path: {file}, format: rgba16f}}
  glare: {{type: Glare}}
links: [img.output -> glare.input]
outputs: {{output: glare.output, glare: glare.glare}}
"""


# -- scenes ----------------------------------------------------------------------------------------

def demo_scene(w: int, h: int) -> np.ndarray:
    s = open_patch(resource_dir("patches") / "glare.yaml", size=(w, h))
    color = s.render("color")
    s.close()
    return color


def lights_scene(w: int, h: int, seed: int = 7) -> np.ndarray:
    """A night scene: dim gradient, point lights, neon bars and a sun disc (top row first)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    img = np.zeros((h, w, 4))
    img[..., :3] = (0.02 + 0.08 * (y / h))[..., None] * np.array([0.6, 0.7, 1.0])
    img[..., 3] = 1.0
    for _ in range(60):
        cx, cy = rng.uniform(0.05, 0.95) * w, rng.uniform(0.05, 0.95) * h
        r = rng.uniform(0.6, 2.0) * h / 540
        value = np.exp(rng.uniform(np.log(2.0), np.log(5e3))) * rng.uniform(0.3, 1.0, 3)
        img[(x - cx) ** 2 + (y - cy) ** 2 <= r * r, :3] = value
    for _ in range(3):
        x0, y0, length = rng.uniform(0.1, 0.6) * w, rng.uniform(0.2, 0.8) * h, rng.uniform(0.1, 0.3) * w
        bar = (x >= x0) & (x <= x0 + length) & (np.abs(y - y0) <= max(1.0, h / 540))
        img[bar, :3] = rng.uniform(5.0, 40.0) * rng.uniform(0.2, 1.0, 3)
    sun = (x - 0.8 * w) ** 2 + (y - 0.2 * h) ** 2 <= (0.015 * h) ** 2
    img[sun, :3] = 5e3
    return img


# -- the ideal glare ----------------------------------------------------------------------------------

def level_variances(count: int) -> list[float]:
    """Variance (full-resolution px^2) of each level's path through the chain at half resolution:
    the [1 3 3 1] tent of the bright pass, the downsamples to the level, the tents and bilinear
    magnifications back up, and the final magnification."""
    variances = []
    for i in range(count):
        v = 0.75 + (2 ** 1) ** 2 / 6.0  # bright-pass tent, final bilinear magnification from 1/2
        for j in range(1, i + 1):
            v += 0.75 * (2 ** j) ** 2  # the downsample into level j, in level j-1 texels
            v += (0.5 + 1.0 / 6.0) * (2 ** (j + 1)) ** 2  # the tent and bilinear magnification out of level j
        variances.append(v)
    return variances


def ideal_glare(image: np.ndarray, pins: dict) -> np.ndarray:
    """float64 ideal of the glare the pins describe (RGB, top row first), by FFT with reflective edges."""
    h, w = image.shape[:2]
    b = bright(image[..., :3].astype(np.float64), pins["threshold"], pins["knee"] * pins["threshold"], pins["clamp"])
    ext = np.concatenate([b, b[::-1]], axis=0)
    ext = np.concatenate([ext, ext[:, ::-1]], axis=1)  # the symmetric extension: period (2h, 2w)
    spectrum = np.fft.rfft2(ext, axes=(0, 1))
    fy = np.fft.fftfreq(2 * h)[:, None]
    fx = np.fft.rfftfreq(2 * w)[None, :]
    f2 = fx ** 2 + fy ** 2
    count = len(glare.level_sizes((w, h), 2, 99))
    s = pins["radius"]
    weights = [(1 - s) * s ** i for i in range(count - 1)] + [s ** (count - 1)]
    variances = level_variances(count)
    bloom = sum(wi * np.exp(-2 * np.pi ** 2 * v * f2) for wi, v in zip(weights, variances))
    transfer = pins["intensity"] * bloom
    if pins["streaks"] > 0 and pins["streak_intensity"] > 0:
        length = pins["streak_length"] * h
        decay = np.log(pins["streak_attenuation"]) / length  # density exp(decay t) on [0, length]
        rays = 0
        for dx, dy in glare.streak_directions(pins["streaks"], pins["streak_angle"]):
            c = decay - 2j * np.pi * (fx * dx - fy * dy)  # image rows grow downwards: y flips
            rays = rays + np.where(np.abs(c) > 1e-12, (np.exp(c * length) - 1) / np.where(c == 0, 1, c), length)
        norm = np.expm1(decay * length) / decay if decay != 0 else length
        transfer = transfer + pins["streak_intensity"] * rays / (pins["streaks"] * norm) * \
            np.exp(-2 * np.pi ** 2 * variances[0] * f2)
    out = np.fft.irfft2(spectrum * transfer[..., None], s=ext.shape[:2], axes=(0, 1))[:h, :w]
    return out * np.asarray(pins["tint"][:3])


def relative_rmse(got: np.ndarray, ideal: np.ndarray) -> float:
    return float(np.sqrt(np.mean((got - ideal) ** 2) / np.mean(ideal ** 2)))


# -- timing ---------------------------------------------------------------------------------------------

def node_times(session: Session, repeats: int, warmup: int = 1) -> Samples:
    times = Samples()
    for i in range(repeats + warmup):
        session.invalidate("glare")
        session.render("output")
        if i >= warmup:
            times.values.append(session.stats.times_ms["glare"])
    return times


def set_config(session: Session, config: dict) -> None:
    for pin, value in config.items():
        session.set(f"glare.{pin}", value)


def config_error(session: Session, config: dict, ideal: np.ndarray) -> float:
    set_config(session, config)
    return relative_rmse(session.render("glare")[..., :3].astype(np.float64), ideal)


def round_robin(session: Session, configs: list[dict], repeats: int) -> list[Samples]:
    """Each round times every configuration once, in a shuffled order (after an untimed run
    that settles its textures): on a shared machine a burst of load then hits all
    configurations alike, and each one's least-disturbed run is comparable."""
    times = [Samples() for _ in configs]
    order = np.random.default_rng(0)
    for _ in range(repeats):
        for i in order.permutation(len(configs)):  # a fresh order each round: no config always follows another
            set_config(session, configs[i])
            times[i].values += node_times(session, 1).values
    return times


def plan_cost(size: tuple[int, int], config: dict) -> tuple[int, float]:
    """Passes and texture reads (millions) of a configuration: a device-independent cost."""
    taps = {"glare_down.glsl": 4, "glare_up.glsl": 10}
    reads = 0
    plan = glare.plan_glare(size, **dict(DEFAULTS, **config))
    for p in plan:
        if p.shader == "glare_bright.glsl":
            per_pixel = (2 * p.defines["FACTOR"]) ** 2
        elif p.shader == "glare_streak.glsl":
            per_pixel = p.defines["SAMPLES"] * (p.defines["COUNT"] if p.defines["STAGE"] == 2 else 1)
        elif p.shader == "glare_composite.glsl":
            per_pixel = 2 + int(p.defines["HAS_STREAKS"])
        else:
            per_pixel = taps[p.shader]
        reads += per_pixel * p.size[0] * p.size[1]
    return len(plan), reads / 1e6


def timed(gpu, fn, repeats: int) -> Samples:
    """Time fn like the scheduler times nodes (the harness's measure_gpu)."""
    return measure_gpu(gpu, fn, repeats=repeats, warmup=2)


def against_floor(session: Session, image: np.ndarray, repeats: int) -> tuple[Samples, Samples]:
    """The node at its current pins and the bandwidth floor (a one-tap copy of the same image
    on the same pass mode), interleaved."""
    gpu = session.gpu
    ctx = EvalContext.standalone(gpu, session.pass_mode, shader_path=[HERE / "shaders"])
    src = ctx.upload(image.astype(np.float32), "rgba16f")
    dst = ctx.texture(src.size, "rgba16f")
    node, floor = Samples(), Samples()
    try:
        for _ in range(repeats):
            node.values += node_times(session, 1).values
            floor.values += timed(gpu, lambda: ctx.run_pass("gather16.glsl", dst, inputs={"src": src},
                                                            defines={"TAPS": 1}), 1).values
    finally:
        ctx.close()
    return node, floor


# -- the plain moderngl runner ----------------------------------------------------------------------------

class PlainGlare:
    """The node's plan on bare moderngl (benchmarks/plain_moderngl.py): programs, textures
    and framebuffers made once, bilinear textures, no pool and no scheduler."""

    def __init__(self, ctx, image: np.ndarray, pins: dict, mode: str):
        h, w = image.shape[:2]
        self.ctx = ctx
        self.textures = {"input": texture(ctx, (w, h), 4, "f2", "linear", image.astype(np.float32))}
        self.steps = []
        for p in glare.plan_glare((w, h), **pins):
            for name in p.targets:
                self.textures[name] = texture(ctx, p.size, 4, "f2", "linear")
            defines = {k: int(v) if isinstance(v, bool) else v for k, v in p.defines.items()}
            program = PlainPass(ctx, p.shader, len(p.targets), mode, defines, ["rgba16f"] * len(p.targets))
            self.steps.append((program, [self.textures[n] for n in p.targets],
                               {sampler: self.textures[name] for sampler, name in p.inputs.items()}, p.uniforms))

    def run(self) -> None:
        for program, outputs, inputs, uniforms in self.steps:
            program.run(outputs, inputs, uniforms)

    def output(self) -> np.ndarray:
        tex = self.textures["output"]
        return np.frombuffer(tex.read(), "f2").reshape(tex.height, tex.width, 4)[::-1, :, :3].astype(np.float32)

    def release(self) -> None:
        for program, _, _, _ in self.steps:
            for obj in (program.program, getattr(program, "vao", None), program.fbo):
                if obj is not None:
                    obj.release()
        for tex in self.textures.values():
            tex.release()


# -- the run ------------------------------------------------------------------------------------------------

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    scenes = {"demo": demo_scene(w, h), "lights": lights_scene(w, h)}
    ideals = {name: ideal_glare(img, DEFAULTS) for name, img in scenes.items()}
    with tempfile.TemporaryDirectory() as tmp:
        sessions = {}
        for name, img in scenes.items():
            write_exr(Path(tmp) / f"{name}.exr", img.astype(np.float32), half=True)
            sessions[name] = Session.from_text(PATCH.format(w=w, h=h, file=f"{name}.exr"), base_dir=Path(tmp),
                                               profile=True)
        configs = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]
        errors = [{name: config_error(s, config, ideals[name]) for name, s in sessions.items()} for config in configs]
        times = round_robin(sessions["demo"], configs, args.repeats)
        results = [(c, *plan_cost((w, h), c), t.min, t.median, e["demo"], e["lights"])
                   for c, t, e in zip(configs, times, errors)]
        gpu, sessions_mode = sessions["demo"].gpu, sessions["demo"].pass_mode
        info = machine_info(gpu)
        for pin in GRID:
            sessions["demo"].set(f"glare.{pin}", DEFAULTS[pin])
        default_time, floor = against_floor(sessions["demo"], scenes["demo"], args.repeats)
        plain_table = plain_comparison(gpu, scenes["demo"], Path(tmp), w, h, sessions_mode, args.repeats)
        for s in sessions.values():
            s.close()
    front = pareto([(r[4], r[5]) for r in results])  # on medians
    is_default = [all(DEFAULTS[k] == v for k, v in r[0].items()) for r in results]
    table = Table(f"Glare at {w}x{h} ({sessions_mode} passes): time and relative RMSE against the ideal glare, "
                  f"median of {args.repeats}",
                  ["resolution", "levels", "streak samples", "passes", "M reads", "min ms", "median ms",
                   "RMSE demo (tuned)",
                   "RMSE lights (held out)", "Pareto (demo)", "default"])
    for r, on_front, default in sorted(zip(results, front, is_default), key=lambda x: x[0][4]):
        c = r[0]
        table.add(c["resolution"], c["levels"], c["streak_samples"], r[1], r[2], r[3], r[4], r[5], r[6],
                  "*" if on_front else "", "default" if default else "")
    table.notes.append(f"timing: {gpu.timer_kind}, configurations timed round-robin; the Pareto front is taken on "
                       f"the median of {args.repeats} runs and the demo RMSE")
    table.notes.append(f"other pins at their defaults ({DEFAULTS['streaks']} streaks); M reads: texels read by "
                       f"all passes, in millions (a device-independent cost)")
    speed = Table(f"Glare defaults at {w}x{h} against the bandwidth floor",
                  ["what", "median ms", "min ms", "max ms", "x floor"])
    speed.add("Glare node, defaults", default_time.median, default_time.min, default_time.max,
              default_time.median / floor.median)
    speed.add("one-tap copy pass, rgba16f (floor)", floor.median, floor.min, floor.max, 1.0)
    speed.notes.append("goal on an H100: <= 0.3 ms and <= 3x the floor")
    name = f"glare-{machine_tag(info)}"
    write_report(name, [table, speed, plain_table], info, args.out)
    plot(results, front, is_default, Path(args.out) / f"{name}.png")


def plain_comparison(gpu, image: np.ndarray, tmp: Path, w: int, h: int, mode: str, repeats: int) -> Table:
    """The node and the plain moderngl runner in the same pass mode, interleaved on one context."""
    session = Session.from_text(PATCH.format(w=w, h=h, file="demo.exr"), base_dir=tmp, profile=True,
                                pass_mode=mode)
    plain = PlainGlare(gpu.ctx, image, DEFAULTS, mode)
    node, bare = Samples(), Samples()
    try:
        plain.run()
        agreement = float(np.abs(plain.output() - session.render("output")[..., :3]).max())
        for _ in range(repeats):
            node.values += node_times(session, 1).values
            bare.values += timed(gpu, plain.run, 1).values
    finally:
        plain.release()
        session.close()
    table = Table(f"Glare defaults at {w}x{h}, {mode} passes: the node against a plain moderngl script",
                  ["runner", "median ms", "min ms", "max ms", "x plain (median)", "x plain (min)"])
    table.add("plain moderngl (same shaders and plan)", bare.median, bare.min, bare.max, 1.0, 1.0)
    table.add("Glare node", node.median, node.min, node.max, node.median / bare.median, node.min / bare.min)
    table.notes.append(f"interleaved, {repeats} samples each; largest difference between their images: {agreement:.3g}")
    table.notes.append("goal on the CPU (llvmpipe): <= 1.5x the plain script")
    return table


def plot(results, front, is_default, path: Path) -> None:
    series = {res: [(r[4], r[5], "default" if d else "") for r, d in zip(results, is_default)
                    if r[0]["resolution"] == res] for res in GRID["resolution"]}
    plot_tradeoff(series, path, "Glare time, median of the runs (ms)", "relative RMSE against the ideal glare (demo)",
                  "Glare: speed against error", front=[(r[4], r[5]) for r, on in zip(results, front) if on])


if __name__ == "__main__":
    main()
