"""VSM shadows: moments against float64 light-space depth, visibility against ray casting."""
from __future__ import annotations

import textwrap

import numpy as np
import pytest

from mre_graph.session import Session
from mre_graph.nodes.vsm import VSMShadowMap
from mre_graph.render.shadows import PADDING
from mre_graph.render.transforms import look_at
from helpers import snapping_slack
from raycast import RayCaster, world_normals, world_points

SUN = (-0.7, -0.8, -0.35)
OBJECTS = """
- {primitive: plane, size: [8, 0, 8], color: [1, 1, 1]}
- {primitive: box, size: [1, 1.2, 1], translate: [-0.8, 0.6, 0.2], rotate: [0, 20, 0], color: [1, 1, 1]}
- {primitive: sphere, radius: 0.5, segments: 48, translate: [1.0, 1.4, -0.3], color: [1, 1, 1]}
- {primitive: cylinder, radius: 0.08, height: 2.0, segments: 16, translate: [0.5, 1.0, 1.2], color: [1, 1, 1]}
"""


def shadow_patch(objects=OBJECTS, size=1024, fmt="rg32f", radius=2.0, shader="Constant_MRT_VSM",
                 light=f"{{type: DirectionalLight, direction: {list(SUN)}}}",
                 camera="position: [-1.5, 4.5, 4.0], target: [-0.8, 0, -0.6], fov: 55", image=(256, 192), extra=""):
    objects = textwrap.indent(textwrap.dedent(objects).strip(), "      ")
    return f"""
mre: 1
settings: {{size: [{image[0]}, {image[1]}]}}
nodes:
  cam: {{type: Camera, {camera}}}
  sun: {light}
  scene:
    type: Scene
    objects:
{objects}
  shadowmap: {{type: VSMShadowMap, size: {size}, format: {fmt}}}
  blur: {{type: Blur, technique: gaussian, radius: {radius}}}
  front: {{type: FillFront, shader: {shader}{extra}}}
links:
  - scene.scene -> shadowmap.scene
  - sun.light -> shadowmap.light
  - shadowmap.moments -> blur.input
  - blur.output -> front.shadow
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - sun.light -> front.light
outputs: {{color: front.color, position: front.position, normal: front.normal, moments: shadowmap.moments}}
"""


def neighbourhood(mask: np.ndarray, r: int, op) -> np.ndarray:
    padded = np.pad(mask, r, mode="edge")
    out = mask.copy()
    h, w = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out = op(out, padded[r + dy:r + dy + h, r + dx:r + dx + w])
    return out


def ground_truth(session, out, light_dir=None, light_pos=None, origin=(0.0, 0.0, 0.0)):
    """Ray-cast visibility (1 lit, 0 shadowed) of every pixel with geometry (Embree relative to
    ``origin``, for scenes far from the world's origin). A surface turned away from the light is
    shadowed (it receives no direct light), whatever a ray started just off it finds."""
    hit = out["position"][..., 3] == 1
    p = world_points(session, out["position"])[hit]
    n = world_normals(session, out["normal"])[hit]
    scene = session.value("scene.scene")[0]
    caster = RayCaster(scene.world_triangles(), origin)
    origins = p + n * 2e-3
    if light_dir is not None:
        towards = -np.asarray(light_dir) * np.ones_like(p)
        occluded = caster.occluded(origins, towards)
    else:
        towards = np.asarray(light_pos) - origins
        occluded = caster.occluded(origins, towards, np.linalg.norm(towards, axis=1))
    occluded |= np.einsum("ij,ij->i", n, towards) <= 0
    vis = np.full(hit.shape, np.nan)
    vis[hit] = np.where(occluded, 0.0, 1.0)
    return hit, vis


def compare(out, hit, truth, band_px=3):
    """Wrongly lit/shadowed fraction outside a band of ``band_px`` around every shadow edge."""
    vsm = out["color"][..., 0].astype(np.float64)
    lit = np.where(hit, truth, 0.5)
    edge = neighbourhood(lit, band_px, np.maximum) != neighbourhood(lit, band_px, np.minimum)
    inside = hit & ~edge
    wrong = (vsm[inside] > 0.5) != (truth[inside] > 0.5)
    shadowed = inside & (truth == 0)
    return wrong.mean(), inside.sum(), shadowed.sum(), vsm[shadowed]


def test_moments_match_float64_light_space_depth(sessions, tmp_path, gpu):
    s = sessions.text(shadow_patch(objects="""
        - {primitive: plane, size: [4, 0, 4], rotate: [15, 0, 10]}
        """, size=256), base_dir=tmp_path)
    out = s.render(["moments"])["moments"]
    space = s.value("shadowmap.moments")[0].meta["shadow"]
    # texel centres -> light view rays (orthographic: along -z) -> intersect the tilted plane (float64)
    inv_proj = np.linalg.inv(space.projection)
    n = 256
    c = (np.arange(n) + 0.5) / n * 2 - 1
    gx, gy = np.meshgrid(c, -c)  # row 0 of the array is the top (v = 1)
    near_pts = np.stack([gx, gy, -np.ones_like(gx), np.ones_like(gx)], -1) @ inv_proj.T
    origin_view = near_pts[..., :3] / near_pts[..., 3:]
    view_inv = np.linalg.inv(space.view)
    origin = origin_view @ view_inv[:3, :3].T + view_inv[:3, 3]
    direction = -space.view[2, :3]  # the light's forward axis in world space
    normal = _rot(15, 0, 10)[:3, :3] @ [0, 1, 0]
    t = -(origin @ normal) / (direction @ normal)
    hit_pts = origin + t[..., None] * direction
    inside = np.all(np.abs((hit_pts @ _rot(15, 0, 10)[:3, :3])[..., [0, 2]]) < 1.95, axis=-1)
    d = space.depth(hit_pts)  # the default bias is 0
    m = out[..., :2].astype(np.float64)
    assert inside.sum() > 20000
    # interpolated depth: ~1e-7 off on llvmpipe, up to 2.5e-6 measured on NVIDIA
    np.testing.assert_allclose(m[inside, 0], d[inside], atol=1e-5)
    variance = m[inside, 1] - m[inside, 0] ** 2
    # the plane's depth gradient is constant: d^2 + 0.25 |grad d|^2 per texel
    gy_, gx_ = np.gradient(d)
    expected = 0.25 * (gx_ ** 2 + gy_ ** 2)
    np.testing.assert_allclose(variance, expected[inside], atol=2e-6)
    local = (hit_pts @ _rot(15, 0, 10)[:3, :3])[..., [0, 2]]
    off_plane = np.any(np.abs(local) > 2.05, axis=-1)  # texels that see no geometry: the clear value
    assert off_plane.sum() > 1000 and np.all(m[off_plane] == 1.0)


def _rot(x, y, z):
    from mre_graph.render.transforms import rotate_euler
    return rotate_euler((x, y, z))


def test_visibility_matches_ray_casting(sessions, tmp_path, gpu):
    s = sessions.text(shadow_patch(), base_dir=tmp_path)
    out = s.render(["color", "position", "normal"])
    hit, truth = ground_truth(s, out, light_dir=np.array(SUN) / np.linalg.norm(SUN))
    wrong, counted, shadowed, vis_in_shadow = compare(out, hit, truth)
    assert counted > 8000 and shadowed > 500
    assert wrong < 0.005, wrong
    assert vis_in_shadow.mean() < 0.02


def visibility_errors(tmp_path, patch, light_dir=None, light_pos=None, band_px=3, frustum=None, origin=(0, 0, 0)):
    with Session.from_text(patch, base_dir=tmp_path) as s:
        out = s.render(["color", "position", "normal"])
        hit, truth = ground_truth(s, out, light_dir=light_dir, light_pos=light_pos, origin=origin)
        if frustum is not None:  # compare only where the (point light's) shadow frustum reaches
            hit &= frustum(world_points(s, out["position"]))
            truth = np.where(hit, truth, np.nan)
        return compare(out, hit, truth, band_px)


PLATE_SCENE = """
- {primitive: plane, size: [6, 0, 6], color: [1, 1, 1]}
- {primitive: box, size: [1.2, 0.1, 1.2], translate: [0.3, 1.0, 0.2], color: [1, 1, 1]}
"""


@pytest.mark.parametrize("fmt", ["rg32f", "rg16f"])
def test_large_depth_range_rg32f_is_safe_and_rg16f_fails(tmp_path, gpu, fmt):
    """A point light 76 units away with near 0.1 and far 10^4: receivers sit at d ~ 0.008 and the
    plate 1 unit above them differs by ~1e-4 in d. float32 moments keep that; in float16 the
    second moment (~4e-5) is a subnormal with steps of 6e-8, its variance is noise, and the
    Chebyshev bound lights the umbra (the failure documented in VSMShadowMap's format pin)."""
    pos = np.array([60.0, 45.0, 15.0])
    fov = 2 * np.degrees(np.arctan(4.5 / np.linalg.norm(pos)))
    light = f"{{type: PointLight, position: {pos.tolist()}, attenuation: [1, 0, 0]}}"
    patch = shadow_patch(objects=PLATE_SCENE, fmt=fmt, light=light, camera="position: [0, 6, 3], target: [0, 0, 0], fov: 55")
    patch = patch.replace("format: " + fmt, f"format: {fmt}, near: 0.1, far: 10000, target: [0, 0, 0], fov: {fov}")
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, patch, light_pos=pos)
    assert counted > 10000 and shadowed > 500, (counted, shadowed, wrong, vis.size, np.isnan(vis).sum())
    missed = np.mean(vis > 0.5)  # umbra pixels that come out lit
    if fmt == "rg32f":
        assert wrong < 0.005 and missed < 0.01
    else:
        assert missed > 0.5


def test_grazing_receiver_has_no_acne(sessions, tmp_path, gpu):
    for direction in ([1, -0.05, 0.3], [-0.2, -0.02, -1]):
        light = f"{{type: DirectionalLight, direction: {direction}}}"
        patch = shadow_patch(objects="""
            - {primitive: plane, size: [6, 0, 6], color: [1, 1, 1]}
            - {primitive: plane, size: [3, 0, 3], translate: [0, 0.5, 0], rotate: [0, 0, 8], color: [1, 1, 1]}
            """, light=light, camera="position: [0, 5, 4], target: [0, 0, 0], fov: 50")
        s = sessions.text(patch, base_dir=tmp_path)
        out = s.render(["color", "position", "normal"])
        hit, truth = ground_truth(s, out, light_dir=np.array(direction) / np.linalg.norm(direction))
        vsm = out["color"][..., 0]
        lit = hit & (truth == 1)
        assert lit.sum() > 10000
        assert (vsm[lit] < 0.5).mean() < 0.002 and vsm[lit].mean() > 0.99


BLEED_CAMERA = "position: [-6, 5, 3], target: [-2, 0, -0.5], fov: 55"
BLEED_SCENE = """
- {primitive: plane, size: [8, 0, 8], color: [1, 1, 1]}
- {primitive: box, size: [2.4, 0.05, 2.4], translate: [0, 1.0, 0], color: [1, 1, 1]}
- {primitive: box, size: [0.8, 0.05, 0.8], translate: [3.6, 2.6, 1.26], color: [1, 1, 1]}
"""


@pytest.mark.parametrize("reduction", [0.0, None])
def test_overlapping_occluders_light_bleeding(tmp_path, gpu, reduction):
    extra = "" if reduction is None else f", bleed_reduction: {reduction}"
    direction = np.array([-1.0, -0.5, -0.3])
    patch = shadow_patch(objects=BLEED_SCENE, radius=6, extra=extra,
                         light=f"{{type: DirectionalLight, direction: {direction.tolist()}}}", camera=BLEED_CAMERA)
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, patch, light_dir=direction / np.linalg.norm(direction),
                                                      band_px=4)
    assert shadowed > 1000
    if reduction is None:  # the default reduction keeps fully shadowed ground dark
        assert np.percentile(vis, 99) < 0.05 and wrong < 0.005
    else:  # without it the inner occluder's edge bleeds light into the umbra
        assert np.percentile(vis, 99) > 0.1


def test_point_light_inside_the_scene_bounds(tmp_path, gpu):
    objects = """
        - {primitive: plane, size: [8, 0, 8], color: [1, 1, 1]}
        - {primitive: box, size: [0.3, 4, 8], translate: [-4, 2, 0], color: [1, 1, 1]}
        - {primitive: box, size: [0.6, 0.6, 0.6], translate: [0.8, 0.3, 0.4], color: [1, 1, 1]}
        - {primitive: sphere, radius: 0.35, translate: [-0.7, 1.2, -0.2], color: [1, 1, 1]}
        """
    pos = np.array([0.2, 2.2, 0.1])
    light = f"{{type: PointLight, position: {pos.tolist()}}}"
    patch = shadow_patch(objects=objects, light=light, camera="position: [0, 6, 4.5], target: [0, 0, 0], fov: 55")
    patch = patch.replace("format: rg32f", "format: rg32f, fov: 120, target: [0.2, 0, 0.1], projection: frustum")

    def in_frustum(points):  # the 120-degree frustum straight down from the light
        v = points - pos
        return np.maximum(np.abs(v[..., 0]), np.abs(v[..., 2])) < np.tan(np.radians(58)) * -v[..., 1]
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, patch, light_pos=pos, frustum=in_frustum)
    assert counted > 8000 and shadowed > 500 and wrong < 0.005


def test_no_shadowing_shader_no_shadow_pass_and_camera_moves_keep_it(sessions, tmp_path, gpu):
    s = sessions.text(shadow_patch(shader="Constant_MRT"), base_dir=tmp_path)
    s.render(["color"])
    assert "shadowmap" not in s.stats.ran and "blur" not in s.stats.ran
    s = sessions.text(shadow_patch(), base_dir=tmp_path)
    s.render(["color"])
    assert {"shadowmap", "blur", "front"} <= set(s.stats.ran)
    s.set("cam.position", [-2, 4, 4])
    s.render(["color"])
    assert s.stats.ran == ["cam", "front"]  # the shadow map is neither re-rendered nor re-blurred
    s.set("sun.direction", [-0.6, -1, -0.2])
    s.render(["color"])
    assert s.stats.ran == ["sun", "shadowmap", "blur", "front"]


def test_shadow_module_and_patch(mre, tmp_path):
    from mre_graph.resources import resource_dir
    r = mre("render", resource_dir("patches") / "shadows.yaml", "-o", "s.png", "--size", "96x54", "--stats")
    assert r.returncode == 0, r.stderr
    import json
    ran = json.loads(r.stdout)["ran"]
    assert "shadow/render" in ran and "shadow/blur" in ran
    r = mre("render", resource_dir("patches") / "shadows.yaml", "-o", "m.exr", "--output", "shadow_map",
            "--set", "shadow.size=64")
    assert r.returncode == 0, r.stderr
    from mre_graph.imageio import read_exr
    moments = read_exr(tmp_path / "m.exr")
    assert moments.shape[:2] == (64, 64)
    assert np.all(moments[..., 1] >= moments[..., 0] ** 2 - 1e-6)


# -- point lights: fitted depth ranges, cube maps; a second scene; far from the origin -------------------
SLAB_SCENE = """
- {primitive: plane, size: [10, 0, 10], color: [1, 1, 1]}
- {primitive: box, size: [2, 0.1, 2], translate: [0, 2, 0], color: [1, 1, 1]}
"""


def shadow_space(tmp_path, patch):
    with Session.from_text(patch, base_dir=tmp_path) as s:
        moments = s.render(["moments"])["moments"]
        space = s.value("shadowmap.moments")[0].meta["shadow"]
    assert np.all(np.isfinite(moments))
    return space


def point_patch(objects, pos, projection="auto", size=512, camera="position: [0, 9, 7], target: [0, 0, 0], fov: 60",
                extra="", image=(256, 192), radius=2.0):
    light = f"{{type: PointLight, position: {list(map(float, pos))}}}"
    patch = shadow_patch(objects=objects, light=light, size=size, camera=camera, image=image, radius=radius)
    return patch.replace("format: rg32f", f"format: rg32f, projection: {projection}{extra}")


@pytest.mark.parametrize("projection", ["frustum", "cube"])
def test_casters_close_to_a_point_light_are_not_clipped(tmp_path, gpu, projection):
    """A slab 2 units below the light over a floor: the near plane used to sit at half the
    distance to the scene bounds' nearest corner (3.3 units) and the slab cast no shadow at all."""
    pos = np.array([0.5, 4.0, 0.5])
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, point_patch(SLAB_SCENE, pos, projection), light_pos=pos)
    assert counted > 10000 and shadowed > 800
    assert wrong < 0.002 and vis.mean() < 0.02, (wrong, vis.mean())
    space = shadow_space(tmp_path, point_patch(SLAB_SCENE, pos, projection))
    assert space.kind == ("perspective" if projection == "frustum" else "cube")
    assert 0 < space.near < 1.9 / PADDING  # below the slab's top (1.95 below the light)


# stairs against a wall, boxes and a post around a point light that sits inside the scene's bounds
STAIRS_SCENE = """
- {primitive: plane, size: [10, 0, 10], color: [1, 1, 1]}
- {primitive: box, size: [10, 3, 0.3], translate: [0, 1.5, -3], color: [1, 1, 1]}
- {primitive: box, size: [2, 0.4, 0.6], translate: [[-1.5, 0.2, -2.5], [-1.5, 0.6, -2.1], [-1.5, 1.0, -1.7], [-1.5, 1.4, -1.3]], color: [1, 1, 1]}
- {primitive: box, size: [0.7, 0.7, 0.7], translate: [[1.2, 0.35, 0.4], [2.4, 0.35, -1.2]], rotate: [[0, 20, 0], [0, -35, 0]], color: [1, 1, 1]}
- {primitive: box, size: [0.5, 0.5, 0.5], translate: [0.2, 1.6, -0.6], rotate: [20, 30, 10], color: [1, 1, 1]}
- {primitive: cylinder, radius: 0.15, height: 2.6, segments: 24, translate: [-0.3, 1.3, 1.2], color: [1, 1, 1]}
"""
STAIRS_LIGHT = np.array([0.3, 2.2, -0.2])
STAIRS_CAMERA = "position: [3.5, 5.5, 6.5], target: [0, 0.5, -0.8], fov: 55"


def test_point_light_inside_the_scene_gets_a_cube_map(tmp_path, gpu):
    """Against ray-cast visibility on every pixel (no frustum to hide behind): the default cube map
    is right outside a band around shadow edges; one 90-degree frustum counts much of the scene
    as lit (the stairs, the wall behind) and is measured worse."""
    errors = {}
    for projection in ("auto", "frustum"):
        patch = point_patch(STAIRS_SCENE, STAIRS_LIGHT, projection, camera=STAIRS_CAMERA)
        errors[projection] = visibility_errors(tmp_path, patch, light_pos=STAIRS_LIGHT)
        kind = shadow_space(tmp_path, patch).kind
        assert kind == ("cube" if projection == "auto" else "perspective")
    wrong, counted, shadowed, vis = errors["auto"]
    assert counted > 20000 and shadowed > 1500
    assert wrong < 0.005 and np.percentile(vis, 99) < 0.05, (wrong, np.percentile(vis, 99))
    assert errors["frustum"][0] > 10 * max(wrong, 1e-3)


def test_cube_map_moments_match_float64_distances(sessions, tmp_path, gpu):
    """A light inside a closed box: every texel of the atlas, guard bands included, holds the
    normalised distance to the wall along its own direction (float64 intersection)."""
    from mre_graph.render.shadows import CUBE_COLUMNS, cube_face_rotation
    pos = np.array([0.3, -0.2, 0.5])
    objects = "- {primitive: box, size: [4, 3, 5], translate: [0.1, 0.2, -0.1], cull: none}"
    s = sessions.text(point_patch(objects, pos, "cube", size=48, extra=", guard: 5"), base_dir=tmp_path)
    out = s.render(["moments"])["moments"][::-1]  # rows bottom-up, as the GL texture stores them
    space = s.value("shadowmap.moments")[0].meta["shadow"]
    tile = space.tile
    assert out.shape[:2] == (2 * tile, CUBE_COLUMNS * tile) and space.kind == "cube"
    lo, hi = np.array([-1.9, -1.3, -2.6]), np.array([2.1, 1.7, 2.4])
    for face in range(6):
        row, col = divmod(face, CUBE_COLUMNS)
        block = out[row * tile:(row + 1) * tile, col * tile:(col + 1) * tile, :2].astype(np.float64)
        c = ((np.arange(tile) + 0.5) - space.guard) / space.face_size * 2 - 1  # face coordinates, guard beyond +-1
        gx, gy = np.meshgrid(c, c)  # [row j (up), column i (right)]
        rotation = cube_face_rotation(face)  # rows: right, up, -forward
        d = gx[..., None] * rotation[0] + gy[..., None] * rotation[1] - rotation[2]
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        with np.errstate(divide="ignore"):
            t = np.min(np.where(d > 0, (hi - pos) / d, np.where(d < 0, (lo - pos) / d, np.inf)), axis=-1)
        expected = (t - space.near) / (space.far - space.near)
        # texels whose footprint straddles a corner of the box see two walls: leave a texel's margin
        edge = np.zeros_like(t, bool)
        grad = np.abs(np.gradient(expected))
        edge |= (grad[0] > 10 * np.median(grad[0])) | (grad[1] > 10 * np.median(grad[1]))
        slack = snapping_slack(expected)[~edge]  # drivers may interpolate over snapped vertices
        assert np.all(np.abs(block[~edge, 0] - expected[~edge]) <= 2e-5 + slack)
        assert (~edge).mean() > 0.9


def test_blur_stays_inside_each_cube_face(tmp_path, gpu):
    """A blur wider than the guard band clamps at the face's tile instead of reading the
    neighbouring face: visibility stays in [0, 1], finite, and mostly right."""
    patch = point_patch(STAIRS_SCENE, STAIRS_LIGHT, "cube", size=256, camera=STAIRS_CAMERA, extra=", guard: 1",
                        radius=6.0)
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, patch, light_pos=STAIRS_LIGHT, band_px=5)
    assert np.all(np.isfinite(vis)) and wrong < 0.02


def test_cube_map_pass_modes_agree(sessions, tmp_path, gpu):
    """The atlas packing pass (and the tile-aware blur) give the same texels as compute and fragment passes."""
    text = point_patch(STAIRS_SCENE, STAIRS_LIGHT, "cube", size=32, extra=", guard: 2").replace(
        "outputs: {", "outputs: {blurred: blur.output, ")
    out = {}
    for mode in ("compute", "fragment"):
        s = sessions.text(text, base_dir=tmp_path, pass_mode=mode)
        out[mode] = s.render(["moments", "blurred"])
    for name in ("moments", "blurred"):
        np.testing.assert_array_equal(out["compute"][name], out["fragment"][name])
    a = out["compute"]["moments"]
    assert a.shape == (2 * 36, 3 * 36, 2) and np.all(np.isfinite(a)) and a[..., 0].min() < 0.5


def test_visibility_on_a_second_scene(tmp_path, gpu):
    """The SSAO tests' courtyard (stairs, lintel, tori, capsule, spheres) under a low sun."""
    from test_ssao import COURTYARD, COURTYARD_CAMERA
    sun = np.array([-0.6, -0.7, 0.4])
    patch = shadow_patch(objects=COURTYARD, light=f"{{type: DirectionalLight, direction: {sun.tolist()}}}",
                         camera=COURTYARD_CAMERA, image=(256, 160))
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, patch, light_dir=sun / np.linalg.norm(sun))
    assert counted > 20000 and shadowed > 2000
    assert wrong < 0.005 and np.percentile(vis, 99) < 0.05, (wrong, np.percentile(vis, 99))


def _moved(objects: str, offset: np.ndarray) -> str:
    """The objects' YAML with ``offset`` added to every translate (one level of lists)."""
    import yaml
    items = yaml.safe_load(textwrap.dedent(objects))
    for item in items:
        t = np.asarray(item.get("translate", [0, 0, 0]), np.float64)
        item["translate"] = (t + offset).tolist()
    return "\n".join("- " + yaml.safe_dump(item, default_flow_style=True, width=1000).strip() for item in items)


@pytest.mark.parametrize("light", ["directional", "point"])
def test_far_from_the_origin_shadows_keep_their_precision(tmp_path, gpu, light):
    """The test scene moved to (1e5, 0, 1e5) with its camera and light: wrongly lit or shadowed
    pixels stay within 2x of the scene at the origin (with float32 world transforms the sun's
    shadows showed acne on ~2 % of the pixels there)."""
    results = []
    for offset in (np.zeros(3), np.array([1e5, 0.0, 1e5])):
        eye, target = np.array([-1.5, 4.5, 4.0]) + offset, np.array([-0.8, 0.0, -0.6]) + offset
        camera = f"position: {eye.tolist()}, target: {target.tolist()}, fov: 55"
        if light == "directional":
            patch = shadow_patch(objects=_moved(OBJECTS, offset), camera=camera)
            kw = dict(light_dir=np.array(SUN) / np.linalg.norm(SUN))
        else:
            pos = np.array([0.4, 3.2, 0.8]) + offset
            patch = point_patch(_moved(OBJECTS, offset), pos, "cube", camera=camera)
            kw = dict(light_pos=pos)
        results.append(visibility_errors(tmp_path, patch, origin=offset, **kw))
    (wrong0, counted0, shadowed0, _), (wrong, counted, shadowed, vis) = results
    assert abs(counted - counted0) < 0.01 * counted0 and shadowed > 500
    assert wrong <= 2 * wrong0 + 5e-4, (wrong, wrong0)


VSM_DEFAULT_SIZE = VSMShadowMap.pins.inputs["size"].default


# inside corners: walls meeting a floor with casters on it (the stairs scene above is the third, held out)
ROOM_SCENE = """
- {primitive: plane, size: [8, 0, 8], color: [1, 1, 1]}
- {primitive: box, size: [0.2, 3, 8], translate: [-4.1, 1.5, 0], color: [1, 1, 1]}
- {primitive: box, size: [8, 3, 0.2], translate: [0, 1.5, -4.1], color: [1, 1, 1]}
- {primitive: box, size: [0.8, 0.8, 0.8], translate: [-1.6, 0.4, -2.0], rotate: [0, 25, 0], color: [1, 1, 1]}
- {primitive: sphere, radius: 0.4, translate: [-1.2, 1.0, -0.8], color: [1, 1, 1]}
"""
ALCOVE_SCENE = """
- {primitive: plane, size: [10, 0, 10], color: [1, 1, 1]}
- {primitive: box, size: [0.3, 2.5, 6], translate: [-2.5, 1.25, -1], color: [1, 1, 1]}
- {primitive: box, size: [0.3, 2.5, 6], translate: [2.5, 1.25, -1], color: [1, 1, 1]}
- {primitive: box, size: [5.3, 2.5, 0.3], translate: [0, 1.25, -4], color: [1, 1, 1]}
- {primitive: sphere, radius: 0.6, translate: [0.6, 0.6, -2.2], color: [1, 1, 1]}
"""
CORNERS = {  # objects, light position, where a spot there points, camera
    "room": (ROOM_SCENE, [0.5, 1.6, 0.5], [-2.5, 0.0, -2.5],
             "position: [2.5, 3.0, 3.0], target: [-2.5, 0.5, -2.5], fov: 60"),
    "alcove": (ALCOVE_SCENE, [-0.5, 1.6, -0.3], [0.8, 0.0, -3.0],
               "position: [0.5, 2.6, 3.5], target: [0, 0.7, -3], fov: 65"),
    "stairs": (STAIRS_SCENE, STAIRS_LIGHT.tolist(), [-1.0, 0.0, -1.5], STAIRS_CAMERA),
}


def spot_frustum(pos, aim, half_angle=58.0):
    """Whether points lie inside a spot's square frustum from ``pos`` towards ``aim`` (the
    120-degree one with 2 degrees of margin)."""
    view = look_at(np.asarray(pos, float), np.asarray(aim, float))

    def inside(points):
        v = points @ view[:3, :3].T + view[:3, 3]
        return np.maximum(np.abs(v[..., 0]), np.abs(v[..., 1])) < np.tan(np.radians(half_angle)) * -v[..., 2]
    return inside


@pytest.mark.parametrize("scene", sorted(CORNERS))
@pytest.mark.parametrize("kind", ["sun", "point", "spot"])
def test_inside_corners_and_back_faces_at_the_default_map_size(tmp_path, gpu, scene, kind):
    """Creases where walls meet a floor, the far faces of thin walls, casters on the floor: fewer
    than 0.01 % of the pixels outside a 3-pixel band around the true shadow edges are wrongly lit
    or shadowed, for a sun, a point light (cube map) and a spot (one 120-degree frustum), at the
    default map size. (A surface turned away from the light is in its own shadow: the blurred
    moments near a thin caster's edge alone had read such faces as lit.)"""
    objects, pos, aim, camera = CORNERS[scene]
    pos = np.asarray(pos, float)
    if kind == "sun":
        direction = np.array([0.6, -1.0, 0.45]) / np.linalg.norm([0.6, -1.0, 0.45])
        patch = shadow_patch(objects=objects, size=1024, camera=camera, image=(320, 240),
                             light=f"{{type: DirectionalLight, direction: {direction.tolist()}}}")
        where, frustum = {"light_dir": direction}, None
    else:
        extra = "" if kind == "point" else f", fov: 120, target: {aim}"
        patch = point_patch(objects, pos, "auto" if kind == "point" else "frustum", size=1024, camera=camera,
                            image=(320, 240), extra=extra)
        where, frustum = {"light_pos": pos}, (spot_frustum(pos, aim) if kind == "spot" else None)
    assert "size: 1024" in patch and VSM_DEFAULT_SIZE == 1024
    wrong, counted, shadowed, vis = visibility_errors(tmp_path, patch, frustum=frustum, **where)
    assert counted > 6000 and shadowed > 200, (counted, shadowed)
    assert wrong < 1e-4, (wrong * counted, counted)


@pytest.mark.filterwarnings("error::RuntimeWarning")  # as the fuzz runs: a division by zero is a fault
@pytest.mark.parametrize("near, far", [(0.0, 1e-38), (2.0, 2.0), (5.0, 1.0)])
def test_a_depth_range_too_thin_is_a_pin_error_before_anything_is_fitted(sessions, tmp_path, gpu, near, far):
    """A depth range no light space can be fitted to (a fuzz found far = 1e-38 dividing by zero in
    the fit, which the node's declaration runs before evaluate): the one-line error about 'far'."""
    from mre_graph.errors import MreError, NodeBug

    patch = shadow_patch(size=64, image=(32, 24)).replace(
        "type: VSMShadowMap, size: 64,", f"type: VSMShadowMap, near: {near}, far: {far}, size: 64,")
    s = sessions.text(patch, base_dir=tmp_path)
    with pytest.raises(MreError) as info:
        s.render()
    assert not isinstance(info.value, NodeBug)
    d = info.value.diagnostics[0]
    assert d.node == "shadowmap" and d.pin == "far" and "must lie beyond near" in d.message
