"""The compute raster (FillFront raster: compute) against the hardware draws, coverage counts
that prove shared edges watertight, every built-in material, and the GPU layer's compute API.

Runs unchanged on llvmpipe (two-pass 32-bit visibility) and on NVIDIA GPUs (64-bit atomics:
then the atomic64 path is compared with two_pass too)."""
from __future__ import annotations

import contextlib
import json
import textwrap

import numpy as np
import pytest

from helpers import snapping_slack
from mre_graph.context import EvalContext
from mre_graph.errors import MreError, ShaderError
from mre_graph.gl.gpu import Indirect
from mre_graph.render import visbuffer
from mre_graph.render.drawing import instance_buffer, relative_view
from mre_graph.render.geometry import MeshData, uv_sphere
from mre_graph.render.scene import GPUMesh, Material, SceneObject
from mre_graph.render.transforms import look_at, perspective

EDGE = 1 / 32  # px: a pixel whose centre lies nearer a projected edge than this is an edge pixel


# -- helpers -----------------------------------------------------------------------------------
def front_patch(objects: str, raster: str, size=(160, 96), shader="PhongDirectional_MRT",
                camera="position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38", light=None, extra_nodes="",
                extra_links="", front_pins="", extra_outputs="") -> str:
    scene = ("scene: {type: DemoScene}" if objects == "demo" else
             "scene:\n    type: Scene\n    objects:\n" + textwrap.indent(textwrap.dedent(objects).strip(), "      "))
    light = light or ("sun: {type: DirectionalLight, direction: [-0.9, -0.75, -0.25], intensity: 3.2, "
                      "ambient: [0.08, 0.08, 0.1]}")
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  cam: {{type: Camera, {camera}}}
  {light}
  {scene}
  front: {{type: FillFront, shader: {shader}, raster: {raster}, background: [0.1, 0.2, 0.3, 1]{front_pins}}}
{textwrap.indent(extra_nodes, '  ')}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - {light.split(':')[0]}.light -> front.light
{extra_links}
outputs: {{color: front.color, position: front.position, normal: front.normal, depth: front.depth{extra_outputs}}}
"""


def render(open_text, text: str, **kw):
    s = open_text(text, **kw)
    out = s.render()
    return out, s


def both(open_text, objects, plugins=(), **kw):
    hw, s = render(open_text, front_patch(objects, "hardware", **kw), plugins=plugins)
    cp, c = render(open_text, front_patch(objects, "compute", **kw), plugins=plugins)
    assert s.stats.notes["front"]["raster"] == "hardware"
    assert c.stats.notes["front"]["raster"] == "compute", c.stats.notes
    scene = c.value("scene/objects.scene" if objects == "demo" else "scene.scene")[0]
    return hw, cp, scene, c.value("cam.camera")[0]


def projected_edges(scene, camera, size) -> np.ndarray:
    """Every triangle edge of the scene in window pixels (y up), clipped to the near plane,
    plus the near plane's cut through triangles that cross it: (n, 2, 2)."""
    w, h = size
    mvp = camera.projection(w / h) @ camera.view
    tri = scene.world_triangles()
    clip = np.einsum("ij,nkj->nki", mvp, np.concatenate([tri, np.ones(tri.shape[:2] + (1,))], axis=2))
    segments = []
    for k in range(3):
        a, b = clip[:, k], clip[:, (k + 1) % 3]
        da, db = a[:, 2] + a[:, 3], b[:, 2] + b[:, 3]
        keep = (da >= 0) | (db >= 0)
        a, b, da, db = a[keep], b[keep], da[keep], db[keep]
        t = np.where(da * db < 0, da / np.where(da - db == 0, 1, da - db), 0)[:, None]
        cut = a + t * (b - a)
        segments.append((np.where((da < 0)[:, None], cut, a), np.where((db < 0)[:, None], cut, b)))
        # the near plane's own cut: where this edge crosses it
    crossing = np.sum((clip[..., 2] + clip[..., 3]) < 0, axis=1)
    for n in np.flatnonzero((crossing > 0) & (crossing < 3)):
        points = []
        for k in range(3):
            a, b = clip[n, k], clip[n, (k + 1) % 3]
            da, db = a[2] + a[3], b[2] + b[3]
            if da * db < 0:
                points.append(a + da / (da - db) * (b - a))
        if len(points) == 2:
            segments.append((points[0][None], points[1][None]))
    a = np.concatenate([s[0] for s in segments])
    b = np.concatenate([s[1] for s in segments])

    def window(c):
        return np.stack([(c[:, 0] / c[:, 3] * 0.5 + 0.5) * w, (c[:, 1] / c[:, 3] * 0.5 + 0.5) * h], axis=1)
    return np.stack([window(a), window(b)], axis=1)


def edge_distance(pixels_rc: np.ndarray, edges: np.ndarray, size) -> np.ndarray:
    """Distance (px) from each pixel centre (row, col; row 0 at the top) to the nearest edge."""
    h = size[1]
    p = np.stack([pixels_rc[:, 1] + 0.5, h - pixels_rc[:, 0] - 0.5], axis=1)
    a, b = edges[:, 0], edges[:, 1]
    ab = b - a
    out = np.empty(len(p))
    for i, q in enumerate(p):
        t = np.clip(np.sum((q - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-30), 0, 1)
        out[i] = np.sqrt(np.min(np.sum((a + t[:, None] * ab - q) ** 2, axis=1)))
    return out


def assert_same_gbuffer(hw, cp, scene, camera, size, colour_rel=1e-3):
    """The two rasters agree on every pixel whose centre is not within EDGE of a projected
    triangle edge: the same coverage, positions within 2e-5 relative (float32 interpolation),
    normals within one fp16 step, depths within 2e-6, and colours within ``colour_rel``
    relative; except that where a steep specular highlight makes the colour follow a normal's
    last float32 bits (a change of 1e-5 moves (R.V)^80 by 1e-3), up to 1 pixel in 1000 may
    differ by up to 10x that. Returns (the pixels compared, colour differences)."""
    cover_hw, cover_cp = hw["position"][..., 3] == 1, cp["position"][..., 3] == 1
    on = cover_hw & cover_cp
    pos_hw, pos_cp = hw["position"][..., :3].astype(np.float64), cp["position"][..., :3].astype(np.float64)
    rel = np.linalg.norm(pos_hw - pos_cp, axis=-1) / np.maximum(np.linalg.norm(pos_hw, axis=-1), 1e-30)
    nrm = np.abs(hw["normal"].astype(np.float64) - cp["normal"]).max(axis=-1)
    c_hw, c_cp = hw["color"][..., :3].astype(np.float64), cp["color"][..., :3].astype(np.float64)
    crel = np.abs(c_hw - c_cp).max(axis=-1) / np.maximum(np.abs(c_hw).max(axis=-1), 1e-3)
    depth = np.abs(hw["depth"][..., 0].astype(np.float64) - cp["depth"][..., 0])
    # the hardware may interpolate over vertices snapped to its sub-pixel grid (NVIDIA does), the
    # compute raster interpolates over the exact ones: allow what a sub-pixel's shift moves each value
    slack_pos = snapping_slack(pos_hw, cover_hw) / np.maximum(np.linalg.norm(pos_hw, axis=-1), 1e-30)
    slack_nrm = snapping_slack(hw["normal"][..., :3], cover_hw)
    slack_col = snapping_slack(c_hw, cover_hw) / np.maximum(np.abs(c_hw).max(axis=-1), 1e-3)
    crel = np.maximum(crel - slack_col, 0.0)
    bad = (cover_hw != cover_cp) | (on & ((rel > 2e-5 + slack_pos) | (nrm > 2 * 2 ** -11 + slack_nrm)
                                          | (crel > 10 * colour_rel)))
    bad |= ~cover_hw & ~cover_cp & (np.abs(hw["color"] - cp["color"]).max(axis=-1) > 0)
    bad |= depth > np.where(on, 2e-6 + snapping_slack(hw["depth"][..., 0], cover_hw), 0)
    assert on.sum() > 0.2 * on.size
    flagged = np.argwhere(bad)
    assert len(flagged) <= 0.01 * on.sum(), (len(flagged), on.sum())
    edges = projected_edges(scene, camera, size)
    if len(flagged):
        distance = edge_distance(flagged, edges, size)
        far = flagged[distance > EDGE]
        assert len(far) == 0, (far[:10], distance[distance > EDGE][:10], rel[tuple(far.T)], crel[tuple(far.T)])
    steep = np.argwhere(on & ~bad & (crel > colour_rel))
    if len(steep):
        steep = steep[edge_distance(steep, edges, size) > EDGE]
    assert len(steep) <= 1e-3 * on.sum(), (len(steep), on.sum())
    return on, crel


# -- the GPU layer's compute API -------------------------------------------------------------------
COMPUTE = """
layout(local_size_x = 4, local_size_y = 4) in;
layout(std430, binding = 2) buffer Data { uint data[]; };
layout(rgba32f, binding = 1) uniform writeonly image2D picture;
uniform sampler2D source;
uniform float gain;
void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    atomicAdd(data[0], 1u);
    data[1u + uint(p.y * 8 + p.x)] = uint(p.x + 100 * p.y);
    imageStore(picture, p, texelFetch(source, p, 0) * gain);
    if (p == ivec2(0)) { data[70] = 2u; data[71] = 1u; data[72] = 1u; }
}
"""


def test_compute_dispatch_with_buffers_images_textures_and_indirect_counts(tmp_path, gpu):
    (tmp_path / "probe.glsl").write_text(COMPUTE)
    probe = tmp_path / "probe.glsl"
    with contextlib.closing(EvalContext.standalone(gpu, "fragment", (8, 8))) as ctx:
        data = ctx.storage_buffer(4 * 80)
        assert np.all(np.frombuffer(data.read(), np.uint32) == 0)  # zero-filled
        source = ctx.upload(np.random.default_rng(1).random((8, 8, 4)).astype(np.float32))
        picture = ctx.texture((8, 8), "rgba32f")
        ctx.compute(probe, (2, 2), buffers={2: data}, images={1: (picture, "write")},
                    inputs={"source": source}, uniforms={"gain": 2.0})
        words = np.frombuffer(data.read(), np.uint32)
        assert words[0] == 64
        assert sorted(words[1:65]) == sorted(x + 100 * y for x in range(8) for y in range(8))
        np.testing.assert_array_equal(picture.read(), source.read() * 2)
        ctx.compute(probe, Indirect(data, 4 * 70), buffers={2: data}, images={1: (picture, "write")},
                    inputs={"source": source}, uniforms={"gain": 1.0})  # (2, 1, 1) groups: 32 invocations
        assert np.frombuffer(data.read(), np.uint32)[0] == 64 + 32
        with pytest.raises(MreError) as info:
            ctx.compute(probe, (1, 1), buffers={2: data}, uniforms={"gian": 1.0})
        assert info.value.diagnostics[0].code == "undeclared-uniform" and "gian" in str(info.value)
        with pytest.raises(MreError, match="over this device's limits"):
            ctx.compute(probe, (gpu.device.max_work_groups[0] + 1, 1), buffers={2: data}, images={1: (picture, "write")})
        with pytest.raises(ValueError, match="image access"):
            ctx.compute(probe, (1, 1), buffers={2: data}, images={1: (picture, "writing")})
        (tmp_path / "broken.glsl").write_text("layout(local_size_x = 1) in;\nvoid main() { nope(); }\n")
        with pytest.raises(ShaderError) as info:
            ctx.compute(tmp_path / "broken.glsl", (1,))
        assert info.value.diagnostics[0].location.file.endswith("broken.glsl")
        assert info.value.diagnostics[0].location.line == 2
        assert tmp_path / "probe.glsl" in ctx.record.files


def test_device_capabilities(gpu):
    device = gpu.device
    assert device.extensions == gpu.extensions and len(device.extensions) > 10
    assert device.has_compute == (device.version_code >= 430)
    assert device.has_int64_atomics == ("GL_NV_shader_atomic_int64" in device.extensions
                                        and "GL_ARB_gpu_shader_int64" in device.extensions)
    assert gpu.has_int64_atomics == device.has_int64_atomics
    if "llvmpipe" in gpu.renderer:
        assert device.has_int64 and not device.has_int64_atomics and device.software and not device.datacentre


# -- coverage: watertight shared edges ------------------------------------------------------------
def _grid(n: int, jitter: float, seed: int, z=0.0) -> MeshData:
    """An n x n grid of quads in [-1, 1]^2 at z (facing +z), vertices jittered, split on random
    diagonals."""
    rng = np.random.default_rng(seed)
    xs = np.linspace(-1, 1, n + 1)
    gx, gy = np.meshgrid(xs, xs, indexing="xy")
    inner = (np.abs(gx) < 1) & (np.abs(gy) < 1)
    step = 2 / n
    gx = gx + np.where(inner, rng.uniform(-jitter, jitter, gx.shape) * step, 0)
    gy = gy + np.where(inner, rng.uniform(-jitter, jitter, gy.shape) * step, 0)
    positions = np.c_[gx.ravel(), gy.ravel(), np.full(gx.size, z)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    flip = rng.random(len(a)) < 0.5
    t1 = np.where(flip[:, None], np.c_[a, b, d], np.c_[a, b, c])
    t2 = np.where(flip[:, None], np.c_[a, d, c], np.c_[b, d, c])
    faces = np.r_[t1, t2]
    normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    return MeshData(positions, normals, (positions[:, :2] + 1) / 2, faces, "grid")


def _coverage(gpu, mesh: MeshData, transform: np.ndarray, view: np.ndarray, size, fov=90.0, cull="back",
              mode="count"):
    with contextlib.closing(EvalContext.standalone(gpu, "fragment", size)) as ctx:
        obj = SceneObject(GPUMesh.upload(ctx, mesh), transform, Material(cull=cull))
        eye = np.linalg.inv(view)[:3, 3]
        draws = visbuffer.plan_draws([obj], {obj.serial: instance_buffer(ctx, obj, eye, 0).buffer})
        vis = visbuffer.rasterise(ctx, draws, size, relative_view(view, eye),
                                  perspective(fov, size[0] / size[1], 0.1, 100.0), mode)
        return visbuffer.read_visibility(vis)


@pytest.mark.parametrize("n, jitter, size", [(63, 0.0, (64, 64)), (21, 0.0, (64, 64)), (40, 0.3, (96, 80)),
                                            (3, 0.2, (128, 96))])
def test_shared_edges_are_neither_dropped_nor_doubled(gpu, n, jitter, size):
    """A grid facing the camera that fills the view: every pixel is covered exactly once. Without
    jitter the grid's vertices sit exactly on pixel centres (63 cells: every centre is a vertex,
    every row and column of centres an edge; 21 cells: centres on edges and diagonals), so the
    top-left rule decides thousands of pixels; n = 3 makes large triangles (the tile stage)."""
    view = look_at((0, 0, 1), (0, 0, 0))
    span = 1.5 if jitter else 63 / 64  # exactly from the first pixel centre to the last
    counts, _ = _coverage(gpu, _grid(n, jitter, seed=n), np.diag([span, span, 1.0, 1.0]), view, size)
    if jitter:
        assert np.all(counts == 1), np.argwhere(counts != 1)[:10]
    else:  # the grid's outer boundary runs through the border pixels' centres: 0 or 1 there
        assert counts.max() == 1 and np.all(counts[1:-1, 1:-1] == 1), np.argwhere(counts[1:-1, 1:-1] != 1)[:10]
        assert counts.sum() == 63 * 63  # top-left: left and top border in, right and bottom out


def test_near_plane_and_guard_band_clipping_stay_watertight(gpu):
    """A jittered ground grid passing under and behind the camera (crossing the near plane) and
    far beyond the sides (the guard band): still every pixel below the horizon exactly once."""
    mesh = _grid(30, 0.3, seed=5)
    to_ground = np.array([[200.0, 0, 0, 0], [0, 0, 200.0, 0], [0, -200.0, 0, 0], [0, 0, 0, 1]])  # xy -> xz, huge
    view = look_at((0.3, 1.0, 0.2), (1.0, 0.2, -3.0))
    size = (120, 90)
    counts, _ = _coverage(gpu, mesh, to_ground, view, size, fov=70, cull="none")
    assert counts.max() == 1
    # which pixel centres' rays meet the square (far plane at 100 along the view axis), by margin
    from raycast import camera_rays
    from mre_graph.render.scene import Camera
    origin, direction = camera_rays(Camera(view, fov=70, near=0.1, far=100.0), size)
    t = -origin[..., 1] / np.where(direction[..., 1] < 0, direction[..., 1], -1e-300)
    hit = origin + direction * t[..., None]
    depth = -(hit @ view[:3, :3].T + view[:3, 3])[..., 2]
    inside = (direction[..., 1] < 0) & (np.abs(hit[..., [0, 2]]).max(axis=-1) < 199.0) & (depth < 99.0)
    outside = (direction[..., 1] >= 0) | (np.abs(hit[..., [0, 2]]).max(axis=-1) > 201.0) | (depth > 101.0)
    assert inside.mean() > 0.4 and inside[-1].all()  # the bottom row lies on the ground under the camera
    assert np.all(counts[inside] == 1), np.argwhere(inside & (counts != 1))[:10]
    assert np.all(counts[outside] == 0)


def test_coverage_matches_the_hardware_raster_on_a_dense_mesh(open_text, write_patch, tmp_path):
    """A bumpy 18k-triangle sphere and a jittered grid in front of it: coverage, positions and
    normals of the two rasters agree away from triangle edges."""
    import trimesh
    positions, normals, _, faces = uv_sphere(1.0, 96)
    bumps = 1 + 0.04 * np.sin(9 * positions[:, 0]) * np.sin(7 * positions[:, 1])
    trimesh.Trimesh(positions * bumps[:, None], faces, vertex_normals=normals, process=False).export(
        tmp_path / "bumpy.ply")
    objects = """
        - {file: bumpy.ply, color: [0.7, 0.6, 0.5]}
        - {primitive: plane, size: [6, 0, 6], translate: [0, -1.1, 0]}
        """
    size = (192, 128)
    hw, cp, scene, cam = both(open_text, objects, size=size, camera="position: [0.4, 0.9, 3.0], target: [0, 0, 0], fov: 45")
    assert_same_gbuffer(hw, cp, scene, cam, size)
    # and against ray casting: at least as precise as the draws (barycentrics solved in double)
    from raycast import gbuffer_reference
    hit, pos, _ = gbuffer_reference(scene, cam, size)
    errors = {}
    for name, out in (("hardware", hw), ("compute", cp)):
        on = hit & (out["position"][..., 3] == 1)
        rel = np.linalg.norm(out["position"][..., :3] - pos, axis=-1)[on] / np.linalg.norm(pos, axis=-1)[on]
        errors[name] = np.percentile(rel, 99)
    assert errors["compute"] <= 2 * errors["hardware"] + 1e-7, errors


def test_demo_scene_matches_the_hardware_raster(open_text):
    size = (224, 126)
    hw, cp, scene, cam = both(open_text, "demo", size=size)
    assert_same_gbuffer(hw, cp, scene, cam, size)


def assert_same_back_faces(hw, cp, scene, camera, size):
    """The nearest back faces agree as the front's positions do: the same coverage, positions
    within 2e-5 relative plus what a sub-pixel's snapping moves them, except near an edge."""
    cover_hw, cover_cp = hw["back"][..., 3] == 1, cp["back"][..., 3] == 1
    on = cover_hw & cover_cp
    pos_hw, pos_cp = hw["back"][..., :3].astype(np.float64), cp["back"][..., :3].astype(np.float64)
    scale = np.maximum(np.linalg.norm(pos_hw, axis=-1), 1e-30)
    rel = np.linalg.norm(pos_hw - pos_cp, axis=-1) / scale
    bad = (cover_hw != cover_cp) | (on & (rel > 2e-5 + snapping_slack(pos_hw, cover_hw) / scale))
    bad |= ~cover_hw & ~cover_cp & (np.abs(hw["back"] - cp["back"]).max(axis=-1) > 0)
    assert on.sum() > 0.1 * on.size
    flagged = np.argwhere(bad)
    assert len(flagged) <= 0.01 * on.sum(), (len(flagged), on.sum())
    if len(flagged):
        distance = edge_distance(flagged, projected_edges(scene, camera, size), size)
        assert np.all(distance <= EDGE), (flagged[distance > EDGE][:10], rel[tuple(flagged[distance > EDGE].T)])


ROOM = """
- {primitive: box, size: [8, 3, 10], translate: [0, 1.5, 0], cull: front, color: [0.7, 0.7, 0.65]}
- {primitive: box, size: [1, 1, 1], translate: [1.2, 0.5, -2], rotate: [0, 30, 0], color: [0.3, 0.4, 0.8]}
- {primitive: plane, size: [2, 0, 2], translate: [-1.5, 0.001, 1], color: [0.8, 0.2, 0.2], cull: none, double_sided: true}
"""


def test_a_room_of_large_triangles_matches_the_hardware_raster(open_text):
    """Inside a box (its back faces drawn: cull front): a dozen triangles cover the screen and
    cross the near plane, every one through the tile stage."""
    size = (200, 150)
    light = ("lamp: {type: PointLight, position: [0.5, 2.5, 0.5], intensity: 4, attenuation: [1, 0.1, 0.05], "
             "ambient: [0.1, 0.1, 0.1]}")
    hw, cp, scene, cam = both(open_text, ROOM, size=size, shader="PhongPoint_MRT", light=light,
                              camera="position: [0, 1.6, 3.5], target: [0.5, 1.0, -2], fov: 75")
    assert_same_gbuffer(hw, cp, scene, cam, size)


@pytest.mark.parametrize("objects", ["demo", ROOM])
def test_back_faces_match_the_hardware_raster(open_text, objects):
    """FillFront's ``back`` (SSAO's thickness) by the compute raster when the front is drawn
    there: every object with its front faces culled, resolved to positions alone."""
    size = (160, 120)
    camera = ("position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38" if objects == "demo"
              else "position: [0, 1.6, 3.5], target: [0.5, 1.0, -2], fov: 75")
    hw, cp, scene, cam = both(open_text, objects, size=size, camera=camera, extra_outputs=", back: front.back")
    assert_same_back_faces(hw, cp, scene, cam, size)
    assert cp["back"][..., 3].sum() < (cp["position"][..., 3] == 1).sum() or objects != "demo"  # the ground has none


def test_resolve_groups_share_a_dispatch_only_where_nothing_but_the_material_table_differs():
    from mre_graph.render.visbuffer import Material, material_row, resolve_groups
    from mre_graph.gl.sample import Sample
    white, other = object(), object()
    common = {"tV": np.eye(4), "lDir": (0.0, -1.0, 0.0)}

    def material(shader="PhongDirectional_MRT.glsl", texture=white, **uniforms):
        return Material(shader, {"MRE_RESOLVE": 1}, dict(common, **uniforms), {"tex0": Sample(texture)})
    materials = [material(cAmb=(1.0, 0.0, 0.0, 1.0)), material(cAmb=(0.0, 1.0, 0.0, 1.0), lPower=80.0, tTex=np.eye(3) * 2),
                 material(texture=other), material(shader="Constant_MRT.glsl"), material(bumps=3.0),
                 material(cSpc=(1.0, 1.0, 1.0, 1.0))]
    assert resolve_groups(materials) == [0, 0, 2, 3, 4, 0]  # colours, powers, texture transforms: one table
    row = material_row(dict(cAmb=(0.1, 0.2, 0.3, 0.4), lPower=80.0, GI=1.0, doubleSided=1, tTex=np.arange(9.0).reshape(3, 3)))
    assert np.allclose(row[0:4], [0.1, 0.2, 0.3, 0.4]) and np.allclose(row[8:12], [80, 1, 1, -1])
    assert np.allclose(row[20:23], [0, 3, 6]) and np.allclose(row[24:27], [1, 4, 7])  # tTex by columns


# -- materials, instancing, textures, shadows --------------------------------------------------------
@pytest.mark.parametrize("kind", ["Directional", "Point"])
def test_every_builtin_material_with_instances_and_shadows(open_text, kind):
    objects = f"""
        - {{primitive: plane, size: [12, 0, 12], shader: Phong{kind}_MRT_VSM, gi: 0}}
        - {{primitive: sphere, radius: 0.4, segments: 24, translate: [[-1, 0.4, 0], [0, 0.4, 0.5], [1, 0.4, 0]], shader: Phong{kind}_MRT, power: 60}}
        - {{primitive: box, translate: [0, 0.5, -1.5], shader: Constant_MRT_VSM, color: [0.2, 0.7, 0.3]}}
        - {{primitive: torus, radius: 0.5, tube: 0.15, segments: 32, translate: [1.8, 0.2, 1], shader: Phong{kind}_MRT_VSM}}
        - {{primitive: cylinder, radius: 0.3, height: 1.2, translate: [-1.8, 0.6, 1], shader: Constant_MRT}}
        """
    light = None if kind == "Directional" else ("sun: {type: PointLight, position: [0.5, 3, 1.5], intensity: 5, "
                                                "attenuation: [1, 0.1, 0.02], ambient: [0.1, 0.1, 0.1]}")
    links = "  - scene.scene -> map.scene\n  - sun.light -> map.light\n  - map.moments -> front.shadow"
    size = (176, 112)
    texts = {r: front_patch(objects, r, size=size, light=light, extra_nodes="map: {type: VSMShadowMap, size: 256}",
                            extra_links=links, camera="position: [3, 3.5, 5], target: [0, 0.3, 0], fov: 45",
                            extra_outputs=", back: front.back")
             for r in ("hardware", "compute")}
    hw, _ = render(open_text, texts["hardware"])
    cp, c = render(open_text, texts["compute"])
    assert c.stats.notes["front"]["raster"] == "compute"
    scene, cam = c.value("scene.scene")[0], c.value("cam.camera")[0]
    assert_same_gbuffer(hw, cp, scene, cam, size)
    assert_same_back_faces(hw, cp, scene, cam, size)  # instances included
    gi = cp["normal"][..., 3]
    assert set(np.unique(gi)) == {0.0, 1.0}  # the plane's GI flag 0 reached the normal buffer


def test_a_resolve_group_keeps_each_objects_own_material(open_text, tmp_path):
    """Objects of one material program and texture resolve in one dispatch, side by side in the
    same tiles: each keeps its own colour, specular colour, power, GI flag and texture transform,
    as the draws give them."""
    from PIL import Image
    rng = np.random.default_rng(5)
    Image.fromarray((rng.random((32, 32, 3)) * 255).astype(np.uint8)).save(tmp_path / "noise.png")
    objects = """
        - {primitive: plane, size: [4, 0, 4], color: [0.7, 0.7, 0.6], power: 30, texture: noise.png, tex_scale: [4, 4]}
        - {primitive: box, size: [0.6, 0.6, 0.6], translate: [-0.65, 0.3, 0], color: [0.9, 0.2, 0.1], power: 10, texture: noise.png}
        - {primitive: box, size: [0.6, 0.6, 0.6], translate: [0, 0.3, 0], color: [0.1, 0.8, 0.3], power: 90, gi: 0, texture: noise.png, tex_scale: [3, 2]}
        - {primitive: box, size: [0.6, 0.6, 0.6], translate: [0.65, 0.3, 0], color: [0.2, 0.3, 0.9], specular: [0.2, 0.2, 0.2], texture: noise.png, tex_offset: [0.5, 0.25]}
        """
    size = (192, 96)
    hw, cp, scene, cam = both(open_text, objects, size=size,
                              camera="position: [0, 1.2, 2.6], target: [0, 0.3, 0], fov: 45")
    assert_same_gbuffer(hw, cp, scene, cam, size, colour_rel=2e-3)
    gi = cp["normal"][..., 3][cp["position"][..., 3] == 1]
    assert set(np.unique(gi)) == {0.0, 1.0}  # the middle box's GI flag 0 came through its row


@pytest.mark.parametrize("tex", [dict(scale=(1, 1), offset=(0, 0)), dict(scale=(3, 2), offset=(0.25, 0.5))])
def test_textured_materials_match(open_text, tmp_path, tex):
    """mre_texture() with textureGrad and the quad's derivatives: the same texels and mip levels
    as the draws (on llvmpipe every pixel within 5e-4; the bound leaves room for another
    GPU's implicit LOD: 99 % within 1e-3, 99.9 % within 0.02)."""
    from PIL import Image
    rng = np.random.default_rng(3)
    Image.fromarray((rng.random((64, 64, 3)) * 255).astype(np.uint8)).save(tmp_path / "noise.png")
    objects = f"""
        - {{primitive: plane, size: [6, 0, 6], color: [1, 1, 1], texture: noise.png, tex_scale: {list(tex['scale'])}, tex_offset: {list(tex['offset'])}}}
        - {{primitive: box, translate: [0, 0.5, 0], rotate: [0, 20, 0], texture: noise.png, color: [1, 1, 1]}}
        """
    size = (160, 120)
    hw, cp, scene, cam = both(open_text, objects, size=size, shader="Constant_MRT",
                              camera="position: [2.5, 2.5, 3.5], target: [0, 0, 0], fov: 50")
    on = (hw["position"][..., 3] == 1) & (cp["position"][..., 3] == 1)
    crel = np.abs(hw["color"][..., :3] - cp["color"][..., :3]).max(axis=-1)
    crel = np.maximum(crel - snapping_slack(hw["color"][..., :3], on), 0.0)  # see assert_same_gbuffer
    # GL lets a texture unit approximate the level of detail (NVIDIA's keeps a few fractional bits):
    # on noise, a level's fraction moves the colour; 98% of the pixels agree within 1e-3
    assert np.mean(crel[on] <= 1e-3) > 0.98, np.mean(crel[on] <= 1e-3)
    assert np.percentile(crel[on], 99.9) < 0.02


def test_double_sided_back_faces_and_front_culling(open_text):
    objects = """
        - {primitive: box, size: [3, 3, 3], cull: none, double_sided: true}
        - {primitive: sphere, radius: 0.4, translate: [0, 0, -0.5], cull: front}
        """
    size = (64, 64)
    hw, cp, scene, cam = both(open_text, objects, size=size, shader="Constant_MRT",
                              camera="position: [0, 0, 0.5], target: [0, 0, -1], fov: 60")
    assert_same_gbuffer(hw, cp, scene, cam, size)
    box = (cp["position"][..., 3] == 1) & (np.linalg.norm(cp["position"][..., :3], axis=-1) > 1.45)  # the sphere lies nearer
    facing = np.sum(cp["normal"][..., :3] * -cp["position"][..., :3], axis=-1)
    assert box.sum() > 1000 and np.all(facing[box] > 0)  # back faces of the box, normals flipped to the camera


def test_user_shader_facing_and_absolute_position(open_text, tmp_path):
    shaders = tmp_path / "mine"
    shaders.mkdir()
    (shaders / "Facing_MRT.glsl").write_text(textwrap.dedent("""\
        #include "front.glsl"
        #ifdef MRE_FRAGMENT
        void main() {
            float stripe = step(0.5, fract(mre_position_absolute().x));
            mre_write(vec4(mre_front_facing() ? 1.0 : 0.0, stripe, TexCd.x, 1.0));
        }
        #endif
        """))
    objects = "- {primitive: sphere, radius: 1, segments: 32, translate: [1000.2, 0, 0], cull: none, shader: Facing_MRT}"
    kw = dict(size=(64, 48), camera="position: [1000.5, 0.2, 0.3], target: [1000.2, 0, -1], fov: 70", plugins=[shaders])
    hw, cp, scene, cam = both(open_text, objects, **kw)
    assert_same_gbuffer(hw, cp, scene, cam, (64, 48))
    assert set(np.unique(cp["color"][..., 0])) == {0.0}  # inside the sphere: back faces everywhere


def test_fragment_only_materials_fall_back_to_the_hardware_raster(open_text, tmp_path, monkeypatch):
    shaders = tmp_path / "mine"
    shaders.mkdir()
    (shaders / "Slope_MRT.glsl").write_text(textwrap.dedent("""\
        #include "front.glsl"
        #ifdef MRE_FRAGMENT
        void main() { mre_write(vec4(abs(dFdx(PosWV.x)) * 100.0, 0.0, 0.0, 1.0)); }
        #endif
        """))
    objects = "- {primitive: box, shader: Slope_MRT}"
    s = open_text(front_patch(objects, "auto", size=(32, 32), front_pins=""), plugins=[shaders])
    s.set("front.raster", "compute")
    with pytest.raises(ShaderError) as info:  # forced: the compile error itself, file and line
        s.render()
    d = info.value.diagnostics[0]
    assert d.node == "front" and d.location.file.endswith("Slope_MRT.glsl") and d.location.line == 3
    s.set("front.raster", "auto")
    from mre_graph.render import raster
    monkeypatch.setattr(raster, "choose_raster", lambda renderer, version: "compute")  # as on an H100
    s.render()
    notes = s.stats.notes["front"]
    assert notes["raster"] == "hardware" and notes["raster_fallback"].startswith("Slope_MRT: ")


def test_auto_draws_scenes_of_many_objects_with_the_hardware_raster(open_text, monkeypatch):
    """The compute raster is issued object by object: under ``auto`` a device that prefers it
    still draws a scene of more than COMPUTE_MAX_OBJECTS objects with the (batched) hardware
    raster, and says why; ``raster: compute`` is obeyed whatever the count."""
    from mre_graph.render import raster
    monkeypatch.setattr(raster, "choose_raster", lambda renderer, version: "compute")  # as on an H100
    boxes = "\n".join(f"- {{primitive: box, size: [0.2, 0.2, 0.2], translate: [{(k % 6) * 0.4 - 1:.1f}, 0, "
                      f"{(k // 6) * 0.4 - 1:.1f}]}}" for k in range(raster.COMPUTE_MAX_OBJECTS + 1))
    s = open_text(front_patch(boxes, "auto", size=(32, 32)))
    if not s.gpu.device.has_compute:
        pytest.skip("no compute shaders on this device")
    s.render()
    notes = s.stats.notes["front"]
    assert notes["raster"] == "hardware" and notes["raster_fallback"].startswith(
        f"{raster.COMPUTE_MAX_OBJECTS + 1} objects"), notes
    s.set("front.raster", "compute")
    s.render()
    assert s.stats.notes["front"]["raster"] == "compute"


def test_the_64_bit_path_is_valid_glsl(tmp_path):
    """The atomic64 shaders cannot compile on devices without GL_NV_shader_atomic_int64 (llvmpipe):
    glslang checks them (its GL front end knows 64-bit atomics from GLSL 4.50 on)."""
    import shutil
    import subprocess
    validator = shutil.which("glslangValidator")
    if validator is None:
        pytest.skip("glslangValidator (apt-get install glslang-tools) is not installed")
    from mre_graph.gl.passes import compute_stage_source
    from mre_graph.gl.shaders import ShaderLibrary
    from mre_graph.resources import resource_dir
    library = ShaderLibrary([resource_dir("shaders")])
    for name in ("visbuffer_setup.glsl", "visbuffer_tiles.glsl"):
        text = compute_stage_source(library.load(name), {"MRE_VIS_MODE": 0}).text.replace("#version 430", "#version 450")
        assert "atomicMin(mre_vis64" in text
        result = subprocess.run([validator, "-G", "--auto-map-locations", "--stdin", "-S", "comp", "-o", str(tmp_path / "out.spv")], input=text, capture_output=True, text=True)
        assert result.returncode == 0, result.stdout


# -- the visibility paths -------------------------------------------------------------------------------
def test_atomic64_logic_matches_two_pass(gpu):
    """The 64-bit packing (depth high, id low) run without atomics where no pixel is covered twice
    (a convex mesh, back faces culled), and with them where the device has them (overlaps too)."""
    positions, normals, uvs, faces = uv_sphere(1.0, 40)
    mesh = MeshData(positions, normals, uvs, faces)
    view = look_at((0.3, 0.4, 2.6), (0, 0, 0))
    two = _coverage(gpu, mesh, np.eye(4), view, (96, 72), fov=50, mode="two_pass")
    emulated = _coverage(gpu, mesh, np.eye(4), view, (96, 72), fov=50, mode="emulated64")
    np.testing.assert_array_equal(two[0], emulated[0])
    np.testing.assert_array_equal(two[1], emulated[1])
    drawn = two[0] != visbuffer.EMPTY
    assert 0.2 < drawn.mean() < 0.9 and np.all(two[1][~drawn] == 1.0) and np.all(two[1][drawn] < 1.0)
    if gpu.has_int64_atomics:
        grid = _grid(20, 0.3, seed=2)
        for m in (mesh, grid):
            for cull in ("none", "back"):
                a = _coverage(gpu, m, np.eye(4), view, (96, 72), fov=50, cull=cull, mode="two_pass")
                b = _coverage(gpu, m, np.eye(4), view, (96, 72), fov=50, cull=cull, mode="atomic64")
                np.testing.assert_array_equal(a[0], b[0])
                np.testing.assert_array_equal(a[1], b[1])


def test_overflowing_the_large_triangle_list_changes_nothing(open_text, monkeypatch):
    """With room for 3 large triangles only, the rest are rasterised by their setup invocations:
    the same coverage and the same buffers, in both passes of the 32-bit scheme (to the last bit
    on llvmpipe; within two float32 steps where a compiler rounds the programs differently)."""
    text = front_patch(ROOM, "compute", size=(96, 72), shader="Constant_MRT",
                       camera="position: [0, 1.6, 3.5], target: [0.5, 1.0, -2], fov: 75")
    full, _ = render(open_text, text)
    monkeypatch.setattr(visbuffer, "BIG_CAPACITY", 3)
    tight, _ = render(open_text, text)
    np.testing.assert_array_equal(full["position"][..., 3], tight["position"][..., 3])
    for name in full:
        np.testing.assert_allclose(full[name], tight[name], rtol=2 ** -22, atol=0, err_msg=name)


def test_visibility_pin_and_stats_line(mre, write_patch, open_text):
    patch = write_patch(front_patch("- {primitive: box}", "compute", size=(32, 24), shader="Constant_MRT"))
    r = mre("render", patch, "-o", "out.png", "--stats")
    assert r.returncode == 0, r.stderr
    notes = json.loads(r.stdout.strip().splitlines()[-1])["notes"]["front"]
    assert notes["raster"] == "compute" and notes["visibility"] in ("atomic64", "two_pass")
    from mre_graph.session import get_gpu
    if not get_gpu().has_int64_atomics:
        r = mre("render", patch, "-o", "out.png", "--set", "front.visibility=atomic64")
        assert r.returncode == 1 and "GL_NV_shader_atomic_int64" in r.stderr and "visibility" in r.stderr
    s = open_text(front_patch("- {primitive: box}", "compute", size=(32, 24), shader="Constant_MRT"))
    s.set("front.visibility", "two_pass")
    s.render()
    assert s.stats.notes["front"] == {"raster": "compute", "visibility": "two_pass"}
    s.set("front.raster", "auto")
    s.render()
    from mre_graph.gl.context import choose_raster
    device = get_gpu().device
    assert s.stats.notes["front"]["raster"] == choose_raster(device.renderer, device.version_code)


def test_raster_auto_picks_only_what_was_measured_on_the_device(monkeypatch):
    from mre_graph.gl import context
    monkeypatch.setattr(context, "COMPUTE_RASTER_MEASURED_FASTER", ())
    assert context.choose_raster("NVIDIA H100 80GB HBM3/PCIe/SSE2", 460) == "hardware"
    monkeypatch.setattr(context, "COMPUTE_RASTER_MEASURED_FASTER", ("H100",))
    assert context.choose_raster("NVIDIA H100 80GB HBM3/PCIe/SSE2", 460) == "compute"
    assert context.choose_raster("NVIDIA H200/PCIe/SSE2", 460) == "hardware"
    assert context.choose_raster("NVIDIA H100 80GB HBM3/PCIe/SSE2", 420) == "hardware"  # no compute shaders
    assert context.choose_raster("llvmpipe (LLVM 15.0.6, 256 bits)", 450) == "hardware"


def test_empty_scene_tiny_images_and_unwanted_outputs(open_text):
    for size in ((1, 1), (3, 2)):
        out, s = render(open_text, front_patch("- {primitive: box}", "compute", size=size, shader="Constant_MRT"))
        hw, _ = render(open_text, front_patch("- {primitive: box}", "hardware", size=size, shader="Constant_MRT"))
        for name in out:
            np.testing.assert_allclose(out[name], hw[name], atol=1e-6)
    s = open_text(front_patch("- {primitive: sphere, translate: [0, 0, 30]}", "compute", size=(16, 16),
                              camera="position: [0, 0, 5], target: [0, 0, 0]"))
    out = s.render()  # behind the camera: nothing drawn
    assert np.all(out["position"] == 0) and np.all(out["depth"] == 1.0)
    s = open_text(front_patch("- {primitive: box}", "compute", size=(16, 16)))
    s.render("color")
    assert s.stats.texture_bytes["live"] == 16 * 16 * 8  # colour only


def test_a_visibility_path_that_does_not_compile_falls_back(open_text, gpu, monkeypatch):
    """visibility: auto on a device that claims 64-bit atomics but cannot compile them (llvmpipe
    told it has them): two passes, and the stats say why; forced atomic64 is the compile error."""
    if gpu.has_int64_atomics:
        pytest.skip("the device compiles the 64-bit path")
    from mre_graph.gl.gpu import DeviceInfo
    monkeypatch.setattr(DeviceInfo, "has_int64_atomics", property(lambda self: True))
    s = open_text(front_patch("- {primitive: box}", "compute", size=(16, 16), shader="Constant_MRT"))
    out = s.render()
    notes = s.stats.notes["front"]
    assert notes["visibility"] == "two_pass" and "atomic64" in notes["visibility_fallback"]
    assert (out["position"][..., 3] == 1).any()
    s.set("front.visibility", "atomic64")
    with pytest.raises(ShaderError, match="visbuffer_setup.glsl"):
        s.render()
