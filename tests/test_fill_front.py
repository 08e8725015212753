"""FillFront (MRT) against analytic geometry and float64 NumPy shading."""
from __future__ import annotations

import contextlib
import json
import math
import textwrap

import numpy as np
import pytest
from PIL import Image

from helpers import snapping_slack
from mre_graph.errors import NodeError
from mre_graph.imageio import srgb_to_linear
from mre_graph.render.transforms import look_at
from oracles import trs
from mre_graph.session import Session

W, H = 96, 64
FOV = 50.0
EYE, TARGET = np.array([0.3, 2.5, 4.0]), np.array([0.0, 0.5, 0.0])


def open_front(tmp_path, objects: str, shader="Constant_MRT", light="", extra_links="", size=(W, H),
               camera=f"position: {EYE.tolist()}, target: {TARGET.tolist()}, fov: {FOV}", **kw):
    """A FillFront session over ``objects``; the caller closes it (``with open_front(...) as s``, or
    the ``front`` fixture, which closes it at the test's end)."""
    text = textwrap.dedent(f"""\
        mre: 1
        settings: {{size: [{size[0]}, {size[1]}]}}
        nodes:
          cam: {{type: Camera, {camera}}}
          scene:
            type: Scene
            objects:
        """) + textwrap.indent(textwrap.dedent(objects).strip() + "\n", "      ") + textwrap.dedent(f"""\
          front: {{type: FillFront, shader: {shader}, background: [0.1, 0.2, 0.3, 1]}}
        {textwrap.indent(light, '  ')}
        links:
          - scene.scene -> front.scene
          - cam.camera -> front.camera
        {extra_links}
        outputs: {{color: front.color, position: front.position, normal: front.normal, depth: front.depth}}
        """)
    return Session.from_text(text, base_dir=tmp_path, **kw)


@pytest.fixture
def front(gpu):
    """``front(tmp_path, objects, ...)``: ``open_front`` with the same arguments and return value, the
    session closed when the test ends, passed or failed."""
    with contextlib.ExitStack() as opened:
        def open_(*args, **kwargs) -> Session:
            return opened.enter_context(open_front(*args, **kwargs))
        yield open_


def view_rays(w=W, h=H, fov=FOV):
    """Unnormalised view-space ray directions through pixel centres (row 0 = top), z = -1."""
    t = math.tan(math.radians(fov) / 2)
    x = ((np.arange(w) + 0.5) / w * 2 - 1) * t * w / h
    y = (1 - (np.arange(h) + 0.5) / h * 2) * t
    gx, gy = np.meshgrid(x, y)
    return np.stack([gx, gy, -np.ones_like(gx)], axis=2)


def to_view(points, view):
    return points @ view[:3, :3].T + view[:3, 3]


def test_plane_and_sphere_positions_match_ray_intersections(front, tmp_path, gpu):
    segments = 128
    s = front(tmp_path, f"""
        - {{primitive: plane, size: [40, 0, 40]}}
        - {{primitive: sphere, radius: 0.7, segments: {segments}, translate: [0.2, 0.7, 0.1]}}
        """)
    out = s.render()
    view = look_at(EYE, TARGET)
    d = view_rays()
    # plane y = 0 and sphere, in view space (float64)
    n_plane = view[:3, :3] @ [0, 1, 0]
    p0 = view[:3, 3]  # world origin in view space
    t_plane = (p0 @ n_plane) / (d @ n_plane)
    centre = to_view(np.array([0.2, 0.7, 0.1]), view)
    r = 0.7
    b = d @ centre
    a = np.einsum("ijk,ijk->ij", d, d)
    disc = b * b - a * (centre @ centre - r * r)
    t_sphere = np.where(disc >= 0, (b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
    hit_world = EYE + (d * t_plane[..., None]) @ view[:3, :3]  # view -> world (rotation part)
    t_plane = np.where((t_plane > 0) & np.all(np.abs(hit_world[..., [0, 2]]) < 19.5, axis=-1), t_plane, np.inf)
    t = np.minimum(t_plane, t_sphere)
    expected = d * t[..., None]
    pos = out["position"].astype(np.float64)
    hit_sphere = t_sphere < t_plane
    # at the sphere's silhouette the tessellated mesh and the true sphere cover different pixels
    margin = disc / (a * r * r) > 0.05
    plane_px = (~hit_sphere) & np.isfinite(t_plane) & (np.abs(disc) / (a * r * r) > 0.05)
    assert plane_px.sum() > 1000 and np.all(pos[plane_px, 3] == 1.0)
    rel = np.linalg.norm(pos[plane_px, :3] - expected[plane_px], axis=1) / np.linalg.norm(expected[plane_px], axis=1)
    # only the rasteriser's interpolation is left: ~1e-6 on llvmpipe, ~1e-4 measured on NVIDIA
    assert rel.max() < 2e-4
    # sphere: the mesh lies within the sagitta of the true sphere; along the ray that grows as 1/cos
    normal = (expected - centre) / r
    cos = np.abs(np.einsum("ijk,ijk->ij", normal, -d / np.sqrt(a)[..., None]))
    sphere_px = hit_sphere & margin & (cos > 0.3)
    sagitta = r * (1 - math.cos(math.pi / (segments // 2)))
    err = np.linalg.norm(pos[..., :3] - expected, axis=2)
    assert sphere_px.sum() > 300
    assert np.all(err[sphere_px] <= sagitta / cos[sphere_px] + 1e-5)


def test_background_is_exactly_zero(front, tmp_path, gpu):
    s = front(tmp_path, "- {primitive: sphere, radius: 0.5, translate: [0, 0.5, 0]}")
    out = s.render()
    bg = out["position"][..., 3] == 0
    assert 0.3 < bg.mean() < 0.99
    assert np.all(out["position"][bg] == 0) and np.all(out["normal"][bg] == 0)
    np.testing.assert_allclose(out["color"][bg], np.broadcast_to([0.1, 0.2, 0.3, 1], (bg.sum(), 4)), rtol=1e-3)
    assert np.all(out["depth"][bg] == 1.0) and np.all(out["depth"][~bg] < 1.0)
    assert set(np.unique(out["position"][..., 3])) == {0.0, 1.0}


def _ellipsoid_normals(points_world, centre, radii):
    g = (points_world - centre) / np.asarray(radii) ** 2
    return g / np.linalg.norm(g, axis=-1, keepdims=True)


def test_normals_under_non_uniform_scale_and_instancing(front, tmp_path, gpu):
    segments = 128
    s = front(tmp_path, f"""
        - primitive: sphere
          radius: 1
          segments: {segments}
          translate: [[-1.1, 0.5, 0], [0.9, 0.6, -0.3]]
          scale: [[0.5, 0.5, 0.5], [1.0, 0.35, 0.6]]
        """, size=(128, 96))
    out = s.render()
    view = look_at(EYE, TARGET)
    world = np.linalg.inv(view)
    pos = out["position"].astype(np.float64)
    nrm = out["normal"].astype(np.float64)
    hit = pos[..., 3] == 1
    pw = pos[..., :3] @ world[:3, :3].T + world[:3, 3]
    errors = []
    for centre, radii in (([-1.1, 0.5, 0], [0.5] * 3), ([0.9, 0.6, -0.3], [1.0, 0.35, 0.6])):
        centre = np.array(centre)
        inside = np.sum(((pw - centre) / radii) ** 2, axis=-1)
        mine = hit & (np.abs(inside - 1) < 0.01)
        true_world = _ellipsoid_normals(pw[mine], centre, radii)
        true_view = true_world @ view[:3, :3].T
        got = nrm[mine][:, :3] / np.linalg.norm(nrm[mine][:, :3], axis=1, keepdims=True)
        angle = np.degrees(np.arccos(np.clip(np.sum(got * true_view, axis=1), -1, 1)))
        assert mine.sum() > 200
        errors.append(angle)
    # interpolated vertex normals of a 128-sector sphere: within about one sector step (2.8 deg)
    # even after squashing; the object's own matrix instead of its inverse transpose would be off by >10 deg
    assert max(e.max() for e in errors) < 360 / segments
    assert np.percentile(np.concatenate(errors), 50) < 0.5


def test_gi_flag_in_normal_alpha(front, tmp_path, gpu):
    s = front(tmp_path, """
        - {primitive: box, translate: [-0.8, 0.5, 0], gi: 0}
        - {primitive: box, translate: [0.8, 0.5, 0], gi: 1}
        """)
    out = s.render()
    view = look_at(EYE, TARGET)
    world = np.linalg.inv(view)
    pw = out["position"][..., :3].astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    hit = out["position"][..., 3] == 1
    left, right = hit & (pw[..., 0] < -0.2), hit & (pw[..., 0] > 0.2)
    assert left.sum() > 100 and right.sum() > 100
    assert np.all(out["normal"][left, 3] == 0.0) and np.all(out["normal"][right, 3] == 1.0)


def _shade_phong(albedo, n, l, v, light_col, ambient, spec, power, att):
    nl = np.maximum(np.sum(n * l, axis=-1), 0)
    r = 2 * np.sum(n * l, axis=-1, keepdims=True) * n - l
    s = np.where(nl > 0, np.maximum(np.sum(r * v, axis=-1), 0) ** power, 0)
    return albedo * (ambient + light_col * (nl * att)[..., None]) + spec * light_col * (s * att)[..., None]


BOXES = """
- {primitive: plane, size: [10, 0, 10], color: [0.6, 0.5, 0.4], specular: [0.3, 0.3, 0.3], power: 12}
- {primitive: box, size: [1, 1, 1], translate: [-0.7, 0.5, 0], rotate: [0, 30, 0], color: [0.2, 0.5, 0.9], specular: [0.8, 0.8, 0.8], power: 40}
- {primitive: box, size: [0.8, 1.4, 0.8], translate: [0.9, 0.7, -0.4], rotate: [10, -20, 5], color: [0.9, 0.3, 0.2], specular: [0.5, 0.5, 0.5], power: 8}
"""
# exact normals everywhere (planes and boxes): the only error left is the fp16 colour target
MATERIALS = [((0.6, 0.5, 0.4), (0.3,) * 3, 12.0), ((0.2, 0.5, 0.9), (0.8,) * 3, 40.0), ((0.9, 0.3, 0.2), (0.5,) * 3, 8.0)]


def _material_ids(pw):
    """Which object each world point lies on: 0 plane, 1 first box, 2 second box."""
    ids = np.zeros(pw.shape[:-1], int)
    for k, (t, r, size) in enumerate((([-0.7, 0.5, 0], [0, 30, 0], [1, 1, 1]),
                                      ([0.9, 0.7, -0.4], [10, -20, 5], [0.8, 1.4, 0.8])), start=1):
        inv = np.linalg.inv(trs(t, r))
        local = pw @ inv[:3, :3].T + inv[:3, 3]
        ids[np.all(np.abs(local) <= np.array(size) / 2 + 1e-3, axis=-1)] = k
    return ids


@pytest.mark.parametrize("kind", ["directional", "point"])
def test_phong_shading_matches_float64(front, tmp_path, gpu, kind):
    if kind == "directional":
        light = "sun: {type: DirectionalLight, direction: [-0.4, -1, -0.6], color: [1, 0.9, 0.8], intensity: 2.5, ambient: [0.1, 0.12, 0.15]}"
        shader, link = "PhongDirectional_MRT", "  - sun.light -> front.light"
    else:
        light = "lamp: {type: PointLight, position: [0.5, 2.2, 1.5], color: [1, 0.9, 0.8], intensity: 6, attenuation: [1, 0.4, 0.6], ambient: [0.1, 0.12, 0.15]}"
        shader, link = "PhongPoint_MRT", "  - lamp.light -> front.light"
    s = front(tmp_path, BOXES, shader=shader, light=light, extra_links=link, size=(128, 96))
    out = s.render()
    view = look_at(EYE, TARGET)
    world = np.linalg.inv(view)
    hit = out["position"][..., 3] == 1
    pw = out["position"][..., :3].astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    ids = _material_ids(pw)
    normals = np.zeros_like(pw)
    normals[ids == 0] = [0, 1, 0]
    for k, (t, r) in enumerate(((([-0.7, 0.5, 0]), [0, 30, 0]), (([0.9, 0.7, -0.4]), [10, -20, 5])), start=1):
        m = trs(t, r)
        inv = np.linalg.inv(m)
        local = pw[ids == k] @ inv[:3, :3].T + inv[:3, 3]
        half = np.array([[0.5, 0.5, 0.5], [0.4, 0.7, 0.4]][k - 1])
        face = np.argmax(np.abs(local) / half, axis=1)
        n_local = np.zeros_like(local)
        n_local[np.arange(len(local)), face] = np.sign(local[np.arange(len(local)), face])
        normals[ids == k] = n_local @ m[:3, :3].T
    # skip pixels on box edges (the face is ambiguous there) and silhouettes
    gl_normals_world = out["normal"][..., :3].astype(np.float64) @ world[:3, :3].T
    agree = np.sum(gl_normals_world * normals, axis=-1) > 0.999
    sample = hit & agree
    assert sample.sum() > 3000
    albedo = np.array([m[0] for m in MATERIALS])[ids]
    spec = np.array([m[1] for m in MATERIALS])[ids]
    power = np.array([m[2] for m in MATERIALS])[ids]
    v = EYE - pw
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    col = np.array([1, 0.9, 0.8])
    if kind == "directional":
        col = col * 2.5
        l = -np.array([-0.4, -1, -0.6]) / np.linalg.norm([-0.4, -1, -0.6])
        l = np.broadcast_to(l, pw.shape)
        att = np.ones(pw.shape[:-1])
    else:
        col = col * 6
        to_light = np.array([0.5, 2.2, 1.5]) - pw
        dist = np.linalg.norm(to_light, axis=-1)
        l = to_light / dist[..., None]
        att = 1 / (1 + 0.4 * dist + 0.6 * dist ** 2)
    ref = _shade_phong(albedo, normals, l, v, col, np.array([0.1, 0.12, 0.15]), spec, power, att)
    got = out["color"][..., :3].astype(np.float64)
    err = np.abs(got[sample] - ref[sample]) / (np.abs(ref[sample]) + 1e-3)
    assert err.max() < 3 * 2 ** -11, err.max()  # a few fp16 roundings (colour target and inputs)


def _checker_png(path, n=8, size=64):
    cells = (np.indices((size, size)) // (size // n)).sum(axis=0) % 2
    rgb = np.where(cells[..., None] == 1, [230, 40, 40], [20, 200, 60]).astype(np.uint8)
    rgb[: size // n, : size // n] = [255, 255, 0]  # top-left cell marks orientation
    Image.fromarray(rgb).save(path)
    return rgb


def _plane_uv_lookup(rgb, u, v):
    """Nearest texel at (u, v) with v = 1 at the image's top row (OpenGL convention)."""
    size = rgb.shape[0]
    col = np.clip((u % 1.0) * size, 0, size - 1).astype(int)
    row = np.clip((1 - v % 1.0) * size, 0, size - 1).astype(int)
    return srgb_to_linear(rgb[row, col] / 255.0)


@pytest.mark.parametrize("tex", [dict(scale=(1, 1), offset=(0, 0)), dict(scale=(2, 3), offset=(0.25, 0.5))])
def test_texture_mapping_and_tex_transform(front, tmp_path, gpu, tex):
    rgb = _checker_png(tmp_path / "checker.png")
    cam = "position: [0, 6, 0.001], target: [0, 0, 0], fov: 60"
    s = front(tmp_path, f"""
        - {{primitive: plane, size: [4, 0, 4], color: [1, 1, 1], texture: checker.png, tex_scale: {list(tex['scale'])}, tex_offset: {list(tex['offset'])}}}
        """, camera=cam, size=(160, 160))
    out = s.render()
    view = look_at([0, 6, 0.001], [0, 0, 0])
    world = np.linalg.inv(view)
    pw = out["position"][..., :3].astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    hit = out["position"][..., 3] == 1
    u0, v0 = (pw[..., 0] + 2) / 4, 1 - (pw[..., 2] + 2) / 4  # the plane's uv layout
    u = u0 * tex["scale"][0] + tex["offset"][0]
    v = v0 * tex["scale"][1] + tex["offset"][1]
    # stay away from cell borders, where (trilinear) filtering mixes neighbours
    fu, fv = (u * 8) % 1.0, (v * 8) % 1.0
    inner = hit & (np.abs(fu - 0.5) < 0.15) & (np.abs(fv - 0.5) < 0.15)
    assert inner.sum() > 500
    ref = _plane_uv_lookup(rgb, u, v)
    np.testing.assert_allclose(out["color"][inner][:, :3], ref[inner], rtol=3e-3, atol=2e-3)


def test_gltf_with_texture(front, tmp_path, gpu):
    import trimesh
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    rgb = _checker_png(tmp_path / "tex.png", n=4, size=32)
    verts = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    material = PBRMaterial(baseColorTexture=Image.fromarray(rgb), baseColorFactor=[255, 255, 255, 255])
    mesh = trimesh.Trimesh(verts, faces, visual=TextureVisuals(uv=uv, material=material), process=False)
    mesh.export(tmp_path / "quad.glb")
    cam = "position: [0, 3, 0.001], target: [0, 0, 0], fov: 60"
    s = front(tmp_path, "- {file: quad.glb}", camera=cam, size=(96, 96))
    out = s.render()
    view = look_at([0, 3, 0.001], [0, 0, 0])
    world = np.linalg.inv(view)
    pw = out["position"][..., :3].astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    hit = out["position"][..., 3] == 1
    u, v = (pw[..., 0] + 1) / 2, (1 - pw[..., 2]) / 2  # uv of the quad above: (0,0) at x=-1, z=+1
    inner = hit & (np.abs((u * 4) % 1 - 0.5) < 0.3) & (np.abs((v * 4) % 1 - 0.5) < 0.3)
    assert inner.sum() > 500
    np.testing.assert_allclose(out["color"][inner][:, :3], _plane_uv_lookup(rgb, u, v)[inner], rtol=3e-3, atol=2e-3)


def test_back_face_culling_and_double_sided(front, tmp_path, gpu):
    cam = "position: [0, 0, 0], target: [0, 0, -1], fov: 60"
    inside = front(tmp_path, "- {primitive: box, size: [4, 4, 4]}", camera=cam, size=(32, 32))
    assert np.all(inside.render()["position"][..., 3] == 0)  # all faces point away: culled
    both = front(tmp_path, "- {primitive: box, size: [4, 4, 4], cull: none, double_sided: true}",
                 camera=cam, size=(32, 32))
    out = both.render()
    assert np.all(out["position"][..., 3] == 1)
    centre = out["normal"][16, 16, :3]
    np.testing.assert_allclose(centre, [0, 0, 1], atol=2e-3)  # flipped to face the camera


def test_camera_move_leaves_scene_and_light_clean(front, tmp_path, gpu):
    s = front(tmp_path, BOXES, shader="PhongDirectional_MRT",
              light="sun: {type: DirectionalLight}", extra_links="  - sun.light -> front.light")
    s.render()
    s.set("cam.position", [2, 3, 4])
    s.render()
    assert s.stats.ran == ["cam", "front"]


def test_missing_and_broken_mesh_files(front, tmp_path, gpu):
    s = front(tmp_path, "- {file: nowhere.glb}")
    with pytest.raises(NodeError) as info:
        s.render()
    d = info.value.diagnostics[0]
    assert d.node == "scene" and "nowhere.glb" in d.message and "not found" in d.message
    (tmp_path / "broken.obj").write_text("v 1 2\nf 1 2 9\nthis is not obj\n")
    s = front(tmp_path, "- {file: broken.obj}")
    with pytest.raises(NodeError) as info:
        s.render()
    assert "broken.obj" in str(info.value) and info.value.diagnostics[0].node == "scene"


def test_bad_object_key_is_located(front, tmp_path, gpu):
    from mre_graph.errors import PatchError
    with pytest.raises(PatchError) as info:
        front(tmp_path, """
            - {primitive: box}
            - {primitive: box, colour: [1, 0, 0]}
            """)
    d = info.value.diagnostics[0]
    assert "unknown object key 'colour'" in d.message and d.location.line == 9 and d.pin == "objects"


def test_user_mrt_shader_without_python(front, tmp_path, gpu):
    shaders = tmp_path / "my_shaders"
    shaders.mkdir()
    (shaders / "Stripes_MRT.glsl").write_text(textwrap.dedent("""\
        #include "front.glsl"
        #ifdef MRE_FRAGMENT
        void main() {
            float stripe = step(0.5, fract(PosW.x * 2.0));
            mre_write(vec4(mix(vec3(0.0), cAmb.rgb, stripe), 1.0));
        }
        #endif
        """))
    s = front(tmp_path, "- {primitive: plane, size: [6, 0, 6], color: [0.2, 0.6, 1.0], shader: Stripes_MRT}",
              camera="position: [0, 5, 0.001], target: [0, 0, 0], fov: 60", plugins=[shaders])
    out = s.render()
    view = look_at([0, 5, 0.001], [0, 0, 0])
    pw = out["position"][..., :3].astype(np.float64) @ np.linalg.inv(view)[:3, :3].T + np.linalg.inv(view)[:3, 3]
    hit = out["position"][..., 3] == 1
    f = (pw[..., 0] * 2) % 1
    on, off = hit & (np.abs(f - 0.75) < 0.2), hit & (np.abs(f - 0.25) < 0.2)
    np.testing.assert_allclose(out["color"][on][:, :3], np.broadcast_to([0.2, 0.6, 1.0], (on.sum(), 3)), rtol=2e-3)
    assert np.all(out["color"][off][:, :3] == 0)


def test_light_kind_mismatch_is_an_error(front, tmp_path, gpu):
    s = front(tmp_path, "- {primitive: box}", shader="PhongPoint_MRT",
              light="sun: {type: DirectionalLight}", extra_links="  - sun.light -> front.light")
    with pytest.raises(NodeError, match="needs a point light, got a directional light"):
        s.render()


def test_unwanted_buffers_are_not_allocated(front, tmp_path, gpu):
    s = front(tmp_path, "- {primitive: box}")
    s.render("color")
    assert s.stats.texture_bytes["live"] == W * H * 8  # colour only; position, normal, depth not kept


@pytest.mark.parametrize("suffix", ["obj", "ply", "stl", "off", "glb"])
def test_mesh_file_formats_draw_like_the_primitive(front, tmp_path, gpu, suffix):
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 0.6, 0.8))
    box.apply_translation([0.2, 0.3, -0.1])
    box.export(tmp_path / f"box.{suffix}")
    from_file = front(tmp_path, f"- {{file: box.{suffix}}}").render()
    primitive = front(tmp_path, "- {primitive: box, size: [1, 0.6, 0.8], translate: [0.2, 0.3, -0.1]}").render()
    a, b = from_file["position"], primitive["position"]
    assert (a[..., 3] == 1).sum() > 150
    np.testing.assert_array_equal(a[..., 3], b[..., 3])
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_gltf_camera(front, tmp_path, gpu):
    import trimesh

    scene = trimesh.Scene(trimesh.creation.box())
    scene.camera = trimesh.scene.Camera(fov=(60, 45), z_near=0.05, z_far=50)
    world = np.linalg.inv(look_at([0, 0, 5], [0, 0, 0]))
    scene.graph[scene.camera.name] = world
    scene.export(tmp_path / "cam.glb")
    s = front(tmp_path, "- {primitive: box}", camera="file: cam.glb")
    s.render()
    cam = s.value("cam.camera")[0]
    np.testing.assert_allclose(cam.view, look_at([0, 0, 5], [0, 0, 0]), atol=1e-6)
    # trimesh writes no zfar: a glTF camera without one is infinite, we clip at the default 1000
    assert cam.fov == pytest.approx(45) and cam.near == pytest.approx(0.05) and cam.far == pytest.approx(1000)


def test_mesh_and_group_nodes_with_animated_instances(sessions, tmp_path, gpu):
    s = sessions.text(textwrap.dedent("""\
        mre: 1
        settings: {size: [64, 48], fps: 10}
        nodes:
          cam: {type: Camera, position: [0, 2, 6], target: [0, 0.5, 0]}
          lfo: {type: LFO, period: 1}
          x: {type: Math, op: multiply, b: 2}
          v: {type: Vector, y: 0.5}
          mover: {type: Mesh, primitive: sphere, radius: 0.3}
          floor: {type: Mesh, primitive: plane, size: [8, 0, 8]}
          both: {type: Group}
          front: {type: FillFront, shader: Constant_MRT}
        links:
          - lfo.output -> x.a
          - x.output -> v.x
          - v.xyz -> mover.translate
          - mover.scene -> both.input1
          - floor.scene -> both.input2
          - both.scene -> front.scene
          - cam.camera -> front.camera
        outputs: {position: front.position}
        """), base_dir=tmp_path)
    centres = []
    for frame in range(3):
        pos = s.render("position", frame=frame)
        if frame:
            assert s.stats.ran == ["lfo", "x", "v", "mover", "both", "front"]  # the floor stays cached
        world = np.linalg.inv(look_at([0, 2, 6], [0, 0.5, 0]))
        pw = pos[..., :3].astype(np.float64) @ world[:3, :3].T + world[:3, 3]
        on_sphere = (pos[..., 3] == 1) & (pw[..., 1] > 0.05)
        centres.append(pw[on_sphere, 0].mean())
    assert centres[0] == pytest.approx(0.0, abs=0.05)
    assert centres[1] == pytest.approx(0.2, abs=0.05) and centres[2] == pytest.approx(0.4, abs=0.05)
    cache = s.scheduler.states["mover"].resources.cache
    assert [k[0] for k in cache] == ["primitive"]  # the sphere's buffers were reused every frame


def test_half_float_position_buffer(sessions, tmp_path, gpu):
    text = textwrap.dedent("""\
        mre: 1
        settings: {size: [32, 32]}
        nodes:
          cam: {type: Camera, position: [0, 1, 3], target: [0, 0, 0]}
          scene: {type: Mesh, primitive: sphere}
          front: {type: FillFront, shader: Constant_MRT, position_format: FMT}
        links: [scene.scene -> front.scene, cam.camera -> front.camera]
        outputs: {position: front.position}
        """)
    full = sessions.text(text.replace("FMT", "rgba32f"), base_dir=tmp_path)
    half = sessions.text(text.replace("FMT", "rgba16f"), base_dir=tmp_path)
    a, b = full.render("position"), half.render("position")
    assert half.stats.texture_bytes["live"] < full.stats.texture_bytes["live"]
    np.testing.assert_allclose(b, a, rtol=2 ** -10, atol=1e-4)


def test_front_patch_writes_each_buffer(mre, tmp_path):
    from mre_graph.imageio import read_exr
    from mre_graph.resources import resource_dir

    patch = resource_dir("patches") / "front.yaml"
    for name in ("color", "position", "normal"):
        r = mre("render", patch, "--output", name, "-o", f"{name}.exr", "--size", "64x36")
        assert r.returncode == 0, r.stderr
    position = read_exr(tmp_path / "position.exr")
    normal = read_exr(tmp_path / "normal.exr")
    color = read_exr(tmp_path / "color.exr")
    hit = position[..., 3] == 1
    assert 0.3 < hit.mean() < 1 and np.all(position[hit, 2] < 0)  # in front of the camera: z < 0
    np.testing.assert_allclose(np.linalg.norm(normal[hit, :3], axis=1), 1, atol=2e-3)
    assert np.all(color[hit, :3] > 0) and np.all(np.isfinite(color))


# -- accuracy: file normals, crease angle, a second scene, large world coordinates -------------------
def _coarse_sphere_file(path):
    """A 6 x 12 UV sphere with its analytic (smooth) normals, written by trimesh."""
    import trimesh

    from mre_graph.render.geometry import uv_sphere
    positions, normals, _, faces = uv_sphere(1.0, 12)
    trimesh.Trimesh(positions, faces, vertex_normals=normals, process=False).export(path)


def _front_of_mesh(tmp_path, pins: str, size=(128, 96)):
    with Session.from_text(textwrap.dedent(f"""\
        mre: 1
        settings: {{size: [{size[0]}, {size[1]}]}}
        nodes:
          cam: {{type: Camera, position: [1.2, 1.5, 3.2], target: [0.1, 0.2, 0], fov: 45}}
          mesh: {{type: Mesh, {pins}, translate: [0.1, 0.2, 0], rotate: [10, 20, 0], scale: [1, 0.8, 1.1]}}
          front: {{type: FillFront, shader: Constant_MRT}}
        links: [mesh.scene -> front.scene, cam.camera -> front.camera]
        outputs: {{normal: front.normal, position: front.position}}
        """), base_dir=tmp_path) as s:
        out = s.render()
        scene, cam = s.value("mesh.scene")[0], s.value("cam.camera")[0]
    return out, scene, cam


def _angles(a, b):
    """Angles in degrees between unit-ish vectors (robust near 0)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


@pytest.mark.parametrize("suffix", ["obj", "ply", "glb"])
def test_file_normals_are_used(tmp_path, gpu, suffix):
    """OBJ vn, PLY nx ny nz and glTF NORMAL reach the normal buffer: at every covered pixel it is
    the file's normals interpolated over the triangle the pixel's ray hits (ray-cast barycentrics),
    within fp16 precision. Recomputed crease-split normals were up to 17 degrees off here."""
    from raycast import gbuffer_reference
    _coarse_sphere_file(tmp_path / f"sphere.{suffix}")
    out, scene, cam = _front_of_mesh(tmp_path, f"file: sphere.{suffix}")
    data = scene.objects[0].mesh.data
    # the file's normals are the analytic ones: the unit sphere's positions
    np.testing.assert_allclose(data.normals, data.positions / np.linalg.norm(data.positions, axis=1)[:, None],
                               atol=1e-6)
    hit, _, normal = gbuffer_reference(scene, cam, (128, 96))
    drawn = out["position"][..., 3] == 1
    covered = hit & drawn
    # coverage as the ray cast's, but for silhouette pixels whose centre lies within the
    # rasteriser's vertex snapping (1/256 pixel) of an edge: drivers snap and round differently
    assert covered.sum() > 2000 and np.mean(hit != drawn) < 0.002
    got = out["normal"][..., :3].astype(np.float64)
    slack = snapping_slack(normal, hit)[covered]
    error = np.abs(got[covered] - normal[covered]).max(axis=1) - slack
    worst = np.argmax(error)
    assert error.max() < 2 * 2 ** -11, (error.max(), slack[worst], np.median(slack))  # fp16 storage of components < 1
    assert np.all(_angles(got[covered], normal[covered]) < 0.1 + np.degrees(slack))


def test_crease_angle_for_files_without_normals(tmp_path, gpu):
    """STL carries no vertex normals: they are computed, split where faces fold more than the
    ``crease`` pin. crease 0 shades every triangle flat; 180 smooths the whole sphere."""
    import trimesh

    from mre_graph.render.geometry import uv_sphere
    from raycast import gbuffer_reference
    positions, _, _, faces = uv_sphere(1.0, 12)
    trimesh.Trimesh(positions, faces, process=False).export(tmp_path / "sphere.stl")
    flat, scene, cam = _front_of_mesh(tmp_path, "file: sphere.stl, crease: 0")
    hit, _, face_interp = gbuffer_reference(scene, cam, (128, 96))
    got = flat["normal"][..., :3].astype(np.float64)
    covered = hit & (flat["position"][..., 3] == 1)
    # crease 0: the vertex normals of each triangle are its face normal
    tri = scene.objects[0].world_triangles()
    assert len(scene.objects[0].mesh.data.positions) == 3 * len(tri)
    assert _angles(got[covered], face_interp[covered]).max() < 0.1
    smooth, scene, _ = _front_of_mesh(tmp_path, "file: sphere.stl, crease: 180")
    hit, _, interp = gbuffer_reference(scene, cam, (128, 96))
    data = scene.objects[0].mesh.data  # STL is a triangle soup: smoothing works across equal positions
    _, point = np.unique(data.positions, axis=0, return_inverse=True)
    for k in np.unique(point.ravel())[:20]:
        same = data.normals[point.ravel() == k]
        assert len(same) > 1 and np.ptp(same, axis=0).max() < 1e-9
    got = smooth["normal"][..., :3].astype(np.float64)
    assert _angles(got[covered], interp[covered]).max() < 0.1
    assert _angles(got[covered], face_interp[covered]).max() > 10  # and it is not flat


def test_uv_seams_are_not_creases(tmp_path, gpu):
    """A UV sphere file with uvs and no normals has its seam vertices duplicated; computed
    normals are smoothed across positions, so the seam shades like the rest of the sphere."""
    import trimesh
    from trimesh.visual import TextureVisuals

    from mre_graph.render.geometry import uv_sphere
    positions, _, uvs, faces = uv_sphere(1.0, 48)
    trimesh.Trimesh(positions, faces, visual=TextureVisuals(uv=uvs), process=False).export(
        tmp_path / "sphere.obj", include_normals=False)
    out, scene, cam = _front_of_mesh(tmp_path, "file: sphere.obj")
    data = scene.objects[0].mesh.data
    assert data.uvs.shape == (len(data.positions), 2)
    # every sector of the sphere is the same, so the normals on the seam meridian (phi = 0, where
    # the vertices are duplicated) are those of the next meridian rotated back by one sector
    phi = np.arctan2(-data.positions[:, 2], data.positions[:, 0]) % (2 * np.pi)
    ring = np.round(data.positions[:, 1], 9)
    step = 2 * np.pi / 48
    seam = (np.minimum(phi, 2 * np.pi - phi) < 1e-6) & (np.abs(ring) < 0.999)
    c, s_ = math.cos(-step), math.sin(-step)
    back = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])
    errors = []
    for k in np.flatnonzero(seam):
        nxt = np.flatnonzero((np.abs(phi - step) < 1e-6) & (np.abs(ring - ring[k]) < 1e-7))
        errors.append(_angles(data.normals[k], data.normals[nxt[0]] @ back.T))
    assert len(errors) >= 2 * 20
    assert max(errors) < 1e-3, max(errors)  # ~2 degrees when each copy was smoothed on its own side
    got = out["normal"][..., :3].astype(np.float64)
    assert np.all(np.isfinite(got))


def _courtyard():
    from test_ssao import COURTYARD
    return COURTYARD


def test_gbuffer_matches_ray_casting_on_a_second_scene(tmp_path, gpu):
    """The courtyard scene (stairs, tori, capsule, touching spheres, instanced boxes): position and
    normal buffers against ray casting through every pixel centre, and the same coverage."""
    from raycast import gbuffer_reference
    size = (160, 96)
    with open_front(tmp_path, _courtyard(), size=size,
                    camera="position: [5.5, 3.2, 6.5], target: [0, 0.6, -0.3], fov: 45") as s:
        out = s.render()
        scene, cam = s.value("scene.scene")[0], s.value("cam.camera")[0]
    hit, pos, normal = gbuffer_reference(scene, cam, size)
    drawn = out["position"][..., 3] == 1
    assert hit.sum() > 0.6 * hit.size
    assert np.mean(hit != drawn) < 0.002  # silhouette pixels whose centre lies within float error of an edge
    both = hit & drawn
    got = out["position"][..., :3].astype(np.float64)
    rel = np.linalg.norm(got[both] - pos[both], axis=1) / np.linalg.norm(pos[both], axis=1)
    rel = np.maximum(rel - snapping_slack(pos, hit)[both] / np.linalg.norm(pos[both], axis=1), 0.0)
    # a pixel whose centre lies right on an edge between two surfaces at different depths may take
    # either: look at the rest
    assert np.percentile(rel, 99) < 1e-5 and np.mean(rel > 1e-3) < 0.002, (np.percentile(rel, 99), rel.max())
    nrm = out["normal"][..., :3].astype(np.float64)
    same_surface = both & (np.linalg.norm(got - pos, axis=-1) < 1e-4 * np.linalg.norm(pos, axis=-1))
    angle = _angles(nrm[same_surface], normal[same_surface])
    # on a box's edge the ray and the rasteriser may pick different faces at the same point
    assert np.percentile(angle, 99) < 0.1 and np.mean(angle > 0.1) < 0.003, (np.percentile(angle, 99),
                                                                            np.mean(angle > 0.1))


def _far_patch(offset, size=(160, 120)):
    o = np.array([offset, 0.0, offset])
    eye, target = np.array([0.3, 2.5, 4.0]) + o, np.array([0.0, 0.5, 0.0]) + o
    return textwrap.dedent(f"""\
        mre: 1
        settings: {{size: [{size[0]}, {size[1]}]}}
        nodes:
          cam: {{type: Camera, position: {eye.tolist()}, target: {target.tolist()}, fov: 50}}
          scene:
            type: Scene
            objects:
              - {{primitive: plane, size: [40, 0, 40], translate: {o.tolist()}}}
              - {{primitive: sphere, radius: 0.7, segments: 64, translate: {(o + [0.2, 0.7, 0.1]).tolist()}}}
              - {{primitive: box, size: [0.6, 0.6, 0.6], translate: {(o + [-1.2, 0.3, 0.4]).tolist()}, rotate: [0, 30, 0]}}
          front: {{type: FillFront, shader: Constant_MRT}}
        links: [scene.scene -> front.scene, cam.camera -> front.camera]
        outputs: {{position: front.position, normal: front.normal}}
        """)


def _gbuffer_errors(tmp_path, offset):
    from raycast import gbuffer_reference
    with Session.from_text(_far_patch(offset), base_dir=tmp_path) as s:
        out = s.render()
        scene, cam = s.value("scene.scene")[0], s.value("cam.camera")[0]
    hit, pos, normal = gbuffer_reference(scene, cam, (160, 120))
    both = hit & (out["position"][..., 3] == 1)
    got = out["position"][..., :3].astype(np.float64)
    rel = np.linalg.norm(got - pos, axis=-1) / np.maximum(np.linalg.norm(pos, axis=-1), 1e-30)
    on_surface = both & (rel < 1e-2)  # leave out pixels whose centre is on an edge between surfaces
    angle = _angles(out["normal"][..., :3].astype(np.float64), normal)
    return rel[on_surface], angle[on_surface], both.sum(), out


@pytest.mark.parametrize("offset", [1e4, 1e5])
def test_far_from_the_origin_the_gbuffer_keeps_its_precision(tmp_path, gpu, offset):
    """Scene and camera moved to (offset, 0, offset): the draws are camera-relative (model-view
    composed in float64), so positions and normals stay within 2x of the same scene at the origin
    (with world transforms in float32 they were 6e-3 relative and 5 degrees off at 1e5)."""
    rel0, ang0, n0, out0 = _gbuffer_errors(tmp_path, 0.0)
    rel, ang, n, out = _gbuffer_errors(tmp_path, offset)
    assert abs(n - n0) <= 2 and len(rel) > 0.95 * n0
    assert rel.max() <= 2 * rel0.max() + 1e-7, (rel.max(), rel0.max())
    assert np.percentile(rel, 99) <= 2 * np.percentile(rel0, 99) + 1e-7
    assert ang.max() <= 2 * ang0.max() + 0.01, (ang.max(), ang0.max())


def test_absolute_world_position_for_material_shaders(tmp_path, gpu):
    """World space in material shaders is camera-relative; mre_position_absolute() (PosW +
    worldOrigin) gives absolute coordinates: stripes at absolute x stay put when the camera moves."""
    shaders = tmp_path / "my_shaders"
    shaders.mkdir()
    (shaders / "WorldStripes_MRT.glsl").write_text(textwrap.dedent("""\
        #include "front.glsl"
        #ifdef MRE_FRAGMENT
        void main() {
            float stripe = step(0.5, fract(mre_position_absolute().x * 2.0));
            mre_write(vec4(vec3(stripe) + 0.0 * camPos, 1.0));
        }
        #endif
        """))
    for x in (0.0, 1000.3):
        cam = f"position: [{x}, 5, 0.001], target: [{x}, 0, 0], fov: 60"
        with open_front(tmp_path, f"- {{primitive: plane, size: [6, 0, 6], translate: [{x}, 0, 0], shader: WorldStripes_MRT}}",
                        camera=cam, plugins=[shaders]) as s:
            out = s.render()
            cam_value = s.value("cam.camera")[0]
        pw = out["position"][..., :3].astype(np.float64) @ cam_value.world[:3, :3].T + cam_value.world[:3, 3]
        f = (pw[..., 0] * 2) % 1
        hit = out["position"][..., 3] == 1
        on, off = hit & (np.abs(f - 0.75) < 0.2), hit & (np.abs(f - 0.25) < 0.2)
        assert on.sum() > 300 and off.sum() > 300
        assert np.all(out["color"][on][:, 0] == 1) and np.all(out["color"][off][:, 0] == 0)


@pytest.mark.parametrize("light", ["", "PhongDirectional_MRT"])
def test_a_scene_that_runs_again_draws_as_a_fresh_session(tmp_path, gpu, light):
    """Drawers keep instance buffers and vertex arrays per place in the scene (a re-run scene
    node makes new objects over the same meshes): after edits that move objects, change their
    instance count and swap their order, every buffer equals a fresh session's, bit for bit."""
    first = [{"primitive": "box", "translate": [0, 0.5, 0]},
             {"primitive": "sphere", "radius": 0.6, "translate": [[1.2, 0.6, -0.5], [-1.3, 0.6, 0.2]]}]
    edits = [
        [{"primitive": "box", "translate": [0.3, 0.4, -0.2], "rotate": [0, 30, 0]}, first[1]],
        [first[0], {"primitive": "sphere", "radius": 0.6, "translate": [[1.2, 0.6, -0.5]]}],
        [first[1], first[0]],
    ]
    shader = light or "Constant_MRT"
    sun = "sun: {type: DirectionalLight, direction: [-0.4, -1, -0.5]}" if light else ""
    links = "  - sun.light -> front.light" if light else ""
    objects = "\n".join(f"- {json.dumps(o)}" for o in first)
    with open_front(tmp_path, objects, shader=shader, light=sun, extra_links=links) as live:
        live.render()
        for edit in edits:
            live.set("scene.objects", edit)
            got = live.render()
            with open_front(tmp_path, "\n".join(f"- {json.dumps(o)}" for o in edit), shader=shader, light=sun,
                            extra_links=links) as fresh:
                want = fresh.render()
            for name in want:
                np.testing.assert_array_equal(got[name], want[name], err_msg=f"{name} after {edit}")


@pytest.mark.parametrize("raster", ["hardware", "compute"])
def test_back_faces_are_the_far_side_of_the_visible_solid(sessions, tmp_path, gpu, raster):
    """``back`` holds the nearest back face: on a sphere the ray's far intersection (float64), always
    behind the visible front; nothing where only the one-sided ground is (w = 0 there)."""
    segments = 128
    text = textwrap.dedent(f"""\
        mre: 1
        settings: {{size: [{W}, {H}]}}
        nodes:
          cam: {{type: Camera, position: {EYE.tolist()}, target: {TARGET.tolist()}, fov: {FOV}}}
          scene:
            type: Scene
            objects:
              - {{primitive: plane, size: [40, 0, 40]}}
              - {{primitive: sphere, radius: 0.7, segments: {segments}, translate: [0.2, 0.7, 0.1]}}
          front: {{type: FillFront, shader: Constant_MRT, raster: {raster}}}
        links:
          - scene.scene -> front.scene
          - cam.camera -> front.camera
        outputs: {{back: front.back, position: front.position}}
        """)
    s = sessions.text(text, base_dir=tmp_path)
    out = s.render()
    back, position = out["back"].astype(np.float64), out["position"]
    view = look_at(EYE, TARGET)
    d = view_rays()
    centre = to_view(np.array([0.2, 0.7, 0.1]), view)
    a = np.einsum("ijk,ijk->ij", d, d)
    b = d @ centre
    disc = b * b - a * (centre @ centre - 0.49)
    inner = disc > 0.05 * a  # away from the silhouette, where the tessellation decides
    t_far = (b + np.sqrt(np.maximum(disc, 0))) / a
    want = d * t_far[..., None]
    assert inner.sum() > 300
    assert np.all(back[inner, 3] == 1)
    err = np.linalg.norm(back[inner, :3] - want[inner], axis=-1)
    assert np.percentile(err, 99) < 0.01, np.percentile(err, 99)  # a 128-segment sphere's facets: under 1e-3 r
    assert np.all(np.linalg.norm(back[inner, :3], axis=-1) > np.linalg.norm(position[inner, :3], axis=-1))
    ground_only = (position[..., 3] == 1) & (disc < -0.05 * a)
    assert ground_only.sum() > 1000 and np.all(back[ground_only] == 0)
