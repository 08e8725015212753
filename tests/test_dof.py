"""DoF against the thin lens: the CoC formula on analytic depth, and an accumulation-buffer
reference (many front-pass renders over the lens aperture) on real scenes."""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from mre_graph.errors import NodeError
from mre_graph.imageio import write_exr
from mre_graph.resources import resource_dir

from mre_graph.nodes.dof import physical_coc_scale
from thin_lens import accumulate, aperture_for

MODES = ["fragment", "compute"]
FOV = 40.0


def physical_radius(z, focus, focal_length=50.0, f_number=2.8, sensor_height=24.0, unit_mm=1000.0,
                    image_height=64, max_radius=16.0):
    """The thin lens' signed CoC radius in pixels, float64: c = A f |z - F| / (z (F - f)), A = f / N."""
    f, big_f, z_mm = focal_length, focus * unit_mm, np.asarray(z, np.float64) * unit_mm
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (f / f_number) * f * np.abs(z_mm - big_f) / (z_mm * (big_f - f))
        c = np.where(np.isinf(z_mm), (f / f_number) * f / (big_f - f), c)
    r = np.minimum(c / sensor_height * image_height / 2.0, max_radius)
    return np.where(np.asarray(z) < focus, -r, r)


def artist_radius(z, focus, focus_range, max_radius):
    z = np.asarray(z, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = max_radius * np.clip((np.abs(z - focus) - focus_range) / z, 0.0, 1.0)
    r = np.where(np.isinf(z), max_radius, r)
    return np.where(z < focus, -r, r)


def scene_patch(objects: str, dof: str, size=(96, 64), camera="position: [0, 0, 0], target: [0, 0, -1]",
                background=(0.0, 0.0, 0.0)) -> str:
    objects = textwrap.indent(textwrap.dedent(objects).strip(), "      ")
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  cam: {{type: Camera, {camera}, fov: {FOV}, near: 0.05, far: 500}}
  scene:
    type: Scene
    objects:
{objects}
  front: {{type: FillFront, shader: Constant_MRT, background: {list(background)}}}
  dof: {{type: DoF, {dof}}}
links: [scene.scene -> front.scene, cam.camera -> front.camera, front.color -> dof.color,
        front.position -> dof.position]
outputs: {{image: dof.output, color: front.color, position: front.position, coc: dof.coc}}
"""


def reference(session, focus: float, radius_at_infinity: float, count: int = 256) -> np.ndarray:
    h = session.size[1]
    return accumulate(session, "color", "cam", aperture_for(radius_at_infinity, focus, FOV, h), focus, count)


# -- the circle of confusion ---------------------------------------------------------------------------

DEPTHS = np.array([1e-4, 0.05, 0.1, 0.5, 1.0, 2.0, 3.9, 4.0, 4.1, 7.0, 30.0, 1e3, 1e5])


def depth_patch(mode_pins: str, w: int, h: int) -> str:
    return f"""
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  c: {{type: LoadImage, path: c.exr, format: rgba32f}}
  p: {{type: LoadImage, path: p.exr, format: rgba32f}}
  dof: {{type: DoF, {mode_pins}}}
links: [c.output -> dof.color, p.output -> dof.position]
outputs: {{coc: dof.coc, image: dof.output}}
"""


def write_depths(tmp_path, w, h, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.choice(DEPTHS, (h, w))
    position = np.zeros((h, w, 4), np.float32)
    position[..., 0], position[..., 1] = rng.uniform(-3, 3, (2, h, w))
    position[..., 2], position[..., 3] = -z, 1.0
    position[rng.random((h, w)) < 0.15] = 0.0  # background: infinitely far
    position[0, 0] = [0.0, 0.0, np.nan, 1.0]  # unusable positions count as background
    position[-1, -1] = [np.inf, 0.0, -np.inf, 1.0]
    write_exr(tmp_path / "p.exr", position, half=False)
    write_exr(tmp_path / "c.exr", rng.uniform(0, 1, (h, w, 4)).astype(np.float32), half=False)
    depth = np.where(position[..., 3] > 0, -position[..., 2].astype(np.float64), np.inf)
    depth[0, 0] = depth[-1, -1] = np.inf
    return depth


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("focus", [4.0, 0.1, 1e30])
def test_physical_coc_is_the_thin_lens_formula(sessions, tmp_path, gpu, mode, focus):
    w, h = 23, 17
    depth = write_depths(tmp_path, w, h)
    pins = f"mode: physical, focus_distance: {focus}, focal_length: 35, f_number: 1.4, max_radius: 40"
    s = sessions.text(depth_patch(pins, w, h), base_dir=tmp_path, pass_mode=mode)
    coc = s.render("coc")[..., 0]
    expected = physical_radius(depth, focus, 35.0, 1.4, image_height=h, max_radius=40.0)
    if focus >= 1e30:
        expected = np.where(np.isinf(depth), 0.0, expected)  # focused at infinity: the background is sharp
    assert np.all(np.isfinite(coc))
    np.testing.assert_allclose(coc, expected, rtol=2e-5, atol=1e-5)
    assert np.any(np.abs(expected) == 40.0) and np.any(np.abs(expected) < 1.0)  # the cap and the sharp zone


@pytest.mark.parametrize("focus_range", [0.0, 0.5, 10.0])
def test_artist_coc(sessions, tmp_path, gpu, focus_range):
    w, h = 19, 11
    depth = write_depths(tmp_path, w, h, seed=2)
    s = sessions.text(depth_patch(f"mode: artist, focus_distance: 4, focus_range: {focus_range}, "
                                      "max_radius: 12", w, h), base_dir=tmp_path)
    coc = s.render("coc")[..., 0]
    np.testing.assert_allclose(coc, artist_radius(depth, 4.0, focus_range, 12.0), rtol=2e-5, atol=1e-5)


def test_physical_scale_matches_the_accumulation_aperture():
    # a camera whose fov fits the sensor at this focus: the thin lens and the accumulation agree exactly
    f, n, focus, sensor, h = 50.0, 2.0, 3.0, 24.0, 720
    fov = math.degrees(2 * math.atan(sensor * (focus * 1000 - f) / (2 * f * focus * 1000)))
    radius = physical_coc_scale(f, n, focus, sensor, 1000.0, h)
    assert aperture_for(radius, focus, fov, h) == pytest.approx(f / n / 1000.0, rel=1e-12)


# -- images against the accumulation reference ------------------------------------------------------------

CHECKER_WALL = ("{primitive: box, size: [40, 40, 0.2], translate: [0, 0, %s], color: [0.1, 0.3, 0.9], "
                "texture: checker.png}")


@pytest.fixture
def checker(tmp_path):
    from PIL import Image
    cells = (np.indices((64, 64)).sum(0) // 8) % 2
    Image.fromarray((cells * 200 + 40).astype(np.uint8)).convert("RGB").save(tmp_path / "checker.png")


def test_in_focus_plane_stays_sharp(sessions, tmp_path, gpu, checker):
    objects = (f"- {CHECKER_WALL % -4.1}\n"
               "- {primitive: box, size: [0.5, 0.5, 0.5], translate: [1, 0, -9], color: [1, 1, 1]}")
    for mode in MODES:
        for resolution in ("half", "full", "quarter"):
            pins = f"focus_distance: 4.0, max_radius: 12, resolution: {resolution}"
            s = sessions.text(scene_patch(objects, pins), base_dir=tmp_path, pass_mode=mode)
            out = s.render()
            wall = out["position"][..., 3] > 0
            assert wall.all() and out["color"][..., :3].std() > 0.1
            np.testing.assert_array_equal(out["image"], out["color"])  # CoC 0: the input itself


def _dilate(mask, r):
    out = mask.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dx * dx + dy * dy <= r * r:
                out |= np.roll(np.roll(mask, dy, 0), dx, 1)
    return out


@pytest.mark.parametrize("resolution", ["half", "full"])
def test_blurred_background_does_not_bleed_over_a_sharp_foreground(sessions, tmp_path, gpu, checker, resolution):
    objects = f"""
        - {CHECKER_WALL % -20}
        - {{primitive: box, size: [0.6, 0.9, 0.1], translate: [0.1, 0, -3], color: [1, 0, 0]}}
        """
    s = sessions.text(scene_patch(objects, f"mode: artist, focus_distance: 3.05, max_radius: 8, "
                                               f"resolution: {resolution}"), base_dir=tmp_path)
    out = s.render()
    ref = reference(s, 3.05, 8.0)
    box = out["position"][..., 2] > -10
    inside = box & ~_dilate(~box, 2)
    halo = ~_dilate(box, 2)
    assert inside.sum() > 100 and np.abs(out["coc"][..., 0][box]).max() < 0.5
    # the sharp foreground stays what it was, and its red does not spread into the background
    np.testing.assert_allclose(out["image"][inside], out["color"][inside], atol=1e-3)
    assert np.abs(out["image"][halo][:, 0] - ref[halo][:, 0]).max() < 0.04  # measured 0.020 (half), 0.015
    assert out["image"][halo][:, 0].max() < 0.09 + 0.03  # the wall's red is 0.1 x 0.87 at most, the box's 1
    # the background behind is blurred like the thin lens: far closer to it than the sharp input
    wall = halo & ~_dilate(box, 10)
    err = np.sqrt(np.mean((out["image"][wall][:, :3] - ref[wall][:, :3]) ** 2))
    sharp = np.sqrt(np.mean((out["color"][wall][:, :3] - ref[wall][:, :3]) ** 2))
    assert err < 0.3 * sharp, (err, sharp)  # measured 0.21 (half), 0.17 (full)


@pytest.mark.parametrize("resolution", ["half", "full"])
def test_blurred_foreground_spreads_over_what_is_behind(sessions, tmp_path, gpu, checker, resolution):
    objects = f"""
        - {CHECKER_WALL % -6.1}
        - {{primitive: box, size: [0.5, 3, 0.1], translate: [0.15, 0, -1.5], color: [1, 0, 0]}}
        """
    s = sessions.text(scene_patch(objects, f"mode: physical, focus_distance: 6, focal_length: 150, f_number: 1.4, "
                                               f"max_radius: 20, resolution: {resolution}"), base_dir=tmp_path)
    out = s.render()
    radius = float(out["coc"][..., 0].min())
    ref = reference(s, 6.0, physical_coc_scale(150.0, 1.4, 6.0, 24.0, 1000.0, 64))
    box = out["position"][..., 2] > -3
    assert -13 < radius < -9
    ring = _dilate(box, 4) & ~box  # the background within the foreground's blur
    red_out, red_ref = out["image"][ring][:, 0].mean(), ref[ring][:, 0].mean()
    assert red_ref > 0.2 and abs(red_out - red_ref) < 0.1 * red_ref, (red_out, red_ref)  # measured 5 %, 3.5 %
    band = _dilate(box, 12) & ~(box & ~_dilate(~box, 12))
    err = np.sqrt(np.mean((out["image"][band][:, :3] - ref[band][:, :3]) ** 2))
    sharp = np.sqrt(np.mean((out["color"][band][:, :3] - ref[band][:, :3]) ** 2))
    assert err < 0.25 * sharp, (err, sharp)  # measured 0.15


def _radial_energy(image, centre, radii):
    y, x = np.indices(image.shape[:2])
    d = np.hypot(y - centre[0], x - centre[1])
    e = image[..., :3].sum(-1)
    return np.array([e[d <= r].sum() for r in radii]) / e.sum()


@pytest.mark.parametrize("resolution", ["half", "full"])
def test_a_bright_highlight_becomes_a_disc(sessions, tmp_path, gpu, resolution):
    objects = """
        - {primitive: box, size: [60, 60, 0.2], translate: [0, 0, -30], color: [0, 0, 0]}
        - {primitive: sphere, radius: 0.3, translate: [0.142, 0.142, -25], color: [400, 400, 400]}  # on pixel (31, 32)
        """
    s = sessions.text(scene_patch(objects, f"mode: artist, focus_distance: 2.5, max_radius: 9, "
                                               f"resolution: {resolution}, samples: 48", size=(64, 64)),
                          base_dir=tmp_path)
    out = s.render()
    ref = reference(s, 2.5, 9.0, count=384)
    radius = 9.0 * (1 - 2.5 / 25)  # 8.1 px
    total_in, total_out = out["color"][..., :3].sum(), out["image"][..., :3].sum()
    # energy is kept (the reference keeps it exactly)
    assert total_in > 1000 and total_out == pytest.approx(total_in, rel=0.1)
    radii = [radius * 0.5, radius * 0.75, radius + 1.5]
    got, want = _radial_energy(out["image"], (31, 32), radii), _radial_energy(ref, (31, 32), radii)
    # a uniform disc holds (r / R)^2 of its energy within r: 0.25 at half the radius (a gaussian of the
    # same support would hold far more), all of it within R
    assert want[0] == pytest.approx(0.25, abs=0.06) and want[2] > 0.97
    np.testing.assert_allclose(got, want, atol=0.08)
    d = np.hypot(*(np.indices((64, 64)) - np.array([31, 32])[:, None, None]))
    ring = (d < radius - 2) & (d > 2)
    brightness = out["image"][ring][:, 0]
    # flat inside: measured std / mean 0.22 at half resolution; at full resolution 48 taps over a disc
    # of 8 px leave gaps between them (0.51), which the half-resolution setup fills
    assert brightness.std() < (0.3 if resolution == "half" else 0.6) * brightness.mean()


def test_focus_at_the_near_plane_and_at_infinity(sessions, tmp_path, gpu):
    for focus, sharp_background in ((0.1, False), (1e30, True)):
        s = sessions.text(f"""
mre: 1
settings: {{size: [80, 45]}}
nodes:
  scene: {{type: DemoScene}}
  cam: {{type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38, near: 0.1}}
  front: {{type: FillFront, shader: Constant_MRT, background: [0.2, 0.3, 0.4]}}
  dof: {{type: DoF, mode: physical, focus_distance: {focus}, focal_length: 50, f_number: 1.4, max_radius: 10}}
links: [scene.scene -> front.scene, cam.camera -> front.camera, front.color -> dof.color,
        front.position -> dof.position]
outputs: {{image: dof.output, coc: dof.coc, color: front.color, position: front.position}}
""", base_dir=tmp_path)
        out = s.render()
        coc, background = out["coc"][..., 0], out["position"][..., 3] == 0
        assert np.all(np.isfinite(out["image"])) and np.all(np.isfinite(coc))
        if sharp_background:  # focused at infinity: the background is sharp, everything else in front
            assert np.all(coc[background] == 0) and np.all(coc[~background] < 0)
            np.testing.assert_array_equal(out["image"][background & ~_dilate(~background, 12)],
                                          out["color"][background & ~_dilate(~background, 12)])
        else:  # focused at the near plane: everything is behind the focus
            assert np.all(coc >= 0) and np.all(coc[background] == 10.0)


def test_non_finite_inputs_do_not_spread(sessions, tmp_path, gpu):
    w, h = 40, 30
    rng = np.random.default_rng(4)
    colour = rng.uniform(0, 1, (h, w, 4)).astype(np.float32)
    position = np.zeros((h, w, 4), np.float32)
    position[..., 2], position[..., 3] = -rng.choice([1.0, 4.0, 20.0], (h, w)), 1.0
    colour[10, 10, 0], colour[20, 30, :3] = np.nan, np.inf
    colour[5, 25, 1] = -np.inf
    position[15, 5, 2], position[25, 15, :3] = np.nan, np.inf
    write_exr(tmp_path / "c.exr", colour, half=False)
    write_exr(tmp_path / "p.exr", position, half=False)
    for mode in MODES:
        for resolution in ("half", "full"):
            s = sessions.text(depth_patch(f"focus_distance: 4, max_radius: 6, resolution: {resolution}", w, h),
                                  base_dir=tmp_path, pass_mode=mode)
            out = s.render("image")
            bad = ~np.isfinite(out).all(-1)
            allowed = np.zeros((h, w), bool)
            allowed[10, 10] = allowed[20, 30] = allowed[5, 25] = True  # at most the pixels themselves
            assert not (bad & ~allowed).any(), np.argwhere(bad)
            assert np.abs(out[np.isfinite(out).all(-1)]).max() < 7e4


@pytest.mark.parametrize("size", [(1, 1), (1, 9), (7, 1), (13, 11), (97, 3)])
def test_odd_sizes(sessions, tmp_path, gpu, size):
    w, h = size
    depth = write_depths(tmp_path, w, h, seed=w * 7 + h)
    for resolution in ("half", "quarter"):
        s = sessions.text(depth_patch(f"focus_distance: 4, max_radius: 30, samples: 8, resolution: {resolution}",
                                          w, h), base_dir=tmp_path)
        out = s.render()
        assert out["image"].shape == (h, w, 4) and np.all(np.isfinite(out["image"]))
        np.testing.assert_allclose(out["coc"][..., 0], artist_radius(depth, 4.0, 0.0, 30.0), rtol=2e-5, atol=1e-5)


def test_fragment_and_compute_agree(sessions, tmp_path, gpu, checker):
    objects = f"""
        - {CHECKER_WALL % -12}
        - {{primitive: box, size: [0.5, 0.5, 0.5], translate: [0.2, 0.1, -1.8], color: [1, 0.2, 0]}}
        - {{primitive: sphere, radius: 0.3, translate: [-0.5, 0, -4], color: [0, 1, 0.2]}}
        """
    images = []
    for mode in MODES:
        s = sessions.text(scene_patch(objects, "focus_distance: 4, max_radius: 10"), base_dir=tmp_path,
                              pass_mode=mode)
        images.append(s.render("image"))
    np.testing.assert_allclose(images[0], images[1], atol=2e-3)


def test_max_radius_zero_is_the_identity_and_errors_name_the_pin(sessions, tmp_path, gpu):
    write_depths(tmp_path, 9, 7)
    s = sessions.text(depth_patch("focus_distance: 4, max_radius: 0", 9, 7), base_dir=tmp_path)
    out = s.render()
    from mre_graph.imageio import read_image
    np.testing.assert_array_equal(out["image"], read_image(tmp_path / "c.exr")[0])
    s = sessions.text(depth_patch("mode: physical, focus_distance: 0.04, focal_length: 50", 9, 7),
                          base_dir=tmp_path)
    with pytest.raises(NodeError, match="focus_distance"):
        s.render()


@pytest.mark.parametrize("name", ["dof.yaml", "help/DoF.yaml"])
def test_shipped_dof_patches_render(sessions, tmp_path, gpu, name):
    s = sessions.open(resource_dir("patches") / name, size=(64, 36))
    image = next(iter(s.render().values()))
    assert image.shape == (36, 64, 4) and np.all(np.isfinite(image)) and image[..., :3].std() > 0.01
