"""Fog against a float64 NumPy evaluation of the same formulas, on rendered and analytic G-buffers."""
from __future__ import annotations

import numpy as np
import pytest

from mre_graph.errors import NodeError
from mre_graph.imageio import write_exr
from mre_graph.resources import resource_dir

MODES = ["fragment", "compute"]
CAMERA = "position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38"
PINS = {
    "exp": "density: 0.08, start: 2.0, max_opacity: 0.9",
    "exp_height": "density: 0.4, height_falloff: 0.8, height_base: 0.5, start: 1.0",
    "exp_sun": "density: 0.06, sun_power: 6, sun_strength: 2.0",
}


def demo_patch(technique: str, pins: str, size=(96, 54), camera=CAMERA, background=True) -> str:
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  scene: {{type: DemoScene}}
  cam: {{type: Camera, {camera}}}
  sun: {{type: DirectionalLight, direction: [-0.45, -1, -0.35], intensity: 1.1}}
  front: {{type: FillFront, shader: PhongDirectional_MRT, background: [0.02, 0.025, 0.035]}}
  fog: {{type: Fog, technique: {technique}, fog_color: [0.5, 0.55, 0.6], fog_background: {str(background).lower()},
        {pins}}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - sun.light -> front.light
  - front.color -> fog.color
  - front.position -> fog.position
  - cam.camera -> fog.camera
  - sun.light -> fog.sun
outputs: {{image: fog.output, color: front.color, position: front.position}}
"""


# -- the float64 reference ------------------------------------------------------------------------

def parse_pins(text: str) -> dict:
    pins = {"density": 0.05, "start": 0.0, "height_falloff": 0.5, "height_base": 0.0, "sun_power": 8.0,
            "sun_strength": 1.0, "max_opacity": 1.0}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, value = item.split(":")
        pins[key.strip()] = float(value)
    return pins


def pixel_rays(cam, w: int, h: int) -> np.ndarray:
    """View-space unit rays through the pixel centres (top row first), float64."""
    p = cam.projection(w / h)
    x = ((np.arange(w) + 0.5) / w * 2 - 1 + p[0, 2]) / p[0, 0]
    y = ((np.arange(h)[::-1] + 0.5) / h * 2 - 1 + p[1, 2]) / p[1, 1]
    rays = np.stack(np.broadcast_arrays(x[None, :], y[:, None], -1.0), -1)
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


def optical_depth(technique, pins, cam, direction, dist):
    """tau of each ray from `start` to `dist` (inf: to infinity), straight from the definitions."""
    density, start = pins["density"], pins["start"]
    length = np.maximum(dist - start, 0.0)
    if technique != "exp_height":
        return density * length
    k = pins["height_falloff"]
    world = cam.world
    vy = direction @ world[1, :3]
    h_start = world[1, 3] - pins["height_base"] + start * vy
    a = k * vy
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        scale = density * np.exp(-k * h_start)
        finite = np.where(np.abs(a * length) < 1e-12, length, -np.expm1(-a * length) / np.where(a == 0, 1, a))
        to_infinity = np.where(a > 0, 1.0 / np.where(a > 0, a, 1), np.inf)
        integral = np.where(np.isinf(dist), to_infinity, finite)
        tau = scale * integral
    return np.where(length == 0, 0.0, tau)


def fog_reference(technique, pins, cam, color, position, fog_color, sun=None, background=True):
    """The fogged colour in float64 (from the float32 buffers the shader reads); its alpha (coverage)
    composited as the fog laid over the pixel."""
    h, w = color.shape[:2]
    color, position = color.astype(np.float64), position.astype(np.float64)
    geometry = position[..., 3] > 0
    dist = np.where(geometry, np.linalg.norm(position[..., :3], axis=-1), np.inf)
    rays = pixel_rays(cam, w, h)
    direction = np.where(geometry[..., None], position[..., :3] / np.maximum(dist, 1e-300)[..., None], rays)
    tau = optical_depth(technique, pins, cam, direction, dist)
    opacity = np.minimum(-np.expm1(-tau), pins["max_opacity"])
    fog = np.broadcast_to(np.asarray(fog_color, np.float64), color[..., :3].shape).copy()
    if technique == "exp_sun":
        sun_dir, sun_color = sun
        towards = cam.view[:3, :3] @ (-np.asarray(sun_dir) / np.linalg.norm(sun_dir))
        cos = direction @ towards
        glow = np.where(cos > 0, np.abs(cos) ** pins["sun_power"], 0.0)
        fog += glow[..., None] * np.asarray(sun_color) * pins["sun_strength"]
    if not background:
        opacity = np.where(geometry, opacity, 0.0)
    out = color.copy()
    out[..., :3] = color[..., :3] * (1 - opacity[..., None]) + fog * opacity[..., None]
    out[..., 3] = color[..., 3] * (1 - opacity) + opacity
    return out, opacity


def camera_of(session, node="cam"):
    return session.value(f"{node}.camera")[0]


def sun_of(session):
    light = session.value("sun.light")[0]
    return light.direction, light.color


# -- rendered G-buffer -------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("technique", list(PINS))
def test_fog_matches_float64_on_the_demo_scene(sessions, tmp_path, gpu, technique, mode):
    s = sessions.text(demo_patch(technique, PINS[technique]), base_dir=tmp_path, pass_mode=mode)
    out = s.render()
    ref, opacity = fog_reference(technique, parse_pins(PINS[technique]), camera_of(s), out["color"],
                                 out["position"], (0.5, 0.55, 0.6), sun_of(s))
    assert 0.05 < opacity.mean() < 0.95 and opacity.std() > 0.05  # the fog varies over the picture
    # rgba16f output: half a unit in the last place (2^-11 relative), plus float32 arithmetic
    np.testing.assert_allclose(out["image"], ref, rtol=1.5e-3, atol=2e-4)


def test_techniques_differ_where_they_should(sessions, tmp_path, gpu):
    images = {}
    for technique in PINS:
        s = sessions.text(demo_patch(technique, "density: 0.08"), base_dir=tmp_path)
        out = s.render()
        images[technique], position = out["image"], out["position"]
    geometry = position[..., 3] > 0
    high = geometry & (position[..., 1] > 1.0)  # view-space y: the upper part of the walls
    # height fog thins out above its base; the sun's glow only brightens
    assert images["exp_height"][high][:, :3].mean() != pytest.approx(images["exp"][high][:, :3].mean(), rel=0.02)
    assert np.all(images["exp_sun"][..., :3] >= images["exp"][..., :3] - 1e-3)


def test_density_zero_returns_the_input_bit_for_bit(sessions, tmp_path, gpu):
    colour = np.random.default_rng(1).uniform(-2, 6e4, (7, 11, 4)).astype(np.float32)
    colour[0, 0] = [np.nan, np.inf, -np.inf, -0.0]
    colour[1, 1] = [1e-8, -1e-38, 0.0, 1.0]
    position = np.zeros_like(colour)
    position[2:, :, 2], position[2:, :, 3] = -3.0, 1.0
    write_exr(tmp_path / "c.exr", colour, half=False)
    write_exr(tmp_path / "p.exr", position, half=False)
    for technique in PINS:
        for extra in ("density: 0", "density: 1, max_opacity: 0", "density: 5, start: 1e30, fog_background: false"):
            for mode in MODES:
                s = sessions.text(f"""
mre: 1
nodes:
  cam: {{type: Camera, {CAMERA}}}
  c: {{type: LoadImage, path: c.exr, format: rgba32f}}
  p: {{type: LoadImage, path: p.exr, format: rgba32f}}
  fog: {{type: Fog, technique: {technique}, {extra}}}
links: [c.output -> fog.color, p.output -> fog.position, cam.camera -> fog.camera]
outputs: {{x: fog.output}}
""", base_dir=tmp_path, pass_mode=mode)
                got = s.render("x")
                # bit for bit; where the pass runs (a fog too far to reach anything), a non-finite
                # component reads as 0 (the NaN policy); density or opacity 0 hands the input on as it is
                runs = "start" in extra
                want = np.where(np.isfinite(colour), colour, np.float32(0.0)) if runs else colour
                same = (got.view(np.uint32) == want.view(np.uint32)) | (np.isnan(got) & np.isnan(want))
                assert same.all(), (technique, extra, mode)


# -- analytic G-buffers: the hard cases ----------------------------------------------------------------

DISTANCES = [1e-4, 0.3, 2.0, 7.0, 40.0, 1e3, 1e5]


def analytic_gbuffer(tmp_path, cam, w, h, seed=0):
    """Positions on the camera rays at distances from DISTANCES (a few pixels background) -> EXRs."""
    rng = np.random.default_rng(seed)
    dist = rng.choice(DISTANCES, (h, w))
    rays = pixel_rays(cam, w, h)
    position = np.zeros((h, w, 4))
    position[..., :3] = rays * dist[..., None]
    position[..., 3] = 1.0
    position[rng.random((h, w)) < 0.2] = 0.0  # background
    colour = rng.uniform(0, 4, (h, w, 4))
    colour[..., 3] = rng.uniform(0, 1, (h, w))  # coverage
    write_exr(tmp_path / "p.exr", position.astype(np.float32), half=False)
    write_exr(tmp_path / "c.exr", colour.astype(np.float32), half=False)
    return colour.astype(np.float32), position.astype(np.float32)


def analytic_patch(camera, technique, pins, size, background=True):
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  cam: {{type: Camera, {camera}}}
  c: {{type: LoadImage, path: c.exr, format: rgba32f}}
  p: {{type: LoadImage, path: p.exr, format: rgba32f}}
  fog: {{type: Fog, technique: {technique}, fog_color: [0.3, 0.4, 0.5], sun_direction: [0.3, -0.5, 1],
        fog_background: {str(background).lower()}, {pins}}}
links: [c.output -> fog.color, p.output -> fog.position, cam.camera -> fog.camera]
outputs: {{x: fog.output}}
"""


HARD_CAMERAS = {
    "looking_up": "position: [0, 1, 0], target: [0, 9, 0], up: [0, 0, -1], fov: 60",
    "looking_down": "position: [0, 30, 0], target: [0, 0, 0], up: [0, 0, -1], fov: 60",
    "horizontal": "position: [0, 2, 0], target: [0, 2, -5], fov: 50",
    "inside_the_layer": "position: [1, -3, 2], target: [0, -2.5, -5], fov: 50",
}
HARD_PINS = {
    "exp": "density: 0.2, start: 0.5, max_opacity: 0.97",
    "exp_height": "density: 0.3, height_falloff: 1.5, height_base: 0.0",
    "exp_sun": "density: 0.02, sun_power: 3, sun_strength: 1.5",
}


@pytest.mark.parametrize("view", list(HARD_CAMERAS))
@pytest.mark.parametrize("technique", list(HARD_PINS))
def test_hard_cases_match_float64(sessions, tmp_path, gpu, view, technique):
    size = (9, 7)  # odd: the centre pixel's ray is the optical axis (exactly vertical / level)
    cam = _camera_from_text(HARD_CAMERAS[view])
    colour, position = analytic_gbuffer(tmp_path, cam, *size)
    s = sessions.text(analytic_patch(HARD_CAMERAS[view], technique, HARD_PINS[technique], size),
                          base_dir=tmp_path)
    got = s.render("x")
    np.testing.assert_allclose(camera_of(s).view, cam.view, atol=1e-12)
    sun = ((0.3, -0.5, 1.0), (1.0, 0.85, 0.6))
    ref, _ = fog_reference(technique, parse_pins(HARD_PINS[technique]), cam, colour, position, (0.3, 0.4, 0.5), sun)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, ref, rtol=2e-5, atol=2e-5)


def _camera_from_text(text: str):
    import yaml

    from mre_graph.render.scene import Camera
    from mre_graph.render.transforms import look_at
    pins = yaml.safe_load("{" + text + "}")
    return Camera(look_at(pins["position"], pins["target"], pins.get("up", (0, 1, 0))), pins["fov"])


@pytest.mark.parametrize("technique", list(HARD_PINS))
def test_unfogged_background_is_untouched(sessions, tmp_path, gpu, technique):
    size = (13, 5)
    cam = _camera_from_text(HARD_CAMERAS["horizontal"])
    colour, position = analytic_gbuffer(tmp_path, cam, *size, seed=3)
    s = sessions.text(analytic_patch(HARD_CAMERAS["horizontal"], technique, HARD_PINS[technique], size,
                                         background=False), base_dir=tmp_path)
    got = s.render("x")
    sun = ((0.3, -0.5, 1.0), (1.0, 0.85, 0.6))
    ref, _ = fog_reference(technique, parse_pins(HARD_PINS[technique]), cam, colour, position, (0.3, 0.4, 0.5), sun,
                           background=False)
    background = position[..., 3] == 0
    assert background.sum() > 5
    np.testing.assert_array_equal(got[background], colour[background])
    np.testing.assert_allclose(got, ref, rtol=2e-5, atol=2e-5)


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (6, 1)])
def test_tiny_images(sessions, tmp_path, gpu, size):
    cam = _camera_from_text(HARD_CAMERAS["horizontal"])
    colour, position = analytic_gbuffer(tmp_path, cam, *size, seed=size[0] * 10 + size[1])
    s = sessions.text(analytic_patch(HARD_CAMERAS["horizontal"], "exp_height", HARD_PINS["exp_height"], size),
                          base_dir=tmp_path)
    got = s.render("x")
    ref, _ = fog_reference("exp_height", parse_pins(HARD_PINS["exp_height"]), cam, colour, position,
                           (0.3, 0.4, 0.5))
    np.testing.assert_allclose(got, ref, rtol=2e-5, atol=2e-5)


def test_non_finite_inputs_stay_where_they_are(sessions, tmp_path, gpu):
    cam = _camera_from_text(HARD_CAMERAS["horizontal"])
    colour, position = analytic_gbuffer(tmp_path, cam, 11, 9, seed=5)
    position[2, 3, :3] = np.nan
    position[4, 4, 1] = np.inf
    position[6, 2, 3] = np.nan
    colour[5, 7, 0] = np.nan
    colour[1, 1, :3] = np.inf
    write_exr(tmp_path / "p.exr", position, half=False)
    write_exr(tmp_path / "c.exr", colour, half=False)
    for technique in HARD_PINS:
        s = sessions.text(analytic_patch(HARD_CAMERAS["horizontal"], technique, HARD_PINS[technique], (11, 9)),
                              base_dir=tmp_path)
        got = s.render("x")
        for y, x in ((2, 3), (4, 4)):  # unusable positions: the colour passes through
            np.testing.assert_array_equal(got[y, x], colour[y, x])
        bad = np.zeros(got.shape[:2], bool)
        bad[5, 7] = bad[1, 1] = True
        assert np.all(np.isfinite(got[~bad])), technique
        assert np.isfinite(got[6, 2]).all()  # NaN w: background, fogged like the background


def test_errors_name_the_pin(sessions, tmp_path, gpu):
    text = demo_patch("exp_height", "density: 0.1").replace("  - cam.camera -> fog.camera\n", "")
    s = sessions.text(text, base_dir=tmp_path)
    with pytest.raises(NodeError, match="camera"):
        s.render("image")
    text = demo_patch("exp_sun", "density: 0.1, sun_direction: [0, 0, 0]").replace("  - sun.light -> fog.sun\n", "")
    s = sessions.text(text, base_dir=tmp_path)
    with pytest.raises(NodeError, match="sun_direction"):
        s.render("image")


@pytest.mark.parametrize("name", ["fog.yaml", "help/Fog.yaml"])
def test_shipped_fog_patches_render(sessions, tmp_path, gpu, name):
    s = sessions.open(resource_dir("patches") / name, size=(64, 36))
    image = next(iter(s.render().values()))
    assert image.shape == (36, 64, 4) and np.all(np.isfinite(image)) and image[..., :3].std() > 0.01
