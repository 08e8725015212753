"""FXAA quality settings: time against edge error relative to a 4x4 supersampled render.

    python benchmarks/bench_fxaa.py [--size 1920x1080] [--error-size 480x270] [--repeats 5]

Each scene goes FillFront (Constant_MRT: flat colours) -> ToneMap (curve none: the sRGB
encode, luma in alpha) -> FXAA, the engine's last two passes. Ground truth is the same
chain rendered at 4x the width and height, box-downsampled 4x4 in float64. Errors are
mean |rgb| differences on edge pixels (whose 4x4 block is not uniform) and on the band of
edge pixels and their 4-neighbours (which also sees what FXAA does to the pixels beside an
edge), each divided by the same error without anti-aliasing. Straight edges at 13 angles
(exact coverage) are the third probe: "worst straight" is the largest of their ratios, and
a configuration must keep it <= 0.6 to count (FXAA without its sub-pixel blend leaves 45
degree edges as they were, which few edges of a scene show). The defaults are tuned on the
demo scene: among those configurations, the ones within 0.01 of the lowest band error; of
these the fastest preset, and in it the lowest band error. The poles scene (thin bars, a
torus, spheres) is held out. FXAA is timed at --size like every node (timer queries on GPUs,
wall clock after glFinish on llvmpipe), median of --repeats rounds over all configurations.
"""
from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "tests"))

from test_fxaa import StraightEdges, edge_errors, scene_patch, supersampled, tent_blur  # noqa: E402

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, plot_tradeoff, write_report  # noqa: E402
from mre_graph.nodes.fxaa import FXAA, PRESETS  # noqa: E402
from mre_graph.session import Session  # noqa: E402

TUNE, HELD_OUT = "demo", "poles"
GRID = {"preset": list(PRESETS), "edge_threshold": [0.063, 0.125, 0.166, 0.25],
        "edge_threshold_min": [0.0312, 0.0625], "subpix": [0.0, 0.25, 0.5, 0.75, 1.0]}
TOLERANCE = 0.01  # band errors closer than this count as equal when tuning: the faster wins
STRAIGHT_LIMIT = 0.6  # a configuration must bring every straight edge's error to this fraction
DEFAULTS = {pin: FXAA.pins.inputs[pin].default for pin in GRID}


def configurations() -> list[dict]:
    return [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]


def set_pins(session: Session, config: dict) -> None:
    for pin, value in config.items():
        session.set(f"aa.{pin}", value)


class ErrorProbe:
    """One scene at the error size: its supersampled reference and no-AA errors, FXAA errors per config."""

    def __init__(self, scene: str, size: tuple[int, int]):
        self.session = Session.from_text(scene_patch(scene, size, tonemap=True))
        self.reference, self.edge = supersampled(self.session, size)
        plain = self.session.render("plain")[..., :3].astype(np.float64)
        self.none = edge_errors(plain, self.reference, self.edge)
        self.tent = edge_errors(tent_blur(plain), self.reference, self.edge)

    def ratios(self, config: dict) -> tuple[float, float]:
        set_pins(self.session, config)
        edge, band = edge_errors(self.session.render("aa"), self.reference, self.edge)
        return edge / self.none[0], band / self.none[1]


def time_configs(configs: list[dict], size: tuple[int, int], repeats: int) -> tuple[list[float], Session]:
    """Median FXAA node time per configuration, timed in rounds over all configurations (the load
    of a shared machine falls on all alike); nothing is read back."""
    session = Session.from_text(scene_patch(TUNE, size, tonemap=True), profile=True)
    samples = [Samples() for _ in configs]
    for round_ in range(repeats + 1):
        for config, times in zip(configs, samples):
            set_pins(session, config)
            session.invalidate("aa")
            session.scheduler.evaluate(("aa",))
            session.scheduler.finish_frame()
            if round_:
                times.values.append(session.stats.times_ms["aa"])
    return [t.median for t in samples], session


def tune(configs: list[dict], times: list[float], errors: list[dict], straight: list[float]) -> int:
    """Among configurations bringing every straight edge to STRAIGHT_LIMIT, those within TOLERANCE of
    the lowest band error on the tuning scene; of these the fastest preset (median time of all its
    configurations, robust to timing noise), and in it the lowest band error."""
    eligible = [i for i in range(len(configs)) if straight[i] <= STRAIGHT_LIMIT]
    best = min(errors[i][TUNE][1] for i in eligible)
    candidates = [i for i in eligible if errors[i][TUNE][1] <= best + TOLERANCE]
    preset_time = {p: float(np.median([t for c, t in zip(configs, times) if c["preset"] == p])) for p in PRESETS}
    fastest = min({configs[i]["preset"] for i in candidates}, key=preset_time.get)
    return min((i for i in candidates if configs[i]["preset"] == fastest), key=lambda i: errors[i][TUNE][1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="1920x1080", help="timing size")
    ap.add_argument("--error-size", default="480x270", help="size of the error measurement (x4 for the reference)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    error_size = tuple(int(v) for v in args.error_size.split("x"))
    configs = configurations()
    probes = {scene: ErrorProbe(scene, error_size) for scene in (TUNE, HELD_OUT)}
    errors = [{scene: probe.ratios(c) for scene, probe in probes.items()} for c in configs]
    with tempfile.TemporaryDirectory() as folder:
        edges = StraightEdges(Path(folder))
        straight = [max(edges.ratios(**c)) for c in configs]
        edges.close()
    times, session = time_configs(configs, size, args.repeats)
    tuned = tune(configs, times, errors, straight)
    default = configs.index(DEFAULTS)
    table = Table(f"FXAA at {size[0]}x{size[1]} (time) and {error_size[0]}x{error_size[1]} (error vs 4x4 "
                  f"supersampling), error / no-AA error, median of {args.repeats}",
                  ["preset", "edge_threshold", "edge_threshold_min", "subpix", "ms",
                   "worst straight", f"{TUNE} edge", f"{TUNE} band", f"{HELD_OUT} edge (held out)",
                   f"{HELD_OUT} band (held out)", "mark"])
    for i, (c, t, e) in enumerate(zip(configs, times, errors)):
        mark = ("default" if i == default else "") + (" tuned" if i == tuned else "")
        table.add(c["preset"], c["edge_threshold"], c["edge_threshold_min"], c["subpix"], t, straight[i],
                  e[TUNE][0], e[TUNE][1], e[HELD_OUT][0], e[HELD_OUT][1], mark.strip())
    summary = Table("Defaults and baselines (error / no-AA error)",
                    ["what", "ms", "worst straight", f"{TUNE} edge", f"{TUNE} band", f"{HELD_OUT} edge",
                     f"{HELD_OUT} band"])
    d = errors[default]
    summary.add("FXAA defaults " + ", ".join(f"{k}={v}" for k, v in DEFAULTS.items()), times[default],
                straight[default], d[TUNE][0], d[TUNE][1], d[HELD_OUT][0], d[HELD_OUT][1])
    r = {s: (p.tent[0] / p.none[0], p.tent[1] / p.none[1]) for s, p in probes.items()}
    summary.add("3x3 tent blur (naive AA)", float("nan"), float("nan"), r[TUNE][0], r[TUNE][1], r[HELD_OUT][0],
                r[HELD_OUT][1])
    for scene, probe in probes.items():
        summary.notes.append(f"{scene}: {int(probe.edge.sum())} edge pixels, no-AA error {probe.none[0]:.4f} "
                             f"(edge) {probe.none[1]:.4f} (band)")
    info = machine_info(session.gpu)
    summary.notes.append(f"timing: {session.gpu.timer_kind}, pass mode {session.pass_mode}")
    name = f"fxaa-{machine_tag(info)}"
    write_report(name, [summary, table], info, args.out)
    plot(configs, times, errors, straight, default, Path(args.out) / f"{name}.png")
    session.close()


def plot(configs, times, errors, straight, default, path: Path) -> None:
    """Time against band error of the configurations that pass the straight-edge limit."""
    def note(i):
        return "default" if i == default else ""
    series = {f"{scene} band error{' (held out)' if scene == HELD_OUT else ' (tuning)'}":
              [(times[i], errors[i][scene][1], note(i)) for i in range(len(configs)) if straight[i] <= STRAIGHT_LIMIT]
              for scene in (TUNE, HELD_OUT)}
    plot_tradeoff(series, path, "FXAA time (ms)", "band error / no-AA error",
                  f"FXAA configurations with worst straight edge <= {STRAIGHT_LIMIT}")


if __name__ == "__main__":
    main()
