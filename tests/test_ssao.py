"""SSAO against ray-traced ambient occlusion; cube-map illumination against closed forms."""
from __future__ import annotations

import contextlib
import textwrap

import numpy as np
import pytest

from mre_graph.session import Session
from helpers import write_equirect
from raycast import RayCaster, ambient_occlusion, world_normals, world_points
from scanned import write_scanned

pytest.importorskip("embreex", reason="ray-traced AO ground truth needs embreex (the test extra)")

CAMERA = "position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38"

# A second scene, so that defaults are not tuned to one picture: a courtyard corner turned
# 35 degrees, with stairs, a lintel on two posts, an upright and a lying torus, a capsule on
# its side, touching spheres and a box on a box (creases, overhangs, contact shadows).
COURTYARD = """
- {primitive: plane, size: [16, 0, 16], color: [0.6, 0.6, 0.6]}
- {primitive: box, size: [7, 2.5, 0.25], translate: [0.5, 1.25, -3.2], rotate: [0, -35, 0]}
- {primitive: box, size: [0.25, 2.5, 5], translate: [-2.6, 1.25, -0.6], rotate: [0, -35, 0]}
- {primitive: box, size: [1.2, 0.3, 0.5], translate: [[1.4, 0.15, -1.6], [1.4, 0.45, -1.9], [1.4, 0.75, -2.2], [1.4, 1.05, -2.5]], rotate: [0, -35, 0]}
- {primitive: torus, radius: 0.55, tube: 0.18, segments: 48, translate: [-0.9, 0.73, 0.9], rotate: [90, 20, 0]}
- {primitive: torus, radius: 0.45, tube: 0.15, segments: 48, translate: [1.9, 0.15, 1.3]}
- {primitive: capsule, radius: 0.25, height: 1.2, segments: 32, translate: [0.4, 0.25, 1.9], rotate: [0, 60, 90]}
- {primitive: box, size: [0.35, 1.4, 0.35], translate: [[-1.2, 0.7, -1.2], [0.0, 0.7, -2.0]], rotate: [0, -35, 0]}
- {primitive: box, size: [1.9, 0.3, 0.5], translate: [-0.6, 1.55, -1.6], rotate: [0, -35, 0]}
- {primitive: sphere, radius: 0.35, segments: 40, translate: [[2.6, 0.35, -0.2], [2.95, 0.25, 0.35], [2.3, 0.22, 0.3]], scale: [[1, 1, 1], [0.7, 0.7, 0.7], [0.63, 0.63, 0.63]]}
- {primitive: box, size: [0.9, 0.9, 0.9], translate: [-2.0, 0.45, 2.0], rotate: [0, 15, 0]}
- {primitive: box, size: [0.4, 0.4, 0.4], translate: [-2.0, 1.1, 2.0], rotate: [0, 50, 0]}
"""
COURTYARD_CAMERA = "position: [5.5, 3.2, 6.5], target: [0, 0.6, -0.3], fov: 45"
# Two scan-like meshes (tests/scanned.py: dense, noisy, thin parts, concave joins): a long-eared
# animal in a room corner with a smaller copy beside it, and a vessel with a spout and a ring handle
# with a small copy and a box. The teapot scene is held out: no default was tuned on it.
BUNNY = """
- {primitive: plane, size: [14, 0, 14], color: [0.6, 0.6, 0.6]}
- {primitive: box, size: [8, 3, 0.2], translate: [0, 1.5, -1.6]}
- {primitive: box, size: [0.2, 3, 8], translate: [-2.2, 1.5, 0]}
- {file: bunny.ply, rotate: [0, 20, 0]}
- {file: bunny.ply, translate: [1.6, 0, 1.4], rotate: [0, -70, 0], scale: [0.6, 0.6, 0.6]}
"""
TEAPOT = """
- {primitive: plane, size: [14, 0, 14], color: [0.6, 0.6, 0.6]}
- {file: teapot.ply, rotate: [0, 30, 0]}
- {file: teapot.ply, translate: [-2.2, 0, 1.2], rotate: [0, 150, 0], scale: [0.5, 0.5, 0.5]}
- {primitive: box, size: [1, 1, 1], translate: [2.3, 0.5, -0.8], rotate: [0, 25, 0]}
"""
SCENES = {"demo": {}, "courtyard": {"objects": COURTYARD, "camera": COURTYARD_CAMERA},
          "bunny": {"objects": BUNNY, "camera": "position: [4.5, 3.2, 5.5], target: [0, 0.9, 0], fov: 45"},
          "teapot": {"objects": TEAPOT, "camera": "position: [-3.5, 3.5, 5.0], target: [0, 0.7, 0], fov: 45"}}
HELD_OUT = "teapot"
OCCLUDED = 0.9  # pixels whose ray-traced AO is below this count as occluded


def write_meshes(folder) -> None:
    """The scanned meshes the scenes name, written into the folder patches resolve against."""
    for kind in ("bunny", "teapot"):
        write_scanned(folder, kind)


def ao_patch(technique="hemisphere", size=(192, 108), objects=None, camera=CAMERA, extra="", scene_node=None,
             back=True):
    """SSAO over FillFront; ``back`` links FillFront's back faces (the wiring patches use)."""
    scene = scene_node or "scene: {type: DemoScene}"
    if objects is not None:
        scene = "scene:\n    type: Scene\n    objects:\n" + textwrap.indent(textwrap.dedent(objects).strip(), "      ")
    back_link = "\n  - front.back -> ssao.back" if back else ""
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  cam: {{type: Camera, {camera}}}
  {scene}
  front: {{type: FillFront, shader: Constant_MRT}}
  ssao: {{type: SSAO, technique: {technique}{extra}}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - front.position -> ssao.position
  - front.normal -> ssao.normal
  - cam.camera -> ssao.camera{back_link}
outputs: {{ao: ssao.ao, position: front.position, normal: front.normal}}
"""


def reference(session, out, radius, count=128, stride=1):
    """(pixels scored, ray-traced AO): every pixel on geometry with GI on, or only those on a
    ``stride``-pixel grid (an unbiased sample of the error at a fraction of the rays)."""
    hit = (out["position"][..., 3] == 1) & (out["normal"][..., 3] > 0)
    if stride > 1:
        grid = np.zeros(hit.shape, bool)
        grid[stride // 2::stride, stride // 2::stride] = True
        hit &= grid
    p = world_points(session, out["position"])[hit]
    n = world_normals(session, out["normal"])[hit]
    scene = session.scheduler.states["scene" if "scene" in session.scheduler.states else "scene/objects"]
    caster = RayCaster(scene.outputs["scene"][0].world_triangles())
    gt = np.ones(hit.shape)
    gt[hit] = ambient_occlusion(caster, p, n, radius, count)
    return hit, gt


def run(tmp_path, patch, radius=0.5):
    with Session.from_text(patch, base_dir=tmp_path) as s:
        out = s.render(["ao", "position", "normal"])
        hit, gt = reference(s, out, radius)
    return out["ao"][..., 0].astype(np.float64), hit, gt


def rmse(ao, hit, gt):
    return float(np.sqrt(np.mean((ao[hit] - gt[hit]) ** 2)))


def split_errors(ao, hit, gt) -> dict:
    """Bias and RMSE on occluded pixels (ray-traced AO < OCCLUDED) and on open ones."""
    occ, opened = hit & (gt < OCCLUDED), hit & (gt >= OCCLUDED)
    err = ao - gt
    return {"occ_bias": float(err[occ].mean()), "occ_rmse": rmse(ao, occ, gt), "open_bias": float(err[opened].mean()),
            "open_rmse": rmse(ao, opened, gt), "rmse": rmse(ao, hit, gt), "pixels": int(hit.sum()),
            "occluded": int(occ.sum())}


ACCURACY_SIZE = (480, 270)  # the benchmark's size: the error grows at coarser ones (0.034 at 320x180)
# Scored on every second pixel of every second row (a quarter of the rays): the figures move by
# at most 0.001 (RMSE) and 0.0009 (occluded bias) from scoring every pixel, measured on all
# eight scene-radius pairs.
ACCURACY_STRIDE = 2
RADII = (0.5, 1.0)
# each technique at its defaults; hemisphere guessing thickness (no back faces linked); the classic one
# point per direction; and a ladder of hemisphere settings by sample count (directions x steps)
DEFAULTS = {"technique": "hemisphere", "samples": 16, "sample_steps": 8}  # SSAO's declared defaults
CONFIGS = {"horizon": ({"technique": "horizon"}, True), "hemisphere": ({}, True), "hemisphere_guessed": ({}, False),
           "hemisphere_32_points": ({"samples": 32, "sample_steps": 1}, True)}
LADDER = [(8, 4), (16, 4), (16, 8), (32, 8), (32, 16)]


@pytest.fixture(scope="module")
def errors(tmp_path_factory):
    """Error figures of every configuration and ladder rung on each scene at each radius (480x270,
    256 stratified reference rays: their own noise is about 0.001). One session per scene and
    wiring; the settings change by pin, so FillFront renders once and only SSAO re-runs."""
    tmp = tmp_path_factory.mktemp("ao")
    write_meshes(tmp)
    runs = dict(CONFIGS)
    runs.update({f"ladder_{n}x{k}": ({"samples": n, "sample_steps": k}, True) for n, k in LADDER})
    out = {}
    for scene in SCENES:
        with contextlib.ExitStack() as opened:
            sessions = {back: opened.enter_context(Session.from_text(ao_patch(size=ACCURACY_SIZE, back=back,
                                                                              **SCENES[scene]), base_dir=tmp))
                        for back in (True, False)}
            for radius in RADII:
                truth = None
                for name, (pins, back) in runs.items():
                    s = sessions[back]
                    for pin, value in dict(DEFAULTS, radius=radius, **pins).items():
                        s.set(f"ssao.{pin}", value)
                    got = s.render(["ao", "position", "normal"])
                    if truth is None:  # one G-buffer for all: FillFront does not change with SSAO's pins
                        truth = reference(s, got, radius, count=256, stride=ACCURACY_STRIDE)
                    out[(scene, radius, name)] = split_errors(got["ao"][..., 0].astype(np.float64), *truth)
    return out


@pytest.mark.parametrize("radius", RADII)
@pytest.mark.parametrize("scene", list(SCENES))
def test_defaults_meet_the_accuracy_goal(errors, scene, radius):
    """Hemisphere at its defaults with FillFront's back faces: RMSE <= 0.03 against ray-traced AO
    and |bias| < 0.02 on occluded pixels, on every scene (two rooms and two scanned meshes, the
    teapot held out of tuning) at both radii. Measured at 480x270: RMSE 0.017-0.027 (held-out
    teapot 0.017 / 0.026), occluded bias -0.003 to +0.011; with the old thickness guess RMSE up
    to 0.082 and bias down to -0.048."""
    from mre_graph.registry import build_registry
    declared = build_registry(installed=False).get("SSAO").pins.inputs
    assert {pin: declared[pin].default for pin in DEFAULTS} == DEFAULTS  # what the fixture sets is the defaults
    e = errors[(scene, radius, "hemisphere")]
    assert e["pixels"] > 30000 // ACCURACY_STRIDE ** 2 and e["occluded"] > 3000 // ACCURACY_STRIDE ** 2, e
    assert e["rmse"] <= 0.03 and abs(e["occ_bias"]) < 0.02, e
    assert abs(e["open_bias"]) < 0.01, e


@pytest.mark.parametrize("radius", RADII)
@pytest.mark.parametrize("scene", list(SCENES))
def test_other_settings_are_bounded_as_measured(errors, scene, radius):
    """Horizon reads no back faces and hemisphere without them guesses thickness: both err more,
    within what was measured (480x270: horizon RMSE 0.023-0.069; guessed 0.024-0.061) plus a fifth;
    the back faces never make hemisphere worse than guessing."""
    horizon, guessed, back = (errors[(scene, radius, k)] for k in ("horizon", "hemisphere_guessed", "hemisphere"))
    assert horizon["rmse"] < 0.085 and guessed["rmse"] < 0.075, (horizon, guessed)
    assert back["rmse"] < guessed["rmse"] + 0.002, (back, guessed)
    # the point-sampled variant is the most biased towards open: steps matter more than directions
    points = errors[(scene, radius, "hemisphere_32_points")]
    assert points["occ_bias"] > back["occ_bias"] + 0.03, (points, back)


@pytest.mark.parametrize("scene", list(SCENES))
def test_more_samples_are_never_worse(errors, scene):
    """Along the ladder of hemisphere settings (more directions, then more steps) the RMSE never
    rises by more than the measurement's noise (0.002: the reference's and the interleave's; the
    largest rise measured is 0.0006), at either radius; the top rung is better than the bottom."""
    for radius in RADII:
        rungs = [errors[(scene, radius, f"ladder_{n}x{k}")]["rmse"] for n, k in LADDER]
        for fewer, more in zip(rungs, rungs[1:]):
            assert more <= fewer + 0.002, (radius, rungs)
        assert rungs[-1] <= rungs[0], (radius, rungs)


def test_background_and_gi_off_pixels_are_untouched(sessions, tmp_path, gpu):
    s = sessions.text(ao_patch(objects="""
        - {primitive: plane, size: [6, 0, 6]}
        - {primitive: box, translate: [0, 0.5, 0], gi: 0}
        """, camera="position: [2, 2.5, 3], target: [0, 0.3, 0], fov: 50"), base_dir=tmp_path)
    out = s.render(["ao", "position", "normal"])
    ao = out["ao"][..., 0]
    background = out["position"][..., 3] == 0
    gi_off = (out["position"][..., 3] == 1) & (out["normal"][..., 3] == 0)
    assert background.sum() > 100 and gi_off.sum() > 100
    assert np.all(ao[background] == 1.0) and np.all(ao[gi_off] == 1.0)
    ground = (out["position"][..., 3] == 1) & (out["normal"][..., 3] == 1)
    assert ao[ground].min() < 0.8  # the box still occludes the ground around it


@pytest.mark.parametrize("technique", ["horizon", "hemisphere"])
def test_thin_object_in_front_of_a_far_wall_casts_no_halo(sessions, tmp_path, gpu, technique):
    patch = ao_patch(technique, size=(160, 120), objects="""
        - {primitive: box, size: [30, 30, 0.5], translate: [0, 0, -12]}
        - {primitive: cylinder, radius: 0.04, height: 3, segments: 16, translate: [0.2, 0, -1.5]}
        """, camera="position: [0, 0, 2], target: [0, 0, -1], fov: 50")
    ao, hit, gt = run(tmp_path, patch)
    s = sessions.text(patch, base_dir=tmp_path)
    out = s.render(["position"])
    wall = hit & (out["position"][..., 2] < -10)
    pole = hit & ~wall
    near_pole = wall & _dilate(pole, 6)
    assert near_pole.sum() > 200 and np.all(gt[near_pole] == 1.0)
    assert ao[near_pole].min() > 0.98, ao[near_pole].min()


def _dilate(mask, r):
    out = mask.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out |= np.roll(np.roll(mask, dy, 0), dx, 1)
    return out


@pytest.mark.parametrize("technique", ["horizon", "hemisphere"])
def test_grazing_ground_plane_has_no_self_occlusion(tmp_path, gpu, technique):
    ao, hit, gt = run(tmp_path, ao_patch(technique, size=(200, 100), objects="""
        - {primitive: plane, size: [400, 0, 400]}
        """, camera="position: [0, 0.3, 5], target: [0, 0.25, -5], fov: 50"))
    assert hit.sum() > 5000 and np.all(gt[hit] == 1.0)
    assert ao[hit].min() > 0.97 and ao[hit].mean() > 0.995, (ao[hit].min(), ao[hit].mean())


@pytest.mark.parametrize("technique", ["horizon", "hemisphere"])
def test_no_dark_frame_border_and_edge_objects(tmp_path, gpu, technique):
    ao, hit, gt = run(tmp_path, ao_patch(technique, size=(160, 120), objects="""
        - {primitive: plane, size: [40, 0, 40]}
        - {primitive: box, size: [1, 1, 1], translate: [-2.1, 0.5, 0]}
        """, camera="position: [0, 4, 3], target: [0, 0, 0], fov: 60"))
    border = np.zeros_like(hit)
    border[:3], border[-3:], border[:, :3], border[:, -3:] = True, True, True, True
    open_border = border & hit & (gt > 0.999)
    assert open_border.sum() > 300 and ao[open_border].min() > 0.97
    edge = border & hit
    assert rmse(ao, edge, gt) < 0.08  # the box cut by the frame: no worse than the demo scene overall


def _scaled_scene(k):
    return f"""
        - {{primitive: plane, size: [{8 * k}, 0, {8 * k}]}}
        - {{primitive: box, size: [{k}, {k}, {k}], translate: [0, {0.5 * k}, 0], rotate: [0, 30, 0]}}
        - {{primitive: sphere, radius: {0.4 * k}, translate: [{1.2 * k}, {0.4 * k}, {0.6 * k}]}}
        """


@pytest.mark.parametrize("technique", ["horizon", "hemisphere"])
@pytest.mark.parametrize("k", [0.01, 1e4])
def test_very_near_and_very_far_geometry_give_the_same_ao(sessions, tmp_path, gpu, technique, k):
    def render(scale):
        cam = (f"position: [{2.5 * scale}, {2.2 * scale}, {3 * scale}], target: [0, {0.3 * scale}, 0], "
               f"fov: 45, near: {0.05 * scale}, far: {100 * scale}")
        s = sessions.text(ao_patch(technique, size=(128, 96), objects=_scaled_scene(scale), camera=cam,
                                       extra=f", radius: {0.5 * scale}"), base_dir=tmp_path)
        out = s.render(["ao", "position"])
        return out["ao"][..., 0], out["position"][..., 3] == 1
    base, hit = render(1.0)
    scaled, hit_k = render(k)
    assert np.all(np.isfinite(scaled)) and scaled.min() >= 0 and scaled.max() <= 1
    same = hit & hit_k
    assert same.sum() > 0.95 * hit.sum()
    assert np.mean(np.abs(scaled[same] - base[same])) < 0.01
    assert np.percentile(np.abs(scaled[same] - base[same]), 99) < 0.1


def test_zero_length_normals_and_nan_positions_do_not_spread(sessions, tmp_path, gpu):
    from mre_graph.imageio import write_exr
    h, w = 40, 60
    y, x = np.mgrid[0:h, 0:w]
    t = np.tan(np.radians(30))
    position = np.zeros((h, w, 4), np.float32)  # a wall 3 units in front of the camera below
    position[..., 0] = ((x + 0.5) / w * 2 - 1) * t * w / h * 3
    position[..., 1] = (1 - (y + 0.5) / h * 2) * t * 3
    position[..., 2] = -3.0
    position[..., 3] = 1.0
    normal = np.zeros((h, w, 4), np.float32)
    normal[..., 2] = 1.0
    normal[..., 3] = 1.0
    normal[10:14, 10:14, :3] = 0.0  # zero-length normals
    position[25, 30, :3] = np.nan  # a NaN in the position buffer
    write_exr(tmp_path / "p.exr", position, half=False)
    write_exr(tmp_path / "n.exr", normal, half=False)
    for technique in ("horizon", "hemisphere"):
        s = sessions.text(f"""
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  cam: {{type: Camera, position: [0, 0, 0], target: [0, 0, -1], fov: 60}}
  p: {{type: LoadImage, path: p.exr, format: rgba32f}}
  n: {{type: LoadImage, path: n.exr, format: rgba32f}}
  ssao: {{type: SSAO, technique: {technique}}}
links: [p.output -> ssao.position, n.output -> ssao.normal, cam.camera -> ssao.camera]
outputs: {{ao: ssao.ao}}
""", base_dir=tmp_path)
        ao = s.render("ao")[..., 0]
        assert np.all(ao[10:14, 10:14] == 1.0)  # no usable normal: left alone
        assert ao[25, 30] == 1.0  # the NaN pixel is left alone too
        assert np.all(np.isfinite(ao)) and np.all(ao > 0.999)  # nothing spread; a flat wall is open


# -- cube-map illumination ---------------------------------------------------------------------------

ILLUM = """
mre: 1
settings: {{size: [96, 72]}}
nodes:
  cam: {{type: Camera, position: [0.3, 1.8, 3.2], target: [0, 0.2, 0], fov: 45}}
  env: {{type: Cubemap, source: equirect, file: env.exr, size: 64}}
  scene:
    type: Scene
    objects:
      - {{primitive: sphere, radius: 0.8, segments: 64, color: [0, 0, 0]}}
      - {{primitive: box, size: [0.4, 0.4, 0.4], translate: [1.0, 0.2, 0.4], color: [0, 0, 0], gi: 0}}
  front: {{type: FillFront, shader: Constant_MRT, background: [0.2, 0.3, 0.4]}}
  light: {{type: CubemapIllumination, diffuse: [1, 1, 1], specular: {specular}, roughness: 0}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - front.color -> light.color
  - front.position -> light.position
  - front.normal -> light.normal
  - env.cubemap -> light.cubemap
  - cam.camera -> light.camera
outputs: {{color: light.output, position: front.position, normal: front.normal}}
"""


def _illuminate(tmp_path, fn, specular=0.0, diffuse=True):
    write_equirect(tmp_path / "env.exr", fn)
    text = ILLUM.format(specular=specular)
    if not diffuse:
        text = text.replace("diffuse: [1, 1, 1]", "diffuse: [0, 0, 0]")
    with Session.from_text(text, base_dir=tmp_path) as s:
        out = s.render()
        n = world_normals(s, out["normal"])
        p = world_points(s, out["position"])
        cam = s.value("cam.camera")[0]
    gi = (out["position"][..., 3] == 1) & (out["normal"][..., 3] == 1)
    return out, n, p, cam, gi


def test_constant_environment_lights_like_its_radiance(tmp_path, gpu):
    out, n, p, cam, gi = _illuminate(tmp_path, lambda d: np.broadcast_to([0.7, 0.5, 0.3], d.shape))
    assert gi.sum() > 1000
    np.testing.assert_allclose(out["color"][gi][:, :3], np.broadcast_to([0.7, 0.5, 0.3], (gi.sum(), 3)), rtol=2e-3)
    off = (out["position"][..., 3] == 1) & (out["normal"][..., 3] == 0)
    assert off.sum() > 30 and np.all(out["color"][off][:, :3] == 0)  # GI = 0: colour kept (black)
    background = out["position"][..., 3] == 0
    np.testing.assert_allclose(out["color"][background][:, :3], np.broadcast_to([0.2, 0.3, 0.4],
                                                                                  (background.sum(), 3)), rtol=1e-3)


def test_gradient_environment_matches_the_closed_form(tmp_path, gpu):
    a, b = np.array([0.4, 0.5, 0.6]), np.array([0.3, 0.2, -0.1])
    out, n, p, cam, gi = _illuminate(tmp_path, lambda d: a + b * d[..., 1:2])
    expected = a + (2.0 / 3.0) * b * n[..., 1:2]  # E(n) / pi of L = a + b y
    np.testing.assert_allclose(out["color"][gi][:, :3], expected[gi], rtol=3e-3, atol=2e-3)


def test_mirror_reflection_of_a_direction_dependent_environment(tmp_path, gpu):
    fn = lambda d: 0.5 + 0.4 * d  # noqa: E731  (x, y, z each map to a channel: orientation is checked)
    out, n, p, cam, gi = _illuminate(tmp_path, fn, specular=1.0, diffuse=False)
    v = cam.position - p[gi]
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    r = 2 * np.sum(n[gi] * v, axis=-1, keepdims=True) * n[gi] - v
    # cube-map texels (64 per face) interpolate the environment: allow a texel's worth
    np.testing.assert_allclose(out["color"][gi][:, :3], fn(r), atol=0.02)


def test_irradiance_harmonics_are_exact_for_low_order_environments():
    from mre_graph.render.environment import eval_sh, face_directions, irradiance_sh, texel_solid_angles
    n = 24
    d = face_directions(n)
    env = 0.3 + 0.2 * d[..., 0:1] - 0.1 * d[..., 2:3] + 0.4 * d[..., 0:1] * d[..., 1:2]  # bands 0..2
    env = np.broadcast_to(env, d.shape[:-1] + (3,))
    coeffs = irradiance_sh(env)
    normals = np.random.default_rng(0).normal(size=(50, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    w = texel_solid_angles(n)[..., None]
    brute = np.stack([np.sum(w * np.maximum(d @ m, 0)[..., None] * env, axis=(0, 1, 2)) / np.pi for m in normals])
    # E of a band <= 2 environment is exact in 9 coefficients; the brute force integral converges as n^-2
    np.testing.assert_allclose(eval_sh(coeffs, normals), brute, atol=3e-3)


def test_six_faces_and_equirect_sources_agree(sessions, tmp_path, gpu):
    from mre_graph.render.environment import face_directions
    from mre_graph.imageio import write_exr
    fn = lambda d: 0.5 + 0.4 * d  # noqa: E731
    faces = fn(face_directions(32))
    for name, face in zip(("px", "nx", "py", "ny", "pz", "nz"), faces):
        write_exr(tmp_path / f"{name}.exr", face.astype(np.float32), half=False)
    write_equirect(tmp_path / "env.exr", fn, 512, 256)
    s = sessions.text("""
mre: 1
nodes:
  a: {type: Cubemap, source: faces, px: px.exr, nx: nx.exr, py: py.exr, ny: ny.exr, pz: pz.exr, nz: nz.exr}
  b: {type: Cubemap, source: equirect, file: env.exr, size: 32}
outputs: {a: a.cubemap, b: b.cubemap}
""", base_dir=tmp_path)
    out = s.render()
    np.testing.assert_allclose(out["a"].faces, out["b"].faces, atol=0.01)


@pytest.mark.parametrize("mode", ["fragment", "compute"])
def test_gpu_sky_and_its_harmonics_match_float64(sessions, tmp_path, gpu, mode):
    """The sky is generated, copied into the cube map and projected to harmonics on the GPU."""
    from mre_graph.render.environment import face_directions, irradiance_sh
    from oracles import procedural_sky
    n = 24
    s = sessions.text(f"""
mre: 1
nodes:
  sky: {{type: Cubemap, size: {n}, sun_direction: [0.3, -0.5, -0.8], sun_size: 12, sun_intensity: 5,
        intensity: 0.7}}
outputs: {{sky: sky.cubemap}}
""", base_dir=tmp_path, pass_mode=mode)
    env = s.render("sky")
    d = face_directions(n)
    ref = 0.7 * procedural_sky(d, (0.25, 0.45, 0.9), (0.8, 0.85, 0.9), (0.3, 0.27, 0.24), (0.3, -0.5, -0.8),
                               (1.0, 0.95, 0.85), 5.0, 12.0)
    sun = np.degrees(np.arccos(np.clip(d @ -np.array([0.3, -0.5, -0.8]) / np.linalg.norm([0.3, -0.5, -0.8]),
                                       -1, 1)))
    away = np.abs(sun - 6.0) > 0.4  # the disc edge ramps over 5.7..6.3 degrees: float32-sensitive
    np.testing.assert_allclose(env.faces[away], ref[away], rtol=2 ** -10, atol=1e-4)
    np.testing.assert_allclose(env.sh, irradiance_sh(ref), rtol=2e-3, atol=2e-4)


def test_procedural_sky_and_bad_sources(sessions, tmp_path, gpu):
    from mre_graph.errors import NodeError
    s = sessions.text("""
mre: 1
nodes:
  sky: {type: Cubemap, size: 16, sun_intensity: 0}
outputs: {sky: sky.cubemap}
""", base_dir=tmp_path)
    env = s.render("sky")
    up = env.faces[2]  # +y face: the zenith colour at its centre
    np.testing.assert_allclose(up[8, 8], [0.25, 0.45, 0.9], atol=0.05)
    below = env.faces[3]
    np.testing.assert_allclose(below, np.broadcast_to([0.3, 0.27, 0.24], below.shape), rtol=2 ** -10)  # half floats, rounded or truncated
    s = sessions.text("""
mre: 1
nodes:
  sky: {type: Cubemap, source: faces, px: a.exr}
outputs: {sky: sky.cubemap}
""", base_dir=tmp_path)
    with pytest.raises(NodeError, match="file not found|needs all six"):
        s.render()


@pytest.mark.parametrize("technique", ["horizon", "hemisphere"])
@pytest.mark.parametrize("size", [(1, 1), (1, 9), (13, 5), (97, 61)])
def test_thread_layouts_and_pass_modes_give_the_same_ao(sessions, tmp_path, gpu, technique, size):
    """The deinterleaved thread layout (each 4x4 phase one block of the raw texture) only moves
    work between threads: the AO is that of one thread per pixel, at any size, in compute and
    fragment passes, at full and half resolution: bit for bit on most pixels, and within one fp16
    step on the rest (the programs differ, and a compiler may fuse a multiply-add in one and not
    the other: NVIDIA's does)."""
    from mre_graph.nodes.ssao import SSAO
    results = []
    try:
        for layout, mode in (("interleaved", "fragment"), ("deinterleaved", "fragment"), ("deinterleaved", "compute")):
            SSAO.thread_layout = layout
            for resolution in ("full", "half"):
                s = sessions.text(ao_patch(technique, size=size, extra=f", resolution: {resolution}"),
                                      base_dir=tmp_path, pass_mode=mode)
                results.append((resolution, s.render("ao")))
    finally:
        SSAO.thread_layout = "deinterleaved"
    for k in range(2, len(results)):
        got, want = results[k][1], results[k % 2][1]
        np.testing.assert_allclose(got, want, rtol=0, atol=2 ** -11)
        assert np.mean(got != want) < 0.02
    assert all(np.all(np.isfinite(r[1])) and r[1].min() >= 0 and r[1].max() <= 1 for r in results)


@pytest.mark.parametrize("pins", [", thickness: 0.01, bias: 0", ", thickness: 1000, bias: 1", ", sample_steps: 64, samples: 1"])
def test_hemisphere_pins_at_their_range_edges(tmp_path, gpu, pins):
    ao, hit, gt = run(tmp_path, ao_patch("hemisphere", size=(64, 36), extra=pins))
    assert np.all(np.isfinite(ao)) and ao.min() >= 0 and ao.max() <= 1 and np.all(ao[~hit] == 1)
