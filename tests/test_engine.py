"""The whole engine (patches/mre.yaml): it renders, re-runs only what an edit touches, keeps
the shadow map while the camera moves, and its image looks finished (no clipped highlights,
anti-aliased edges)."""
from __future__ import annotations

import numpy as np
import pytest

from mre_graph.resources import resource_dir
from mre_graph.session import Session

PATCHES = resource_dir("patches")
LUMA = np.array([0.2126, 0.7152, 0.0722])


@pytest.fixture(scope="module")
def engine(gpu):
    with Session.open(PATCHES / "mre.yaml", size=(160, 90)) as session:
        yield session


def test_the_whole_pipeline_renders_every_step(engine):
    out = engine.render()
    assert set(out) >= {"image", "color", "position", "normal", "shadow_map", "ao", "lit", "fog", "dof", "glare",
                        "tonemap", "luminance"}
    for name, value in out.items():
        if isinstance(value, np.ndarray):
            assert np.all(np.isfinite(value)), name
    assert out["image"].shape == (90, 160, 4) and 0.05 < out["image"][..., :3].mean() < 0.9
    assert 0.0 < out["luminance"] < 100.0
    order = list(engine.graph.nodes)  # the seed's order: MRT, SSAO + cube map, fog, DoF, glare, tone map, FXAA
    position = {n: i for i, n in enumerate(order)}
    chain = ["front", "gi/light", "fog", "dof", "glare", "tonemap/tone", "fxaa"]
    plan = engine.scheduler.plan(("image",)).order
    assert [n for n in plan if n in chain] == chain and all(n in position for n in chain)


def test_a_tone_map_pin_reruns_only_the_tone_map_and_what_follows(gpu):
    # its own session: the module's shared one carries whatever frames other tests rendered on
    # this worker. Two frames first: the adaptation's second frame reads its first output
    # instead of the initial value, so it re-runs once before it is settled.
    with Session.open(PATCHES / "mre.yaml", size=(160, 90)) as engine:
        _tone_map_pin_reruns(engine)


def _tone_map_pin_reruns(engine):
    engine.render("image", frame=0)
    engine.render("image", frame=0)
    engine.set("exposure.value", 0.5)
    engine.render("image", frame=0)
    assert sorted(engine.stats.ran) == ["exposure", "fxaa", "tonemap/tone"]
    engine.set("tonemap.saturation", 1.1)  # a module's exposed pin
    engine.render("image", frame=0)
    assert sorted(engine.stats.ran) == ["fxaa", "tonemap/tone"]


def test_moving_the_camera_leaves_shadow_map_and_sky_clean(engine):
    engine.render("image", frame=0)
    engine.set("camera.position", [6.5, 4.0, 9.5])
    engine.render("image", frame=0)
    ran = set(engine.stats.ran)
    assert "camera" in ran and "front" in ran and "fxaa" in ran
    assert not ran & {"shadow/render", "shadow/blur", "sky", "scene/objects"}


def test_the_default_image_looks_finished(sessions, gpu):
    """Highlights roll off (no flat white area) and silhouettes are anti-aliased."""
    s = sessions.open(PATCHES / "mre.yaml", size=(320, 180))
    out = s.render(["image", "tonemap", "position"])
    image = np.clip(np.rint(out["image"][..., :3] * 255), 0, 255)
    assert np.all(image >= 255, axis=-1).sum() <= 4, "clipped highlights"
    geometry = out["position"][..., 3] > 0
    edge = np.zeros_like(geometry)
    edge[:, 1:] |= geometry[:, 1:] != geometry[:, :-1]
    edge[1:, :] |= geometry[1:, :] != geometry[:-1, :]
    assert edge.sum() > 200

    def step(img):  # the largest luma jump to a right or lower neighbour at silhouette pixels
        luma = img[..., :3] @ LUMA
        jump = np.zeros_like(luma)
        jump[:, :-1] = np.abs(luma[:, 1:] - luma[:, :-1])
        jump[:-1, :] = np.maximum(jump[:-1, :], np.abs(luma[1:, :] - luma[:-1, :]))
        return jump[edge]
    before, after = step(out["tonemap"]), step(out["image"])
    assert np.mean(after) < 0.85 * np.mean(before), (np.mean(before), np.mean(after))


def test_orbit_renders_the_shadow_map_once_and_adapts(sessions, gpu):
    s = sessions.open(PATCHES / "mre_orbit.yaml", size=(96, 54))
    values = []
    for frame in range(4):
        values.append(s.render(["image", "luminance"], frame=frame)["luminance"])
        ran = set(s.stats.ran)
        if frame == 0:
            assert {"engine/shadow/render", "engine/sky"} <= ran
        else:
            assert not ran & {"engine/shadow/render", "engine/shadow/blur", "engine/sky"}
            assert {"turn", "engine/camera", "engine/front", "engine/fxaa"} <= ran
    assert len(set(np.round(values, 9))) > 1  # the camera turns: the adapted luminance moves


@pytest.mark.parametrize("pass_mode", ["fragment", "compute"])
def test_a_sequence_renders_the_same_bytes_every_time(sessions, gpu, pass_mode):
    """Same patch, same frames: the same pixels, run after run, however the rasteriser's threads
    share the work (llvmpipe shades tiles on several threads; a shader whose result hangs on
    denormal floats, which not every thread keeps, differed from run to run)."""
    runs = []
    for _ in range(2):
        s = sessions.open(PATCHES / "mre_orbit.yaml", size=(48, 27), pass_mode=pass_mode)
        runs.append([s.render("image", frame=frame) for frame in range(6)])
    for frame, (a, b) in enumerate(zip(*runs)):
        assert np.array_equal(a, b), f"frame {frame} differs between two runs"


def test_the_two_luminance_paths_agree(sessions, gpu):
    images = {}
    for name in ("luminance_pipet", "luminance_gpu"):
        s = sessions.open(PATCHES / f"{name}.yaml", size=(96, 54))
        for frame in range(5):
            images[name] = s.render("image", frame=frame)
    np.testing.assert_allclose(images["luminance_pipet"], images["luminance_gpu"], atol=2e-3)


def test_dump_writes_the_step_by_step_sheet(mre, tmp_path):
    r = mre("render", PATCHES / "mre.yaml", "--size", "96x54", "--dump", "steps", "-o", "final.png")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "steps" / "steps.png").is_file() and (tmp_path / "steps" / "contact_sheet.png").is_file()
    names = {p.name.split("_", 1)[1] for p in (tmp_path / "steps").glob("*.exr")}
    assert {"front.color.exr", "front.position.exr", "front.normal.exr", "fxaa.output.exr"} <= names
