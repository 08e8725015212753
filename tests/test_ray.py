"""Sequences on Ray (mre_graph.distributed): the same files as a serial run, state carried
exactly or within the preroll bound, workers that die, --resume.

Ray tests run a local instance (``ray.init(num_cpus=2)``) with CPU workers on llvmpipe at
48x27, passes as compute shaders (either mode renders the same bytes run after run:
tests/test_engine.py checks that).
"""
from __future__ import annotations

import logging
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mre_graph.distributed import Cluster, Fault, preroll_bound, render_sequence
from mre_graph.distributed.chunks import default_chunk, share, split
from mre_graph.output.writers import output_files
from mre_graph.distributed.feedback import exact_loops, frontier, solve
from mre_graph.distributed.worker import EGL_DEVICE_VARIABLE, egl_device
from mre_graph.errors import MreError
from mre_graph.files import atomic_group
from mre_graph.frames import FramePipeline
from mre_graph.gl.textures import Texture
from mre_graph.nodes.luminance import adapt, adaptation_rate
from mre_graph.resources import resource_dir
from mre_graph.session import Session
from mre_graph.output.writers import write_files

from helpers import assert_one_line_error, mre_command

ORBIT = resource_dir("patches") / "mre_orbit.yaml"
SIZE = (48, 27)
FRAMES = range(24)
ADAPT, LAST = "engine/tonemap/adapt", "engine/tonemap/last"
COUNTER = """
mre: 1
nodes:
  add: {type: Math, op: add, b: 1}
  last: {type: FrameDelay, initial: 0}
  out: {type: Value}
links:
  - last.output -> add.a
  - add.output -> last.input
outputs:
  count: add.output
"""


def files(folder: Path) -> dict[str, bytes]:
    """Every entry of a folder (hidden temporaries included) and its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The serial run: `mre render` writes the folder; a session records each frame's
    Luminance target and adapted value."""
    folder = tmp_path_factory.mktemp("serial")
    subprocess.run(mre_command() + ["render", str(ORBIT), "--size", "48x27", "--frames", "24", "-o",
                                    str(folder / "f.png"), "--pass-mode", "compute", "-q"], check=True, timeout=300)
    targets, values = [], []
    with Session.open(ORBIT, size=SIZE, pass_mode="compute") as session:
        for frame in FRAMES:
            session.render("image", frame)
            targets.append(session.value("engine/tonemap/split.x")[0])
            values.append(session.value(f"{ADAPT}.output")[0])
    return folder, targets, values


# -- the engine's part: Session.set_delayed, NODE.PIN requests, the serial solve ---------------
def test_set_delayed_sets_what_a_frame_delay_outputs_next(open_text):
    s = open_text(COUNTER)
    assert [s.render("count", f) for f in range(3)] == [1.0, 2.0, 3.0]
    s.set_delayed("last", [10.0])
    assert s.render("count", 3) == 11.0
    s.set_delayed("last", None)  # forgotten: the next frame is a first frame
    assert s.render("count", 4) == 1.0
    with pytest.raises(MreError, match="only a FrameDelay carries state"):
        s.set_delayed("add", [1.0])
    with pytest.raises(MreError, match="no node 'nope'"):
        s.set_delayed("nope", [1.0])


def test_any_node_output_can_be_requested_as_node_pin(open_text):
    s = open_text(COUNTER)
    assert s.render("last.output", 0) == 0.0 and s.render("add.output", 1) == 2.0
    with pytest.raises(MreError, match="no output 'add.nope'"):
        s.render("add.nope")


def test_the_serial_solve_gives_the_serial_values_bit_for_bit(serial):
    """First pass (each frame's Adaptation inputs, state on its first frame), then the
    recurrence by the node's own code: == the adapted values a serial run computed."""
    _, _, values = serial
    with Session.open(ORBIT, size=SIZE, pass_mode="compute") as session:
        plan = session.scheduler.plan(("image",))
        loops = exact_loops(session.graph, plan)
        assert [(lp.delay, lp.update) for lp in loops] == [(LAST, ADAPT)]
        inputs = {}
        for frame in reversed(FRAMES):  # any order: each frame's inputs stand alone
            session.set_delayed(LAST, None)
            inputs[frame], _ = session.scheduler.input_spreads([ADAPT], frame)
        injected, solved = solve(session.graph, plan, loops, inputs, FRAMES)
    assert [solved[f][ADAPT][0] for f in FRAMES] == values
    assert injected[0][LAST] is None and all(injected[f][LAST] == [values[f - 1]] for f in FRAMES[1:])


def test_held_outputs_leave_only_the_state_dependent_part_to_render(serial, tmp_path):
    """Exact mode's two phases on one session: the first evaluates a frame up to the
    Adaptation's inputs and holds the frontier (what the tone mapping reads); the second, with
    the state injected and the frontier pinned, runs only the FrameDelay, the Adaptation, the
    tone map and FXAA, and gives the serial run's pixels. Held textures go back to the pool."""
    folder, _, values = serial
    with Session.open(ORBIT, size=SIZE, pass_mode="compute") as session:
        plan = session.scheduler.plan(("image",))
        keep = tuple(frontier(session.graph, plan))
        assert set(keep) == {"engine/tonemap/split.x", "engine/glare.output", "engine/exposure.output",
                             "engine/vignette.output"}
        for frame in (7, 3):
            session.set_delayed(LAST, None)
            _, kept = session.scheduler.input_spreads([ADAPT], frame, keep)
            live = session.scheduler.pool.live_bytes
            pinned = {}
            for name, spread in kept.items():
                node, _, pin = name.rpartition(".")
                pinned.setdefault(node, {})[pin] = spread
            session.set_delayed(LAST, [values[frame - 1]])
            with FramePipeline(session, ("image",), read="8bit", depth=1) as pipeline:  # as a worker reads
                result, = pipeline.submit(frame, pinned=pinned)
            assert session.stats.ran == [LAST, ADAPT, "engine/tonemap/tone", "engine/fxaa"]
            path = tmp_path / f"pinned_{frame}.png"
            with atomic_group() as group:  # as mre render writes a sequence's frames: level 1
                write_files(output_files(result.images["image"], path, "image"), group, frame, png_level=1)
            assert path.read_bytes() == (folder / f"f_{frame:04d}.png").read_bytes()
            for spread in kept.values():
                for v in spread:
                    if isinstance(v, Texture):
                        v.release()
            assert session.scheduler.pool.live_bytes < live


def test_exact_mode_refuses_a_texture_feedback_naming_the_node(mre):
    result = mre("render", resource_dir("patches") / "luminance_gpu.yaml", "--frames", "3", "--ray", "-o", "x.png")
    err = assert_one_line_error(result, "luminance_gpu.yaml:", "node 'last'", "carries a texture", "preroll")
    assert "Traceback" not in err


def test_preroll_bound_holds_on_random_targets():
    """Serial against restarted-K-frames-early on random (log-uniform, adversarial) targets
    and speeds: the difference obeys the bound at every frame, and the bound is not loose by
    more than the spread."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        up, down = rng.uniform(0.0, 20.0, 2)
        dt, lo, hi = 1 / rng.choice([24, 30, 120]), 1e-3, 1e4
        targets = np.exp(rng.uniform(-8, 8, 60))
        start, k = int(rng.integers(0, 40)), int(rng.integers(0, 20))
        ru, rd = adaptation_rate(up, dt), adaptation_rate(down, dt)
        serial, prev = [], -1.0
        for t in targets:
            prev = adapt(t, prev, ru, rd, lo, hi)
            serial.append(prev)
        w0 = max(0, start - k)
        prev = -1.0
        spread = float(np.ptp(np.clip(targets[:w0 + 1], lo, hi)))
        for f in range(w0, len(targets)):
            prev = adapt(targets[f], prev, ru, rd, lo, hi)
            spread = max(spread, float(np.ptp(np.clip(targets[:f + 1], lo, hi))))
            bound = preroll_bound(up, down, dt, f - w0, spread)
            assert abs(prev - serial[f]) <= bound * (1 + 1e-9) + 1e-12 * hi
            if w0 == 0:
                assert prev == serial[f]


def test_chunks_and_shares():
    assert [list(c) for c in split(range(3, 10), 3)] == [[3, 4, 5], [6, 7, 8], [9]]
    assert default_chunk(24, 2, preroll=False) == 3 and default_chunk(24, 2, preroll=True) == 12
    assert default_chunk(10_000, 8, preroll=False) == 16  # what a worker holds stays bounded
    assert share(16, 1, 4).num_gpus == 0.25 and share(16, 1, None).workers == 1
    assert share(64, 8, 12).num_gpus == 0.5  # two a GPU: all twelve fit at once
    cpu = share(2, 0, None)
    assert (cpu.workers, cpu.num_cpus, cpu.num_gpus, cpu.threads) == (2, 1.0, 0.0, 1)
    assert share(2, 0, 4).num_cpus == 0.5


def test_egl_device_follows_ray_gpu_ids(monkeypatch):
    monkeypatch.delenv(EGL_DEVICE_VARIABLE, raising=False)
    assert egl_device([]) is None and egl_device([3]) == 3 and egl_device(["2"]) == 2
    monkeypatch.setenv(EGL_DEVICE_VARIABLE, "1")
    assert egl_device([3]) == 1


def test_create_context_takes_an_egl_device_index():
    """In a process of its own: a second context made current here would leave the tests'
    shared one without a current context (one process renders on one device)."""
    code = textwrap.dedent("""
        from mre_graph.errors import MreError
        from mre_graph.session import get_gpu
        print(get_gpu("auto", 0).renderer)
        try:
            get_gpu("auto", 64)
        except MreError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    renderer, error = out.strip().splitlines()
    assert renderer and "on EGL device 64" in error and "found 1 devices" in error


# -- on Ray ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install '.[ray]'): Ray tests skipped")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    yield ray
    ray.shutdown()


@pytest.fixture
def ray_address(local_ray) -> str:
    """The module's own Ray instance, for the command line to join by address: ``--ray auto`` joins
    whichever instance the machine started last, which another process may stop while it runs."""
    return local_ray.get_runtime_context().gcs_address


def _render(tmp_path, name, **kwargs):
    folder = tmp_path / name
    folder.mkdir()
    report = render_sequence(ORBIT, FRAMES, folder / "f.png", size=SIZE, pass_mode="compute", **kwargs)
    return folder, report


@pytest.mark.parametrize("workers", [1, 2])
def test_exact_mode_equals_the_serial_run_bit_for_bit(local_ray, serial, tmp_path, workers, gpu):
    folder, report = _render(tmp_path, "ray", cluster=Cluster(workers=workers))
    assert files(folder) == files(serial[0])
    assert report.written == list(FRAMES) and report.mismatched == [] and len(report.workers) == workers
    assert [report.solved[f][ADAPT][0] for f in FRAMES] == serial[2]
    # each worker's session runs on this machine's renderer: llvmpipe here (no EGL device picked),
    # the GPU's own where Ray found one (the worker takes the EGL device of its share)
    gpus = local_ray.cluster_resources().get("GPU", 0)
    assert all(w["renderer"] == gpu.renderer and (w["device"] is None) == (gpus == 0) for w in report.workers)


def test_preroll_mode_stays_within_its_bound(local_ray, serial, tmp_path):
    ref, targets, values = serial
    k, chunk = 2, 6
    folder, report = _render(tmp_path, "preroll", mode="preroll", preroll=k, cluster=Cluster(workers=2, chunk=chunk))
    assert report.written == list(FRAMES)
    adapted = [report.states[f][f"{ADAPT}.output"][0] for f in FRAMES]
    errors = []
    for f in FRAMES:
        w0 = max(0, (f // chunk) * chunk - k)
        spread = float(np.ptp(np.clip(targets[:f + 1], 1e-3, 1e4)))
        bound = preroll_bound(3.0, 1.5, 1 / 30, f - w0, spread)
        errors.append(abs(adapted[f] - values[f]))
        assert errors[-1] <= bound + 1e-12, (f, errors[-1], bound)
    assert adapted[:chunk] == values[:chunk] and max(errors) > 0  # the first chunk is serial; later ones not
    first = [f"f_{f:04d}.png" for f in range(chunk)]
    assert {n: b for n, b in files(folder).items() if n in first} == {n: files(ref)[n] for n in first}
    # a preroll reaching back to the range's start is the serial run again
    whole, _ = _render(tmp_path, "preroll_all", mode="preroll", preroll=len(FRAMES), cluster=Cluster(workers=2, chunk=12))
    assert files(whole) == files(ref)


def test_a_killed_worker_is_retried_and_nothing_is_lost(local_ray, serial, tmp_path):
    marker = tmp_path / "died"
    folder, report = _render(tmp_path, "ray", cluster=Cluster(workers=2, chunk=4),
                             fault=Fault(frame=9, marker=str(marker)))
    assert marker.exists()  # the worker did die, mid-frame, its temporary file written
    # two workers and the one restarted took part (the one killed may have written nothing: a
    # worker slow to start finds the first chunks taken)
    assert len(report.processes) == 3, report.processes
    assert files(folder) == files(serial[0])  # every frame, no temporary left, as the serial run


def test_resume_after_a_kill_finishes_the_set(local_ray, serial, tmp_path):
    marker = tmp_path / "died"
    folder = tmp_path / "ray"
    folder.mkdir()
    common = dict(size=SIZE, pass_mode="compute")
    with pytest.raises(MreError, match=r"frame \d+: its worker died and Ray's retries are used up") as info:
        render_sequence(ORBIT, FRAMES, folder / "f.png", cluster=Cluster(workers=2, chunk=4, retries=0),
                        fault=Fault(frame=9, marker=str(marker)), **common)
    assert info.value.codes == ["worker-lost"]
    kept = files(folder)
    assert kept and all(not n.startswith(".") for n in kept), list(kept)  # whole frames only
    assert all(kept[n] == files(serial[0])[n] for n in kept)
    report = render_sequence(ORBIT, FRAMES, folder / "f.png", cluster=Cluster(workers=2), resume=True, **common)
    assert sorted(report.skipped + report.written) == list(FRAMES) and len(report.skipped) == len(kept)
    assert files(folder) == files(serial[0])


def test_cli_resume_renders_missing_and_broken_frames(ray_address, serial, tmp_path, mre):
    """`mre render --ray auto --resume` on a folder with frames missing and one cut short: the
    command joins the running Ray, writes what is missing or unreadable, and the folder is the
    serial run's."""
    folder = tmp_path / "out"
    folder.mkdir()
    for name, data in files(serial[0]).items():
        (folder / name).write_bytes(data)
    for f in (0, 5, 6, 23):
        (folder / f"f_{f:04d}.png").unlink()
    (folder / "f_0011.png").write_bytes(files(serial[0])["f_0011.png"][:100])
    result = mre("render", ORBIT, "--size", "48x27", "--frames", "24", "-o", folder / "f.png", "--pass-mode",
                 "compute", "--resume", "--workers", "2", "--ray", ray_address)
    assert result.returncode == 0, result.stderr
    assert "wrote 5 frames of 1 output(s) on Ray" in result.stderr and "19 already there" in result.stderr
    assert files(folder) == files(serial[0])


def test_cli_ray_options_need_ray(mre):
    assert_one_line_error(mre("render", "--frames", "2", "--workers", "2"), "--workers needs --ray")
    assert_one_line_error(mre("render", "--frames", "2", "--ray", "--preroll", "3", "--ray-mode", "exact"),
                          "--preroll goes with --ray-mode preroll")


@pytest.mark.parametrize("suffix", [".mov", ".mp4"])
def test_cli_video_on_ray_is_the_serial_file_byte_for_byte(ray_address, tmp_path, mre, suffix):
    """`--ray` to a video: the workers send each frame's pixels back, the driver re-orders them
    (chunks of 3 on 2 workers finish out of order) and encodes them: the serial run's file,
    bit for bit, for the intra codec (ProRes) and for H.264."""
    pytest.importorskip("av", reason="video output needs PyAV: pip install '.[video]'")
    common = [ORBIT, "--size", "48x28", "--frames", "12", "--pass-mode", "compute"]
    serial = mre("render", *common, "-o", f"serial{suffix}")
    assert serial.returncode == 0, serial.stderr
    ray = mre("render", *common, "-o", f"ray{suffix}", "--workers", "2", "--chunk", "3", "--ray", ray_address)
    assert ray.returncode == 0, ray.stderr
    assert f"wrote ray{suffix} (12 frames, 48x28 at 30 fps" in ray.stderr and "on Ray (2 worker(s)" in ray.stderr
    assert (tmp_path / f"ray{suffix}").read_bytes() == (tmp_path / f"serial{suffix}").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"ray{suffix}", f"serial{suffix}"])


def test_cli_video_on_ray_refuses_resume(mre):
    assert_one_line_error(mre("render", "--frames", "2", "-o", "v.mp4", "--resume", "--ray"),
                          "--resume does not go with a video")
