"""MRE against peer renderers in one run: the same scene, camera and size for all.

    python benchmarks/bench_peers.py [--size 480x270] [--timing-sizes 480x270,1920x1080]
                                     [--repeats 5] [--rays 256] [--out DIR]

The scene is the demo scene (patches/modules/DemoScene.yaml) seen by patches/mre.yaml's
camera. Its geometry is taken from an MRE session (each SceneObject's object-space mesh
and instance transforms) and handed, unchanged, to each peer (benchmarks/peers_scene.py).
Peers run in their own processes (benchmarks/peers_pyrender.py, peers_panda.py), since
each makes and owns its GL context.

- Front pass: FillFront, timed as the scheduler times nodes (timer queries on GPUs, wall
  clock after glFinish on llvmpipe), for its MRT set and for colour or depth alone, and
  with a colour read-back (wall clock); pyrender's OffscreenRenderer colour path (always
  4x MSAA; every render() reads colour and depth back) and its depth-only path (reads
  depth back), wall clock; Panda3D's frame with no filter (white, unlit, no read-back).
- Ambient occlusion (at --size): Panda3D's CommonFilters.setAmbientOcclusion, the scene
  drawn white and unlit so that its frame is the AO factor, read back in 8 bits. Panda's
  parameters are screen and depth-buffer units, not world units, so they are searched
  (a grid over radius, amount, strength and falloff at 16 samples, then a coordinate
  refinement that also tries fewer samples) for the lowest balanced error against
  ray-traced AO (tests/raycast.py: cosine-weighted, radius 0.5 world units, --rays a
  pixel, the ground truth bench_ssao.py uses), scored as bench_ssao.py scores (bias and
  RMSE on occluded and open pixels, the balanced error). Panda's AO cost is its frame's
  time with the filter minus without. MRE's SSAO runs bench_ssao.py's grid on the same
  pixels; reported: its defaults and, at matched time, the most accurate configuration
  whose SSAO node is not slower than Panda's AO cost.
- Bloom: Panda3D's setBloom (defaults) against MRE's Glare (defaults, and bloom only),
  time only (no fair common reference: see the report's notes).

Panda3D needs an X display for its Cg filters (headless EGL cannot run them): the script
starts its own Xvfb and runs Panda through GLX (`load-display pandagl`); where MRE runs
on NVIDIA it asks libglvnd for NVIDIA's GLX library (`__GLX_VENDOR_LIBRARY_NAME=nvidia`).
Without Xvfb, panda3d or pyrender (`pip install '.[peers]'`) those rows say why instead.
"""
from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE))

from bench_ssao import RADIUS, configurations, configure, prepare, scores  # noqa: E402
from peers_run import PandaWorker, PeerUnavailable, pyrender_times, xvfb  # noqa: E402
from peers_scene import export_scene  # noqa: E402
from test_ssao import CAMERA, HELD_OUT, OCCLUDED, ao_patch, write_meshes  # noqa: E402  (patches/mre.yaml's camera)

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report  # noqa: E402
from mre_graph.gl.context import is_software  # noqa: E402
from mre_graph.nodes.ssao import SSAO  # noqa: E402
from mre_graph.session import Session  # noqa: E402

SUN = (-0.9, -0.75, -0.25)  # patches/mre.yaml's sun direction
FRONT_PATCH = """\
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  cam: {{type: Camera, {camera}}}
  scene: {{type: DemoScene}}
  sun: {{type: DirectionalLight, direction: {sun}, intensity: 3.2}}
  front: {{type: FillFront, shader: PhongDirectional_MRT, background: [0.45, 0.6, 0.95]}}
  glare: {{type: Glare}}
  bloom: {{type: Glare, streaks: 0}}
links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light,
        front.color -> glare.input, front.color -> bloom.input]
outputs: {{color: front.color, position: front.position, normal: front.normal, depth: front.depth,
          glare: glare.output, bloom: bloom.output}}
"""
PANDA_DEFAULTS = {"numsamples": 16, "radius": 0.05, "amount": 2.0, "strength": 0.01, "falloff": 0.000002}
PANDA_GRID = {"radius": [0.02, 0.035, 0.05, 0.08], "amount": [1.0, 2.0, 4.0, 8.0],
              "strength": [3e-4, 1e-3, 3e-3, 1e-2], "falloff": [2e-6, 3e-5, 3e-4]}
PANDA_MAX_SAMPLES = 16  # its shader's sample kernel has 16 entries


# -- MRE ---------------------------------------------------------------------------------------

def node_times(session: Session, node: str, outputs: tuple[str, ...], repeats: int, warmup: int = 2) -> Samples:
    """``node`` re-run alone, timed as the scheduler times nodes; nothing is read back."""
    samples = Samples()
    for i in range(warmup + repeats):
        session.invalidate(node)
        session.scheduler.evaluate(outputs)
        session.scheduler.finish_frame()
        if i >= warmup:
            samples.values.append(session.stats.times_ms[node])
    return samples


def readback_times(session: Session, repeats: int, outputs: tuple[str, ...] = ("color",), native: bool = False,
                   warmup: int = 2) -> Samples:
    """FillFront re-run and ``outputs`` read back (float32, or ``native``: the storage type, half
    colour and float depth with no conversion), wall clock from glFinish: as pyrender is timed."""
    samples = Samples()
    for i in range(warmup + repeats):
        session.invalidate("front")
        session.gpu.finish()
        t0 = time.perf_counter()
        spreads = session.scheduler.evaluate(outputs)
        try:
            for name in outputs:
                spreads[name][0].read(native=native)
        finally:
            session.scheduler.finish_frame()
        if i >= warmup:
            samples.values.append((time.perf_counter() - t0) * 1e3)
    return samples


def mre_front(size: tuple[int, int], repeats: int) -> dict[str, Samples]:
    session = Session.from_text(FRONT_PATCH.format(w=size[0], h=size[1], camera=CAMERA, sun=list(SUN)), base_dir=HERE,
                                profile=True)
    try:
        return {"mrt": node_times(session, "front", ("color", "position", "normal", "depth"), repeats),
                "color": node_times(session, "front", ("color",), repeats),
                "depth": node_times(session, "front", ("depth",), repeats),
                "readback": readback_times(session, repeats),
                "readback_cd": readback_times(session, repeats, ("color", "depth")),
                "readback_cd_native": readback_times(session, repeats, ("color", "depth"), native=True),
                "glare": node_times(session, "glare", ("glare",), repeats),
                "bloom": node_times(session, "bloom", ("bloom",), repeats)}
    finally:
        session.close()


def ssao_default_pins() -> dict:
    pins = {name: SSAO.pins.inputs[name].default for name in ("technique", "resolution", "blur")}
    counts = ("samples", "sample_steps") if pins["technique"] == "hemisphere" else ("directions", "steps")
    return {**pins, **{name: SSAO.pins.inputs[name].default for name in counts}}


def mre_ssao_grid(sessions: dict, hit: np.ndarray, truth: np.ndarray, repeats: int) -> list[dict]:
    """bench_ssao.py's grid (and the defaults) on the scored sessions (``sessions[True]`` with
    FillFront's back faces linked, ``[False]`` without): pins, scores, SSAO node times."""
    configs = list(configurations())
    defaults = ssao_default_pins()
    if not any(pins == defaults and back for _, pins, back in configs):
        configs.append((("defaults",), defaults, True))
    rows = []
    for key, pins, back in configs:
        configure(sessions[back], pins)
        ao = sessions[back].render("ao")[..., 0][hit].astype(np.float64)
        rows.append({"key": key, "pins": pins, "back": back, "scores": scores(ao, truth), "times": Samples(),
                     "default": pins == defaults and back})
    for _ in range(repeats):  # round robin: a change in the machine's load hits every configuration alike
        for row in rows:
            session = sessions[row["back"]]
            configure(session, row["pins"])
            session.invalidate("ssao")
            session.render("ao")
            row["times"].values.append(session.stats.times_ms["ssao"])
    return rows


def ssao_times(size: tuple[int, int], pins_list: list[dict], repeats: int) -> list[Samples]:
    session = Session.from_text(ao_patch(size=size, extra=f", radius: {RADIUS}"), base_dir=HERE, profile=True)
    try:
        out = []
        for pins in pins_list:
            configure(session, pins)
            out.append(node_times(session, "ssao", ("ao",), repeats, warmup=1))
        return out
    finally:
        session.close()


def mre_ao_image(session: Session, pins: dict) -> np.ndarray:
    configure(session, pins)
    return session.render("ao")[..., 0]


# -- Panda3D -----------------------------------------------------------------------------------

def setting_key(s: dict) -> tuple:
    return tuple(round(float(s[k]), 12) for k in ("numsamples", "radius", "amount", "strength", "falloff"))


def valid(s: dict) -> bool:
    """Panda's AO fades occluders out between falloff and strength (depth differences): falloff < strength."""
    return 1 <= s["numsamples"] <= PANDA_MAX_SAMPLES and s["falloff"] < s["strength"] and s["radius"] > 0


class PandaSearch:
    """Panda3D's AO settings scored against the ground truth, rendered in batches by the worker."""

    def __init__(self, worker: PandaWorker, hit: np.ndarray, truth: np.ndarray, tmp: Path):
        self.worker, self.hit, self.truth, self.tmp = worker, hit, truth, tmp
        self.scored: dict[tuple, tuple[dict, dict]] = {}

    def score(self, settings: list[dict]) -> None:
        todo = [s for s in settings if valid(s) and setting_key(s) not in self.scored]
        if not todo:
            return
        out = self.tmp / "panda_ao.npy"
        self.worker.request("ao", settings=todo, out=str(out))
        for s, image in zip(todo, np.load(out)):
            self.scored[setting_key(s)] = (s, scores(image[self.hit].astype(np.float64) / 255.0, self.truth))

    def best(self) -> tuple[dict, dict]:
        return min(self.scored.values(), key=lambda item: item[1]["balanced"])

    def run(self, step: float = 1.6, rounds: int = 8) -> tuple[dict, dict]:
        grid = [dict(numsamples=PANDA_MAX_SAMPLES, **dict(zip(PANDA_GRID, values)))
                for values in itertools.product(*PANDA_GRID.values())]
        self.score([PANDA_DEFAULTS] + grid)
        best = self.best()
        for _ in range(rounds):  # coordinate refinement: each parameter up and down by `step`
            s = best[0]
            neighbours = [{**s, k: s[k] * f} for k in PANDA_GRID for f in (step, 1 / step)]
            neighbours += [{**s, "numsamples": s["numsamples"] + d} for d in (-4, 4)]
            self.score(neighbours)
            new = self.best()
            if new[1]["balanced"] >= best[1]["balanced"]:
                step = math.sqrt(step)
                if step < 1.1:
                    break
            best = new
        return best

    def image(self, setting: dict) -> np.ndarray:
        out = self.tmp / "panda_one.npy"
        self.worker.request("ao", settings=[setting], out=str(out))
        return np.load(out)[0].astype(np.float64) / 255.0


def panda_frames(worker: PandaWorker, filters: dict[str, tuple[str, dict]], repeats: int, gpu_timing: bool,
                 rounds: int = 2) -> dict[str, Samples]:
    """Panda's frame time per filter configuration, in ``rounds`` interleaved blocks."""
    times = {name: Samples() for name in filters}
    for r in range(rounds):
        count = repeats // rounds + (r < repeats % rounds)
        for name, (kind, params) in filters.items():
            if not count:
                continue
            reply = worker.request("time", filter=kind, params=params, repeats=count, warmup=1)
            times[name].values += reply["gpu" if gpu_timing else "wall"]
    return times


def difference(a: Samples, b: Samples) -> tuple[float, float]:
    """What a filter adds to a frame: the difference of the medians and of the fastest frames."""
    return a.median - b.median, a.min - b.min


# -- the run -----------------------------------------------------------------------------------

def parse_size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def world_radius_in_panda_units(session: Session, hit: np.ndarray, camera) -> str:
    """What 0.5 world units are, at the median view distance, in Panda's AO units."""
    z = float(np.median(-session.render("position")[..., 2][hit]))
    n, f = camera.near, camera.far
    depth = RADIUS * f * n / ((f - n) * z * z)  # d(window depth)/dz times the radius
    uv = RADIUS / (2 * z * math.tan(math.radians(camera.fov) / 2))  # of the image height
    return (f"at the median view distance ({z:.1f} units) a {RADIUS} world radius is {uv:.3f} of the image height "
            f"(Panda's radius scales uv offsets) and a depth-buffer difference of {depth:.1e} (Panda's strength "
            f"and falloff are depth-buffer differences; near {n:g}, far {f:g} as MRE's camera)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="480x270", help="the size of the scored ambient-occlusion comparison")
    ap.add_argument("--timing-sizes", default="480x270,1920x1080")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rays", type=int, default=256, help="ground-truth rays a pixel")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    size = parse_size(args.size)
    timing_sizes = [parse_size(s) for s in args.timing_sizes.split(",") if s]
    started, load_at_start = time.perf_counter(), os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sessions, hit, truth = prepare("demo", size, RADIUS, args.rays, tmp)
        session = sessions[True]  # SSAO with FillFront's back faces linked, as the shipped patches wire it
        info = machine_info(session.gpu)
        nvidia = "nvidia" in session.gpu.vendor.lower()
        scene_file = tmp / "scene.npz"
        camera = session.value("cam.camera")[0]
        peer = export_scene(session.value("scene/objects.scene")[0], camera, scene_file, SUN)
        grid = mre_ssao_grid(sessions, hit, truth, args.repeats)
        sessions[False].close()
        report = Report(size, timing_sizes, args, peer.triangles, session.gpu.timer_kind)
        report.mre_renderer = session.gpu.renderer
        report.mre_grid = grid
        report.notes_ao.append(world_radius_in_panda_units(session, hit, camera))
        run_panda(report, scene_file, hit, truth, tmp, nvidia)
        matched = report.matched_row()
        report.mre_images = {"defaults": mre_ao_image(session, next(r for r in grid if r["default"])["pins"])}
        if matched is not None:
            report.mre_images["matched"] = mre_ao_image(session, matched["pins"])
        report.truth_image = np.ones(hit.shape)
        report.truth_image[hit] = truth
        report.hit = hit
        session.close()
        held_out(report, tmp)
        for s in timing_sizes:
            report.front[s] = mre_front(s, args.repeats)
            if s != size:  # at the scored size the grid's own times serve
                pins = [next(r for r in grid if r["default"])["pins"]] + ([matched["pins"]] if matched else [])
                report.ssao_at[s] = ssao_times(s, pins, args.repeats)
            try:
                report.pyrender[s] = pyrender_times(scene_file, s, args.repeats)
            except PeerUnavailable as exc:
                report.pyrender[s] = str(exc)
    report.elapsed = time.perf_counter() - started
    report.load = (load_at_start, os.getloadavg()[0])
    name = f"peers-{machine_tag(info)}"
    write_report(name, report.tables(), info, args.out)
    report.plot(Path(args.out) / f"{name}.png")


def run_panda(report: "Report", scene_file: Path, hit, truth, tmp: Path, nvidia: bool) -> None:
    """Everything Panda3D does: the AO search at the scored size, frame times at every timing size.
    Where NVIDIA's GLX library cannot drive the Xvfb display, the run retries with the default one
    (Mesa) and says so: the errors still count, the times then do not."""
    sizes = [report.size] + [s for s in report.timing_sizes if s != report.size]  # the search first
    try:
        with xvfb(max(s[0] for s in sizes), max(s[1] for s in sizes)) as display:
            for s in sizes:
                try:
                    worker = PandaWorker(scene_file, s, display, nvidia)
                except PeerUnavailable as exc:
                    if not nvidia:
                        raise
                    report.notes_panda.append(f"NVIDIA's GLX library failed on Xvfb ({exc}); Panda3D ran on the "
                                              "default GLX library instead")
                    nvidia = False
                    worker = PandaWorker(scene_file, s, display, nvidia)
                report.panda_nvidia = nvidia
                try:
                    panda_at_size(report, worker, s, hit, truth, tmp)
                finally:
                    worker.close()
    except PeerUnavailable as exc:
        report.panda_problem = str(exc)


def panda_at_size(report: "Report", worker: PandaWorker, s, hit, truth, tmp: Path) -> None:
    info = worker.request("info")
    report.panda_info = info
    gpu_timing = not is_software(info["renderer"])
    report.panda_timing = "gpu-query" if gpu_timing else "wall-finish"
    if s == report.size:
        cover = tmp / "coverage.npy"
        worker.request("coverage", out=str(cover))
        report.coverage_mismatch = int((np.load(cover).astype(bool) != hit).sum())
        search = PandaSearch(worker, hit, truth, tmp)
        if (search.image(PANDA_DEFAULTS)[hit] == 1.0).all():
            raise PeerUnavailable("Panda3D's AO filter left the frame unchanged (its Cg shaders did not run)")
        report.panda_best = search.run()
        report.panda_default = search.scored[setting_key(PANDA_DEFAULTS)]
        report.panda_scored = search.scored
        report.panda_image = search.image(report.panda_best[0])
    filters = {"none": ("none", {}), "ao_default": ("ao", PANDA_DEFAULTS), "ao_best": ("ao", report.panda_best[0]),
               "bloom": ("bloom", {})}
    report.panda_frames[s] = panda_frames(worker, filters, report.args.repeats, gpu_timing)


def held_out(report: "Report", tmp: Path) -> None:
    """The settings chosen on the demo scene (Panda's best, MRE's defaults and matched configuration)
    scored and timed on a scene neither was tuned on (bench_ssao.py's held-out scene)."""
    write_meshes(tmp)
    sessions, hit, truth = prepare(HELD_OUT, report.size, RADIUS, report.args.rays, tmp)
    session = sessions[True]
    sessions[False].close()
    try:
        matched = report.matched_row()
        chosen = [("MRE SSAO, defaults", next(r for r in report.mre_grid if r["default"])["pins"])]
        if matched:
            chosen.append(("MRE SSAO, matched on the demo scene", matched["pins"]))
        for label, pins in chosen:
            ao = mre_ao_image(session, pins)[hit].astype(np.float64)
            times = node_times(session, "ssao", ("ao",), report.args.repeats, warmup=1)
            report.held.append((label, _mre_label(pins), times.median, times.min, scores(ao, truth)))
        if not report.panda_best:
            return
        scene_node = "scene/objects" if "scene/objects" in session.scheduler.states else "scene"
        scene_file = tmp / "held_out.npz"
        export_scene(session.value(f"{scene_node}.scene")[0], session.value("cam.camera")[0], scene_file, SUN)
    finally:
        session.close()
    w, h = report.size
    try:
        with xvfb(w, h) as display:
            worker = PandaWorker(scene_file, report.size, display, report.panda_nvidia)
            try:
                cover = tmp / "held_coverage.npy"
                worker.request("coverage", out=str(cover))
                report.held_mismatch = int((np.load(cover).astype(bool) != hit).sum())
                search = PandaSearch(worker, hit, truth, tmp)
                frames = panda_frames(worker, {"none": ("none", {}), "default": ("ao", PANDA_DEFAULTS),
                                               "best": ("ao", report.panda_best[0])}, report.args.repeats,
                                      report.panda_timing == "gpu-query")
                for label, setting, key in (("Panda3D CommonFilters AO, defaults", PANDA_DEFAULTS, "default"),
                                            ("Panda3D CommonFilters AO, best setting of the demo scene",
                                             report.panda_best[0], "best")):
                    image = search.image(setting)
                    report.held.insert(0 if key == "default" else 1, (
                        label, _panda_label(setting), *difference(frames[key], frames["none"]),
                        scores(image[hit], truth)))
            finally:
                worker.close()
    except PeerUnavailable as exc:
        report.notes_panda.append(f"held-out scene: Panda3D did not run ({exc})")


class Report:
    """What the run measured, and its tables."""

    def __init__(self, size, timing_sizes, args, triangles: int, timer_kind: str):
        self.size, self.timing_sizes, self.args = size, timing_sizes, args
        self.triangles, self.timer_kind = triangles, timer_kind
        self.mre_grid: list[dict] = []
        self.front: dict = {}
        self.ssao_at: dict = {}
        self.pyrender: dict = {}
        self.panda_frames: dict = {}
        self.panda_problem: str | None = None
        self.panda_info: dict = {}
        self.panda_timing = "?"
        self.panda_best = self.panda_default = None
        self.panda_scored: dict = {}
        self.coverage_mismatch = -1
        self.notes_ao: list[str] = []
        self.notes_panda: list[str] = []
        self.hit = self.truth_image = self.panda_image = None
        self.mre_images: dict[str, np.ndarray] = {}
        self.mre_renderer = "?"
        self.held: list[tuple] = []  # (renderer, setting, ms median, ms min, scores) on the held-out scene
        self.held_mismatch = -1
        self.panda_nvidia = False  # whether Panda3D ran on NVIDIA's GLX library
        self.load = (float("nan"), float("nan"))
        self.elapsed = 0.0

    def panda_ao_cost(self, s) -> tuple[float, float] | None:
        frames = self.panda_frames.get(s)
        return difference(frames["ao_best"], frames["none"]) if frames else None

    def matched_row(self) -> dict | None:
        """The most accurate MRE configuration not slower than Panda's AO, both by their fastest repeat
        (the least disturbed where other work shares the machine, as bench_ssao.py's fronts)."""
        cost = self.panda_ao_cost(self.size)
        if cost is None:
            return None
        fits = [r for r in self.mre_grid if r["times"].min <= cost[1]]
        return min(fits, key=lambda r: r["scores"]["balanced"]) if fits else None

    # -- tables ------------------------------------------------------------------------------
    def tables(self) -> list[Table]:
        return [self.front_table(), self.ao_table(), self.held_table(), self.ao_time_table(), self.bloom_table(),
                self.search_table()]

    def _panda_missing_row(self, table: Table, what: str) -> None:
        table.add(*(["all", f"Panda3D {what}: skipped ({self.panda_problem})"] + ["-"] * (len(table.columns) - 2)))

    def front_table(self) -> Table:
        table = Table(f"Front pass: demo scene ({self.triangles} triangles), median of {self.args.repeats}",
                      ["size", "renderer", "median ms", "min ms", "max ms", "timing", "x FillFront MRT"])
        for s in self.timing_sizes:
            f = self.front[s]
            rows = [("MRE FillFront, MRT (colour, position, normal, depth)", f["mrt"], self.timer_kind),
                    ("MRE FillFront, colour (+ depth)", f["color"], self.timer_kind),
                    ("MRE FillFront, depth only", f["depth"], self.timer_kind),
                    ("MRE FillFront + colour read-back (float32)", f["readback"], "wall-finish"),
                    ("MRE FillFront + colour + depth read-back (float32; like pyrender colour)", f["readback_cd"],
                     "wall-finish"),
                    ("MRE FillFront + colour + depth read-back (native: half colour, float depth)",
                     f["readback_cd_native"], "wall-finish")]
            py = self.pyrender.get(s)
            if isinstance(py, dict):
                rows += [("pyrender colour (4x MSAA; reads colour + depth back)", Samples(py["color"]), "wall"),
                         ("pyrender depth only (reads depth back)", Samples(py["depth"]), "wall")]
            panda = self.panda_frames.get(s)
            if panda:
                rows.append(("Panda3D frame, no filter (white, unlit; no read-back)", panda["none"], self.panda_timing))
            for label, t, kind in rows:
                table.add(f"{s[0]}x{s[1]}", label, t.median, t.min, t.max, kind, t.median / f["mrt"].median)
            if isinstance(py, str):
                table.add(f"{s[0]}x{s[1]}", f"pyrender: skipped ({py})", "-", "-", "-", "-", "-")
        if self.panda_problem:
            self._panda_missing_row(table, "frame")
        table.notes.append(self.renderers_note())
        table.notes.append("like for like: the 'read-back' rows time MRE as pyrender is timed (wall clock from glFinish "
                           "to the pixels in NumPy, render included); the other MRE rows are GPU time without a "
                           "read-back. pyrender always renders 4x MSAA, MRE single-sampled (FXAA does its "
                           "anti-aliasing later in the pipeline)")
        table.notes.append("MRE rows are the FillFront node as the scheduler times it (PhongDirectional_MRT); "
                           "pyrender's render() always includes its read-back (colour: 4x MSAA resolve, then colour "
                           "and depth read back; depth only: depth read back), timed by wall clock in its own "
                           "process and EGL context; pyrender shades with its metallic-roughness shader")
        return table

    def renderers_note(self) -> str:
        py = next((v for v in self.pyrender.values() if isinstance(v, dict)), None)
        panda = self.panda_info.get("renderer") if self.panda_info else None
        return (f"GL renderers: MRE {self.mre_renderer} (EGL); pyrender {py['renderer'] if py else '-'} (EGL); "
                f"Panda3D {panda or '-'} (GLX on Xvfb, {self.panda_info.get('window', '-')} window)")

    def _score_cells(self, s: dict) -> list:
        return [s["occ_bias"], s["occ_rmse"], s["open_bias"], s["open_rmse"], s["balanced"], s["rmse"]]

    def ao_table(self) -> Table:
        w, h = self.size
        table = Table(f"Ambient occlusion at {w}x{h} against ray-traced AO ({self.args.rays} rays a pixel, radius "
                      f"{RADIUS} world units, cosine-weighted)",
                      ["renderer", "setting", "ms (median)", "ms (min)", "occluded bias", "occluded RMSE", "open bias",
                       "open RMSE", "balanced", "RMSE"])
        cost = self.panda_ao_cost(self.size)
        if self.panda_best:
            frames = self.panda_frames[self.size]
            table.add("Panda3D CommonFilters AO, defaults", _panda_label(self.panda_default[0]),
                      *difference(frames["ao_default"], frames["none"]), *self._score_cells(self.panda_default[1]))
            table.add("Panda3D CommonFilters AO, best setting found", _panda_label(self.panda_best[0]), *cost,
                      *self._score_cells(self.panda_best[1]))
        else:
            self._panda_missing_row(table, "AO")
        default = next(r for r in self.mre_grid if r["default"])
        table.add("MRE SSAO, defaults", _mre_label(default["pins"]), default["times"].median, default["times"].min,
                  *self._score_cells(default["scores"]))
        matched = self.matched_row()
        if matched:
            table.add("MRE SSAO at matched time (most accurate not slower than Panda's AO)",
                      _mre_label(matched["pins"]),
                      matched["times"].median, matched["times"].min, *self._score_cells(matched["scores"]))
        elif cost is not None:
            table.add("MRE SSAO at matched time: no configuration as fast as Panda's AO", "-", *cost, *["-"] * 6)
        best = min(self.mre_grid, key=lambda r: r["scores"]["balanced"])
        table.add("MRE SSAO, most accurate of the grid", _mre_label(best["pins"]), best["times"].median,
                  best["times"].min, *self._score_cells(best["scores"]))
        occluded = int((self.truth_image[self.hit] < OCCLUDED).sum())
        table.notes += [
            f"scored on the {int(self.hit.sum())} pixels MRE's FillFront covers ({occluded} occluded: ray-traced AO < "
            f"{OCCLUDED}); balanced = sqrt((occluded RMSE^2 + open RMSE^2) / 2), the measure every choice here is made "
            "on",
            f"ms: Panda3D's AO cost is its frame with the filter minus without ({self.panda_timing}; medians and "
            f"fastest frames of {self.args.repeats}); MRE's is the SSAO node ({self.timer_kind}, {self.args.repeats} "
            "repeats, round robin over bench_ssao.py's grid); neither includes the front pass; matched time compares "
            "the fastest repeats (the least disturbed where other work shares the machine)",
            "Panda3D's frame is read back in 8 bits (its AO factor quantised to 1/255); drawn white and unlit through "
            "the shader generator, whose normal bitplane the filter reads; its drawn pixels differ from FillFront's in "
            f"{self.coverage_mismatch} pixels (same camera: y-up turned z-up on scene and camera alike, same vertical "
            "fov, aspect, near and far)",
        ] + self.notes_ao
        if self.coverage_mismatch > 0.005 * self.hit.size:
            table.notes.append("WARNING: Panda3D's view does not match FillFront's (see the pixel count above): its "
                               "errors are not meaningful")
        return table

    def held_table(self) -> Table:
        w, h = self.size
        table = Table(f"Ambient occlusion on the held-out scene ({HELD_OUT}) at {w}x{h}: the settings chosen on the "
                      "demo scene, against ray-traced AO",
                      ["renderer", "setting", "ms (median)", "ms (min)", "occluded bias", "occluded RMSE", "open bias",
                       "open RMSE", "balanced", "RMSE"])
        for label, setting, median, fastest, sc in self.held:
            table.add(label, setting, median, fastest, *self._score_cells(sc))
        if self.panda_problem:
            self._panda_missing_row(table, "AO")
        table.notes.append(f"neither renderer was tuned on this scene: Panda's setting is the best of its search on the "
                           f"demo scene, MRE's matched configuration the one chosen there, MRE's defaults were tuned on "
                           f"bench_ssao.py's other scenes; timed and scored as above; Panda's drawn pixels differ from "
                           f"FillFront's in {self.held_mismatch} pixels")
        return table

    def ao_time_table(self) -> Table:
        table = Table(f"Ambient occlusion: time by size, median of {self.args.repeats}",
                      ["size", "what", "ms (median)", "ms (min)", "timing"])
        matched = self.matched_row()
        for s in self.timing_sizes:
            frames = self.panda_frames.get(s)
            label = f"{s[0]}x{s[1]}"
            if frames:
                for name, what in (("none", "Panda3D frame, no filter"),
                                   ("ao_best", "Panda3D frame, AO (best setting)"),
                                   ("ao_default", "Panda3D frame, AO (defaults)")):
                    table.add(label, what, frames[name].median, frames[name].min, self.panda_timing)
                table.add(label, "Panda3D AO cost (best setting): the difference",
                          *difference(frames["ao_best"], frames["none"]), self.panda_timing)
            ssao = self.ssao_at.get(s) or [next(r for r in self.mre_grid if r["default"])["times"]] + \
                ([matched["times"]] if matched else [])
            table.add(label, "MRE SSAO, defaults", ssao[0].median, ssao[0].min, self.timer_kind)
            if matched and len(ssao) > 1:
                table.add(label, f"MRE SSAO, matched at {self.size[0]}x{self.size[1]} ({_mre_label(matched['pins'])})",
                          ssao[1].median, ssao[1].min, self.timer_kind)
        if self.panda_problem:
            self._panda_missing_row(table, "AO")
        table.notes.append(f"the matched configuration is chosen at {self.size[0]}x{self.size[1]}, where the error is "
                           "scored (the MRE rows there are the grid's own times); at other sizes the times only")
        return table

    def bloom_table(self) -> Table:
        table = Table(f"Bloom: Panda3D setBloom against MRE Glare, median of {self.args.repeats}",
                      ["size", "what", "ms (median)", "ms (min)", "timing"])
        for s in self.timing_sizes:
            label = f"{s[0]}x{s[1]}"
            frames = self.panda_frames.get(s)
            if frames:
                table.add(label, "Panda3D frame, bloom (defaults: medium, quarter resolution)", frames["bloom"].median,
                          frames["bloom"].min, self.panda_timing)
                table.add(label, "Panda3D bloom cost: frame with bloom minus without",
                          *difference(frames["bloom"], frames["none"]), self.panda_timing)
            f = self.front[s]
            table.add(label, "MRE Glare, defaults (bloom + 4 streaks, quarter resolution)", f["glare"].median,
                      f["glare"].min, self.timer_kind)
            table.add(label, "MRE Glare, bloom only (streaks 0)", f["bloom"].median, f["bloom"].min, self.timer_kind)
        if self.panda_problem:
            self._panda_missing_row(table, "bloom")
        table.notes.append("no error row: Panda's bloom is a display-referred effect (its input clamped to 0..1, an "
                           "8-bit target, a fixed blur kernel, composited by a screen blend) with no parameter meaning "
                           "a physical spread, so there is no reference both are trying to reach; Glare is scored "
                           "against its own ideal in bench_glare.py")
        table.notes.append("MRE Glare runs on FillFront's lit HDR colour, Panda's bloom on its white unlit frame: both "
                           "run a fixed set of passes whose cost does not depend on the picture")
        return table

    def search_table(self) -> Table:
        table = Table("Panda3D AO settings: the 8 best of the search",
                      ["numsamples", "radius", "amount", "strength", "falloff", "occluded bias", "occluded RMSE",
                       "open RMSE", "balanced"])
        for s, sc in sorted(self.panda_scored.values(), key=lambda item: item[1]["balanced"])[:8]:
            table.add(int(s["numsamples"]), s["radius"], s["amount"], s["strength"], s["falloff"], sc["occ_bias"],
                      sc["occ_rmse"], sc["open_rmse"], sc["balanced"])
        grid = " x ".join(f"{k} {v}" for k, v in PANDA_GRID.items())
        table.notes += [
            f"searched: Panda's defaults, the grid {grid} at 16 samples (falloff below strength), then a coordinate "
            f"refinement from the best (each parameter times and divided by 1.6, then by its square root; numsamples "
            f"+-4, at most 16): {len(self.panda_scored)} settings scored",
            f"Panda3D GL: {self.panda_info.get('renderer', '?')} {self.panda_info.get('version', '')} "
            f"({self.panda_info.get('window', '?')} window on Xvfb, GLX)" if self.panda_info else
            f"Panda3D: {self.panda_problem}",
            f"the whole run took {self.elapsed:.0f} s; load average {self.load[0]:.1f} at its start and "
            f"{self.load[1]:.1f} at its end on {os.cpu_count()} cores (other work on the machine moves medians)",
        ] + self.notes_panda
        if self.panda_info and is_software(self.panda_info.get("renderer", "")) and self.timer_kind == "gpu-query":
            table.notes.append("Panda3D ran on a software renderer while MRE ran on the GPU: its times are not "
                               "comparable here, its errors are")
        return table

    def plot(self, path: Path) -> None:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("matplotlib not installed: no picture")
            return
        panels = [(f"ray-traced AO ({self.args.rays} rays)", self.truth_image)]
        if self.panda_best:
            panels.append((f"Panda3D AO, best setting ({self.panda_best[1]['balanced']:.3f})", self.panda_image))
        matched = self.matched_row()
        if matched:
            panels.append((f"MRE SSAO at matched time ({matched['scores']['balanced']:.3f})",
                           self.mre_images["matched"]))
        default = next(r for r in self.mre_grid if r["default"])
        panels.append((f"MRE SSAO defaults ({default['scores']['balanced']:.3f})", self.mre_images["defaults"]))
        rows = math.ceil(len(panels) / 2)
        fig, axes = plt.subplots(rows, 2, figsize=(9, 2.8 * rows + 0.4), squeeze=False)
        for ax in axes.ravel()[len(panels):]:
            ax.axis("off")
        for ax, (title, image) in zip(axes.ravel(), panels):
            shown = np.where(self.hit, image, 1.0)
            ax.imshow(shown, cmap="gray", vmin=0, vmax=1)
            ax.set_title(title, fontsize=8)
            ax.axis("off")
        fig.suptitle("Ambient occlusion factor on the demo scene (balanced error against the ray-traced AO)",
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(f"wrote {path}")


def _panda_label(s: dict) -> str:
    return (f"numsamples {int(s['numsamples'])}, radius {s['radius']:.3g}, amount {s['amount']:.3g}, "
            f"strength {s['strength']:.3g}, falloff {s['falloff']:.3g}")


def _mre_label(pins: dict) -> str:
    counts = (pins["samples"], pins["sample_steps"]) if pins["technique"] == "hemisphere" else \
        (pins["directions"], pins["steps"])
    blur = "blur" if pins["blur"] else "no blur"
    return f"{pins['technique']} {counts[0]} x {counts[1]}, {pins['resolution']}, {blur}"


if __name__ == "__main__":
    main()
