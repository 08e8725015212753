"""Metallic-roughness shading (shaders/pbr.glsl) against a float64 NumPy reference of the glTF
2.0 BRDF, its energy, its maps, and which objects the PBR shaders draw."""
from __future__ import annotations

import json

import numpy as np
import pytest

from helpers import interior
from mre_graph.imageio import srgb_to_linear

SIZE = (72, 56)
SUN = np.array([-0.45, -0.55, -0.7])
SUN = SUN / np.linalg.norm(SUN)


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here): the shipped example and
    the notes a file brings."""
    return mre_here


def patch(objects: str, light: str = "", shader: str = "PhongDirectional_MRT", size=SIZE,
          camera: str = "position: [0, 0, 3.2], target: [0, 0, 0], fov: 40", raster: str = "hardware",
          environment: str = "", ambient: bool = False) -> str:
    """A camera, a light and the objects drawn by FillFront; ``environment``: a Cubemap node's
    mapping linked into its environment; ``ambient``: its ambient target among the outputs."""
    light = light or (f"{{type: DirectionalLight, intensity: 1, direction: {SUN.tolist()}, color: [1.3, 1.2, 1.1], "
                      "ambient: [0.2, 0.25, 0.3]}")
    text = _patch_text(objects, light, shader, size, camera, raster)
    if environment:
        text = text.replace("  front: {", f"  env: {environment}\n  front: {{")
        text = text.replace("sun.light -> front.light]", "sun.light -> front.light, env.cubemap -> front.environment]")
    if ambient:
        text = text.replace("normal: front.normal}", "normal: front.normal, ambient: front.ambient}")
    return text


def _patch_text(objects: str, light: str, shader: str, size, camera: str, raster: str) -> str:
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  cam: {{type: Camera, {camera}}}
  sun: {light}
  scene:
    type: Scene
    objects:
{objects}
  front: {{type: FillFront, shader: {shader}, raster: {raster}, background: [0, 0, 0, 1]}}
links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light]
outputs: {{color: front.color, position: front.position, normal: front.normal}}
"""


# -- the reference: glTF 2.0 Appendix B in float64, lights in Phong's units (see pbr.glsl) -------
def reference(base, metallic, roughness, n, v, l, light, ambient, emitted=0.0, occlusion=1.0):
    """Outgoing colour per pixel; n, v, l unit (..., 3) arrays (l towards the light)."""
    base = np.asarray(base, np.float64)[:3]
    roughness = np.clip(roughness, 0.045, 1.0)
    alpha = roughness ** 2
    a2 = alpha ** 2
    diffuse = base * (1 - metallic)
    f0 = 0.04 * (1 - metallic) + base * metallic
    dot = lambda a, b: np.sum(a * b, axis=-1, keepdims=True)  # noqa: E731
    nl, nv = dot(n, l), np.maximum(dot(n, v), 1e-4)
    h = l + v
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    nh, vh = np.maximum(dot(n, h), 0), np.maximum(dot(v, h), 0)
    fresnel = f0 + (1 - f0) * (1 - vh) ** 5
    d = a2 / (np.pi * (nh ** 2 * (a2 - 1) + 1) ** 2)
    nlp = np.maximum(nl, 0)
    vis = 0.5 / (nlp * np.sqrt(nv ** 2 * (1 - a2) + a2) + nv * np.sqrt(nlp ** 2 * (1 - a2) + a2))
    brdf = (1 - fresnel) * diffuse / np.pi + fresnel * d * vis
    direct = np.where(nl > 0, np.pi * brdf * np.asarray(light) * nlp, 0.0)
    # ambient: the environment BRDF fit (scale, bias) at (roughness, n.v), as the shader takes it
    specular = specular_share(f0, roughness, np.maximum(dot(n, v), 0))
    amb = np.asarray(ambient) * (diffuse * (1 - specular) + specular) * occlusion
    return direct + amb + emitted


def specular_share(f0, roughness, nv):
    """The share of ambient light the specular lobe reflects: the environment BRDF fit's (scale,
    bias) at (roughness, n.v) applied to f0, as pbr.glsl takes it."""
    r = roughness * np.array([-1.0, -0.0275, -0.572, 0.022]) + np.array([1.0, 0.0425, 1.04, -0.04])
    a004 = np.minimum(r[0] ** 2, 2.0 ** (-9.28 * nv)) * r[0] + r[1]
    scale, bias = -1.04 * a004 + r[2], 1.04 * a004 + r[3]
    return np.clip(f0 * scale + bias, 0, 1)


def shading_frame(s, out):
    """(mask, n, v, l) in view space from the G-buffer (covered pixels away from silhouettes)."""
    view = np.asarray(s.value("cam.camera")[0].view, np.float64)
    pos, nrm = out["position"].astype(np.float64), out["normal"].astype(np.float64)
    inner = interior(pos[..., 3] == 1.0)
    n = nrm[..., :3] / np.linalg.norm(nrm[..., :3], axis=-1, keepdims=True).clip(1e-12)
    v = -pos[..., :3] / np.linalg.norm(pos[..., :3], axis=-1, keepdims=True).clip(1e-12)
    l = np.broadcast_to(view[:3, :3] @ -SUN, n.shape)
    return inner, n, v, l


@pytest.mark.parametrize("metallic, roughness", [(0.0, 0.25), (0.0, 0.6), (0.0, 1.0), (1.0, 0.3), (1.0, 0.8),
                                                 (0.5, 0.5), (0.0, 0.0)])
def test_the_brdf_is_the_float64_reference(sessions, metallic, roughness):
    base = (0.85, 0.45, 0.25)
    s = sessions.text(patch(f"      - {{primitive: sphere, radius: 1, segments: 96, color: {list(base)}, "
                            f"metallic: {metallic}, roughness: {roughness}}}"))
    out = s.render()
    mask, n, v, l = shading_frame(s, out)
    shade = lambda normal: reference(base, metallic, roughness, normal, v, l, (1.3, 1.2, 1.1), (0.2, 0.25, 0.3))  # noqa: E731
    want = shade(n)
    allowed = storage_tolerance(shade, n, want)
    got = out["color"][..., :3].astype(np.float64)
    assert mask.sum() > 1500
    bad = (np.abs(got - want) > allowed)[mask]
    assert bad.mean() <= 1e-3, (bad.mean(), (np.abs(got - want) / allowed)[mask].max())


def storage_tolerance(shade, n: np.ndarray, want: np.ndarray) -> np.ndarray:
    """What a half-float G-buffer allows: the colour is stored as half floats (2^-11 relative), and
    so is the normal the reference reads, so the tolerance is the storage step plus how far the
    reference moves when the normal moves by half-float steps (the shader shades the unrounded
    one), which near a sharp highlight is many steps of colour."""
    moved = np.zeros_like(want)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            tilted = n.copy()
            tilted[..., axis] += sign * 1.5 * 2.0 ** -11
            tilted /= np.linalg.norm(tilted, axis=-1, keepdims=True)
            moved = np.maximum(moved, np.abs(shade(tilted) - want))
    return 2.0 ** -10 * np.abs(want) + moved + 1e-4


def test_a_white_rough_non_metal_reflects_at_most_the_light_it_gets(sessions):
    """A white furnace: a white, rough, non-metal plane facing the camera, lit from every direction
    of the hemisphere in turn; the BRDF times cos integrated over the hemisphere stays <= 1 (and near
    it: the diffuse part loses only what Fresnel reflects)."""
    s = sessions.text(patch("      - {primitive: plane, size: [4, 1, 4], rotate: [90, 0, 0], color: [1, 1, 1], "
                            "metallic: 0, roughness: 1}",
                            light="{type: DirectionalLight, intensity: 1, direction: [0, 0, -1], color: [1, 1, 1], ambient: [0, 0, 0]}",
                            size=(8, 8)))
    total, steps_t, steps_p = 0.0, 24, 24
    for i in range(steps_t):
        theta = (i + 0.5) * (np.pi / 2) / steps_t
        for j in range(steps_p):
            phi = (j + 0.5) * 2 * np.pi / steps_p
            to_light = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
            s.set("sun.direction", (-to_light).tolist())
            pixel = float(s.render("color")[4, 4, 0])  # = pi * f * cos(theta) (lights in Phong's units)
            total += pixel / np.pi * np.sin(theta) * (np.pi / 2 / steps_t) * (2 * np.pi / steps_p)
    assert 0.9 < total <= 1.0 + 2e-3, total


def test_uniform_ambient_light_on_a_white_non_metal_comes_back_whole(sessions):
    s = sessions.text(patch("      - {primitive: sphere, radius: 1, segments: 64, color: [1, 1, 1], metallic: 0, "
                            "roughness: 0.7}",
                            light="{type: DirectionalLight, intensity: 1, direction: [0, 0, -1], color: [0, 0, 0], "
                                  "ambient: [0.6, 0.6, 0.6]}"))
    out = s.render()
    covered = out["position"][..., 3] == 1.0
    np.testing.assert_allclose(out["color"][covered][:, :3], 0.6, atol=2e-3)


def test_emissive_and_the_ambient_only_part_of_occlusion(sessions):
    s = sessions.text(patch("      - {primitive: sphere, radius: 1, color: [0.5, 0.5, 0.5], metallic: 0, roughness: 0.5, "
                            "emissive: [0.25, 0.5, 2.0]}",
                            light="{type: DirectionalLight, intensity: 1, direction: [0, 0, -1], color: [0, 0, 0], ambient: [0, 0, 0]}"))
    out = s.render()
    covered = out["position"][..., 3] == 1.0
    np.testing.assert_allclose(out["color"][covered][:, :3], np.broadcast_to([0.25, 0.5, 2.0], (covered.sum(), 3)),
                               rtol=2 ** -10)


# -- glTF files of the tests' own: factors, maps, the default shader ------------------------------
def _png(pixels: np.ndarray) -> bytes:
    import io

    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, "PNG")
    return buf.getvalue()


def write_quad_gltf(path, material: dict, images: dict[str, np.ndarray] | None = None, uv_range=(0.0, 1.0),
                    sampler: dict | None = None, second_uvs: np.ndarray | None = None):
    """A 2x2 quad in the xy plane facing +z, uv (lo, lo) at the top left as glTF has it, (hi, hi) at
    the bottom right, with one material; ``images``: material slot path
    ("pbrMetallicRoughness.baseColorTexture", "emissiveTexture", ...) -> RGBA uint8 pixels, embedded
    as PNG data, each read through ``sampler`` where one is given; ``second_uvs``: the corners'
    TEXCOORD_1 (4, 2) in the order bottom left, bottom right, top right, top left."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    normals = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    lo, hi = uv_range
    uvs = np.array([[lo, hi], [hi, hi], [hi, lo], [lo, lo]], np.float32)
    indices = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = positions.tobytes() + normals.tobytes() + uvs.tobytes() + indices.tobytes()
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "scene": 0, "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3,
                                       "material": 0}]}],
           "buffers": [{"byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 96, "byteLength": 32}, {"buffer": 0, "byteOffset": 128, "byteLength": 12}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1, -1, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
                         {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}],
           "materials": [material]}
    import base64
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    for k, (slot, pixels) in enumerate((images or {}).items()):
        doc.setdefault("images", []).append({"uri": "data:image/png;base64," + base64.b64encode(_png(pixels)).decode()})
        doc.setdefault("textures", []).append({"source": k, **({"sampler": 0} if sampler else {})})
        where = material
        *parents, last = slot.split(".")
        for part in parents:
            where = where.setdefault(part, {})
        where[last] = {"index": k}
    if sampler:
        doc["samplers"] = [sampler]
    if second_uvs is not None:
        extra = np.asarray(second_uvs, np.float32).tobytes()
        doc["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(extra)})
        doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1, "componentType": 5126, "count": 4,
                                 "type": "VEC2"})
        doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = len(doc["accessors"]) - 1
        blob += extra
        doc["buffers"] = [{"byteLength": len(blob),
                           "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}]
    path.write_text(json.dumps(doc))
    return path


FACING = "position: [0, 0, 2.2], target: [0, 0, 0], fov: 60"


def test_a_gltf_material_is_drawn_as_authored_metallic_map_and_emissive_map(sessions, tmp_path):
    # metallic from the map's B channel: 0 on the left half, 1 on the right; roughness G = 0.5 * factor
    mr = np.zeros((4, 4, 4), np.uint8)
    mr[..., 1] = 255
    mr[:, 2:, 2] = 255
    mr[..., 3] = 255
    emissive = np.zeros((4, 4, 4), np.uint8)
    emissive[2:, :] = (255, 128, 0, 255)  # bottom rows glow (sRGB 128: linear 0.216)
    write_quad_gltf(tmp_path / "q.gltf", {"pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.6, 0.3, 1],
                                                                   "metallicFactor": 1.0, "roughnessFactor": 0.5},
                                          "emissiveFactor": [1.0, 1.0, 1.0]},
                    {"pbrMetallicRoughness.metallicRoughnessTexture": mr, "emissiveTexture": emissive})
    s = sessions.text(patch("      - {file: q.gltf}", camera=FACING,
                            light="{type: DirectionalLight, intensity: 1, direction: [0, 0, -1], color: [1, 1, 1], ambient: [0, 0, 0]}"),
                      base_dir=tmp_path)
    out = s.render()
    assert s.stats.notes["front"]["raster"] == "hardware"
    mask, n, view, _ = shading_frame(s, out)
    l = np.broadcast_to([0.0, 0.0, 1.0], n.shape)  # the light travels along -z, the camera looks along it
    got = out["color"][..., :3].astype(np.float64)
    glow = srgb_to_linear(np.array([1.0, 128 / 255, 0.0]))
    # where the 4x4 maps' texels are not blended with a neighbour of the other value (bilinear,
    # repeating): the middle of each texel pair, in the quad's own uv
    rows, cols = np.nonzero(out["position"][..., 3] == 1.0)
    u = (np.arange(mask.shape[1]) - cols.min() + 0.5) / (cols.max() - cols.min() + 1)
    v = (np.arange(mask.shape[0]) - rows.min() + 0.5) / (rows.max() - rows.min() + 1)
    pure = lambda t, lo: (t > lo + 0.03) & (t < lo + 0.22)  # noqa: E731
    for u0, metallic in ((0.125, 0.0), (0.625, 1.0)):
        for v0, emitted in ((0.125, 0.0), (0.625, glow)):
            part = mask & pure(v, v0)[:, None] & pure(u, u0)[None, :]
            want = reference((0.9, 0.6, 0.3), metallic, 0.5, n, view, l, (1, 1, 1), (0, 0, 0), emitted=emitted)
            assert part.sum() > 20
            np.testing.assert_allclose(got[part], want[part], rtol=3e-3, atol=2e-3,
                                       err_msg=f"metallic {metallic}, emitted {emitted}")


def test_a_gltf_file_takes_the_pbr_counterpart_of_the_default_shader(sessions, tmp_path):
    write_quad_gltf(tmp_path / "q.gltf", {"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1],
                                                                   "metallicFactor": 0.0, "roughnessFactor": 1.0}})
    lit = "{type: DirectionalLight, intensity: 1, direction: [0, 0, -1], color: [1, 1, 1], ambient: [0, 0, 0]}"
    pbr = sessions.text(patch("      - {file: q.gltf}", camera=FACING, light=lit), base_dir=tmp_path).render()
    phong = sessions.text(patch("      - {file: q.gltf, shader: PhongDirectional_MRT}", camera=FACING, light=lit),
                          base_dir=tmp_path).render()
    c = pbr["color"][28, 36, :3]
    # facing the light at normal incidence: (1 - F0) * diffuse + F0 * D * V * pi, vs Phong's albedo + specular
    want = reference((0.5, 0.5, 0.5), 0.0, 1.0, np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]),
                     (1, 1, 1), (0, 0, 0))
    np.testing.assert_allclose(c, want, rtol=0.01)
    assert abs(float(phong["color"][28, 36, 0]) - float(c[0])) > 0.05  # another model drew it


def test_the_compute_raster_and_batches_shade_pbr_alike(sessions, monkeypatch):
    objects = "\n".join(f"      - {{primitive: sphere, radius: 0.35, translate: [{x}, {y}, 0], color: [0.7, 0.5, 0.3], "
                        f"metallic: {m}, roughness: {r}, emissive: [{e}, 0, 0]}}"
                        for x, y, m, r, e in [(-0.6, 0.4, 0, 0.3, 0), (0.6, 0.4, 1, 0.4, 0.1), (-0.6, -0.4, 0.5, 0.9, 0),
                                              (0.6, -0.4, 0, 0.6, 0.3)])
    images = {}
    # no sun disc: its sharp edge, seen in a reflection, turns the rasters' sub-step difference in
    # the normal into 1 % of colour (7 of 3648 values on the H100 with the default sun); the sky's
    # horizon is such an edge too, reflected at grazing angles on the rims (one rim pixel, 4 %, on
    # the H100): the environment's light is compared away from the silhouettes
    sky = "{type: Cubemap, source: sky, size: 32, sun_intensity: 0}"
    for raster in ("hardware", "compute"):
        for batching in ("1", "0"):
            monkeypatch.setenv("MRE_BATCHING", batching)
            images[raster, batching] = sessions.text(patch(objects, raster=raster)).render()
            lit = sessions.text(patch(objects, raster=raster, environment=sky, ambient=True)).render()
            images[raster, batching] = {**images[raster, batching], "env_color": lit["color"],
                                        "ambient": lit["ambient"]}
    ref = images["hardware", "1"]
    covered = ref["position"][..., 3] == 1.0
    for key, out in images.items():
        assert np.array_equal(out["position"][..., 3] == 1.0, covered) or key[0] == "compute"
        same = (out["position"][..., 3] == 1.0) & covered
        # the rasters run the same shading in different stages (fragment, compute: the compiler fuses
        # multiply-adds differently): on the H100 bright highlights differed by 3 half-float steps
        # (2.6e-3 relative), on llvmpipe by under one
        inner = interior(same)
        for name, where in (("color", same), ("env_color", inner), ("ambient", inner)):
            np.testing.assert_allclose(out[name][where], ref[name][where], rtol=4 * 2.0 ** -10, atol=2e-3,
                                       err_msg=f"{key} {name}")
    assert np.all(ref["ambient"][covered][:, 3] == 1.0) and np.all(ref["ambient"][~covered] == 0)


def test_pbr_pins_are_checked_like_the_others(mre, write_patch):
    path = write_patch(patch("      - {primitive: sphere, metallic: 1.5}"))
    res = mre("validate", str(path))
    assert res.returncode == 1 and "metallic" in res.stderr and "\n" not in res.stderr.strip()



def test_what_a_pbr_file_brings_is_no_note_and_a_third_uv_set_is(tmp_path, mre):
    """Maps with transforms of their own are drawn (no note); a material reading three TEXCOORD
    sets is drawn with two of them and said so."""
    emissive = np.full((2, 2, 4), 255, np.uint8)
    plain = write_quad_gltf(tmp_path / "plain.gltf", {"pbrMetallicRoughness": {"metallicFactor": 0.3},
                                                      "emissiveFactor": [0.5, 0.5, 0.5],
                                                      "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4}}},
                            {"emissiveTexture": emissive, "occlusionTexture": emissive})
    doc = json.loads(plain.read_text())
    doc["materials"][0]["emissiveTexture"]["extensions"] = {"KHR_texture_transform": {"scale": [2, 2]}}
    plain.write_text(json.dumps(doc))
    own = write_quad_gltf(tmp_path / "own.gltf", {"emissiveFactor": [1, 1, 1]},
                          {"occlusionTexture": emissive, "emissiveTexture": emissive,
                           "pbrMetallicRoughness.metallicRoughnessTexture": emissive})
    doc = json.loads(own.read_text())
    doc["materials"][0]["emissiveTexture"]["texCoord"] = 1
    doc["materials"][0]["pbrMetallicRoughness"]["metallicRoughnessTexture"]["texCoord"] = 2
    own.write_text(json.dumps(doc))
    for name, note in (("plain", None), ("own", "textures on a third TEXCOORD set (drawn with the first texture's set)")):
        (tmp_path / f"{name}.yaml").write_text(patch(f"      - {{file: {name}.gltf}}", camera=FACING))
        res = mre("render", f"{name}.yaml", "-o", f"{name}.png")
        assert res.returncode == 0, res.stderr
        assert (note in res.stderr) if note else ("ignored" not in res.stderr), res.stderr


REPEAT, CLAMP, MIRROR, NEAREST = 10497, 33071, 33648, 9728


def _wrapped(t: np.ndarray, mode: int) -> np.ndarray:
    """Texture coordinates wrapped as the glTF (OpenGL) wrap mode does."""
    if mode == REPEAT:
        return t - np.floor(t)
    if mode == CLAMP:
        return np.clip(t, 0.0, 1.0 - 1e-9)
    m = np.mod(t, 2.0)
    return np.where(m < 1.0, m, 2.0 - m)


@pytest.mark.parametrize("wrap_s, wrap_t", [(REPEAT, CLAMP), (CLAMP, MIRROR), (MIRROR, REPEAT)])
def test_sampler_wrap_modes_per_axis_at_known_uv(sessions, tmp_path, wrap_s, wrap_t):
    """uv from -1 to 2 across a quad, a 4x4 texture whose red counts columns and green rows, read
    with the nearest texel: each of 12 bands per axis shows the texel the wrap mode picks."""
    levels = np.array([0, 85, 170, 255], np.uint8)
    texture = np.zeros((4, 4, 4), np.uint8)
    texture[..., 0] = levels[None, :]
    texture[..., 1] = levels[:, None]
    texture[..., 3] = 255
    write_quad_gltf(tmp_path / "q.gltf", {"pbrMetallicRoughness": {}},
                    {"pbrMetallicRoughness.baseColorTexture": texture}, uv_range=(-1.0, 2.0),
                    sampler={"magFilter": NEAREST, "minFilter": NEAREST, "wrapS": wrap_s, "wrapT": wrap_t})
    s = sessions.text(patch("      - {file: q.gltf}", shader="Constant_MRT", size=(120, 120),
                            camera="position: [0, 0, 2.0], target: [0, 0, 0], fov: 60"), base_dir=tmp_path)
    out = s.render()
    rows, cols = np.nonzero(out["position"][..., 3] == 1.0)
    (r0, r1), (c0, c1) = (rows.min(), rows.max()), (cols.min(), cols.max())
    centres = -1.0 + (np.arange(12) + 0.5) * 0.25  # the bands' middles in uv
    x = np.rint(c0 + (centres + 1.0) / 3.0 * (c1 - c0 + 1) - 0.5).astype(int)
    y = np.rint(r0 + (centres + 1.0) / 3.0 * (r1 - r0 + 1) - 0.5).astype(int)
    decoded = srgb_to_linear(levels / 255.0)
    want_red = decoded[np.minimum((_wrapped(centres, wrap_s) * 4).astype(int), 3)]
    want_green = decoded[np.minimum((_wrapped(centres, wrap_t) * 4).astype(int), 3)]
    np.testing.assert_allclose(out["color"][(r0 + r1) // 2, x, 0], want_red, atol=2e-3)
    np.testing.assert_allclose(out["color"][y, (c0 + c1) // 2, 1], want_green, atol=2e-3)


def _gltf_transform(offset, rotation, scale) -> np.ndarray:
    """KHR_texture_transform's matrix as the extension's text defines it (T * R * S, the rotation
    written out here apart from the reader's)."""
    c, s = np.cos(rotation), np.sin(rotation)
    return np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1]]) @ \
        np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ np.diag([scale[0], scale[1], 1.0])


EMISSIVE_LEVELS = np.array([0, 85, 170, 255], np.uint8)
DARK = "{type: DirectionalLight, intensity: 0, direction: [0, 0, -1], color: [1, 1, 1], ambient: [0, 0, 0]}"


def write_emissive_quad(path, transform: dict, tex_coord: int = 0, second_uvs=None):
    """A quad whose base colour tiles twice (a KHR_texture_transform of its own) and whose 4x4
    emissive map (red counting columns, green rows; read with the nearest texel) reads the set
    ``tex_coord`` through ``transform`` (KHR_texture_transform's fields)."""
    emissive = np.zeros((4, 4, 4), np.uint8)
    emissive[..., 0], emissive[..., 1], emissive[..., 3] = EMISSIVE_LEVELS[None, :], EMISSIVE_LEVELS[:, None], 255
    write_quad_gltf(path, {"pbrMetallicRoughness": {}, "emissiveFactor": [1, 1, 1]},
                    {"pbrMetallicRoughness.baseColorTexture": np.full((2, 2, 4), 200, np.uint8),
                     "emissiveTexture": emissive},
                    sampler={"magFilter": NEAREST, "minFilter": NEAREST}, second_uvs=second_uvs)
    doc = json.loads(path.read_text())
    material = doc["materials"][0]
    material["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {"KHR_texture_transform": {"scale": [2, 2]}}
    material["emissiveTexture"].update(texCoord=tex_coord, extensions={"KHR_texture_transform": transform})
    path.write_text(json.dumps(doc))


def assert_emissive_texels(out, uv_of, transform: dict):
    """Lit by nothing, each inner pixel away from a texel edge shows the emissive texel that
    ``transform`` picks at ``uv_of(x, y)``, the glTF uv its world position (x, y) reads."""
    position = out["position"].astype(np.float64)
    covered = interior(position[..., 3] == 1.0)
    u, v = uv_of(position[..., 0], position[..., 1])
    t = _gltf_transform(transform.get("offset", (0, 0)), transform.get("rotation", 0.0), transform.get("scale", (1, 1)))
    texel = np.stack([t[0, 0] * u + t[0, 1] * v + t[0, 2], t[1, 0] * u + t[1, 1] * v + t[1, 2]], -1) * 4.0
    clear = covered & np.all(np.abs(texel - np.rint(texel)) > 0.05, axis=-1)  # not at a texel edge
    assert clear.sum() > 2000
    column, row = (np.floor(texel) % 4).astype(int).transpose(2, 0, 1)
    decoded = srgb_to_linear(EMISSIVE_LEVELS / 255.0)
    want = np.stack([decoded[column], decoded[row]], -1)
    np.testing.assert_allclose(out["color"][..., :2][clear], want[clear], atol=2e-3)


@pytest.mark.parametrize("raster, batching", [("hardware", "1"), ("hardware", "0"), ("compute", "1")])
def test_a_map_with_its_own_texture_transform_reads_its_own_coordinates(sessions, tmp_path, monkeypatch,
                                                                       raster, batching):
    """The emissive map has a transform of its own (offset, rotation, scale; as gltfpack writes for
    quantized uvs) beside the base colour's: each pixel shows the emissive texel that the map's
    own transform of the pixel's uv picks, whichever raster and draw path draws it."""
    monkeypatch.setenv("MRE_BATCHING", batching)
    transform = {"offset": [0.25, 0.5], "rotation": 0.3, "scale": [1.5, 0.75]}
    write_emissive_quad(tmp_path / "q.gltf", transform)
    out = sessions.text(patch("      - {file: q.gltf}", light=DARK, camera=FACING, size=(96, 96), raster=raster),
                        base_dir=tmp_path).render()
    # the camera looks down -z from (0, 0, 2.2): world x, y = view x, y; the quad's uv (0, 0) is its
    # top left (x, y) = (-1, 1), (1, 1) its bottom right
    assert_emissive_texels(out, lambda x, y: ((x + 1.0) / 2.0, (1.0 - y) / 2.0), transform)


@pytest.mark.parametrize("batching", ["1", "0"])
def test_a_map_on_texcoord_1_reads_the_second_set_through_its_own_transform(sessions, tmp_path, monkeypatch,
                                                                           batching):
    """The emissive map reads TEXCOORD_1, which runs across the quad another way (u1 = 1 - y,
    v1 = (x + 1) / 2: turned and stretched), through a transform of its own: each pixel shows the
    emissive texel of its TEXCOORD_1 so transformed, drawn by the hardware raster under auto (the
    compute raster reads one set: refused)."""
    monkeypatch.setenv("MRE_BATCHING", batching)
    transform = {"offset": [0.1, 0.2], "rotation": 0.4, "scale": [0.8, 1.3]}
    corners = [[2.0, 0.0], [2.0, 1.0], [0.0, 1.0], [0.0, 0.0]]  # (1 - y, (x + 1) / 2) at BL, BR, TR, TL
    write_emissive_quad(tmp_path / "q.gltf", transform, tex_coord=1, second_uvs=corners)
    s = sessions.text(patch("      - {file: q.gltf}", light=DARK, camera=FACING, size=(96, 96), raster="auto"),
                      base_dir=tmp_path)
    out = s.render()
    assert s.stats.notes["front"]["raster"] == "hardware"
    assert_emissive_texels(out, lambda x, y: (1.0 - y, (x + 1.0) / 2.0), transform)
    with pytest.raises(Exception, match="second uv set"):
        sessions.text(patch("      - {file: q.gltf}", light=DARK, camera=FACING, size=(96, 96), raster="compute"),
                      base_dir=tmp_path).render()


@pytest.mark.parametrize("min_filter", [None, 9729, 9987])  # unset, LINEAR, LINEAR_MIPMAP_LINEAR
@pytest.mark.parametrize("mag_filter", [NEAREST, 9729])
def test_magnification_follows_mag_filter_whatever_the_minification(sessions, tmp_path, min_filter, mag_filter):
    """A 4x4 texture across 100-odd pixels is magnified: with magFilter NEAREST every pixel shows
    one texel (four levels a channel), whatever minFilter says; with LINEAR, blends between."""
    levels = np.array([0, 85, 170, 255], np.uint8)
    texture = np.zeros((4, 4, 4), np.uint8)
    texture[..., 0] = levels[None, :]
    texture[..., 1] = levels[:, None]
    texture[..., 3] = 255
    sampler = {"magFilter": mag_filter, **({"minFilter": min_filter} if min_filter else {})}
    write_quad_gltf(tmp_path / "q.gltf", {"pbrMetallicRoughness": {}},
                    {"pbrMetallicRoughness.baseColorTexture": texture}, sampler=sampler)
    out = sessions.text(patch("      - {file: q.gltf}", shader="Constant_MRT", size=(120, 120),
                              camera="position: [0, 0, 2.0], target: [0, 0, 0], fov: 60"), base_dir=tmp_path).render()
    red = out["color"][out["position"][..., 3] == 1.0][:, 0].astype(np.float64)
    assert len(red) > 5000
    off = np.abs(red[:, None] - srgb_to_linear(levels / 255.0)[None, :]).min(axis=1)
    if mag_filter == NEAREST:
        assert off.max() < 2e-3, off.max()
    else:
        assert (off > 0.02).mean() > 0.3  # bilinear: most pixels between two texels' values


# -- alpha masking (glTF MASK; BLEND drawn as MASK) -------------------------------------------------
def _half_transparent() -> np.ndarray:
    """4x4 white texels, the left two columns with alpha 0.2, the right two opaque."""
    pixels = np.full((4, 4, 4), 255, np.uint8)
    pixels[:, :2, 3] = 51
    return pixels


@pytest.mark.parametrize("mode, cutoff, cut", [("OPAQUE", None, False), ("MASK", 0.5, True), ("MASK", 0.1, False),
                                               ("BLEND", None, True)])
@pytest.mark.parametrize("batching", ["1", "0"])
def test_masked_parts_are_cut_out_of_the_front_pass(sessions, tmp_path, monkeypatch, mode, cutoff, cut, batching):
    monkeypatch.setenv("MRE_BATCHING", batching)
    material = {"pbrMetallicRoughness": {}, "alphaMode": mode, **({"alphaCutoff": cutoff} if cutoff else {})}
    write_quad_gltf(tmp_path / "q.gltf", material, {"pbrMetallicRoughness.baseColorTexture": _half_transparent()},
                    sampler={"magFilter": NEAREST, "minFilter": NEAREST})
    out = sessions.text(patch("      - {file: q.gltf}\n      - {primitive: sphere, radius: 0.3, translate: [0, 0, -2]}",
                              camera=FACING), base_dir=tmp_path).render()
    covered = out["position"][..., 3] == 1.0
    rows, cols = np.nonzero(covered)
    middle = (rows.min() + rows.max()) // 2
    w = covered.shape[1]
    left, right = covered[middle, w // 4: w // 2 - 3], covered[middle, w // 2 + 3: 3 * w // 4]
    assert right.all()
    assert (not left.any()) if cut else left.all()


def test_an_objects_alpha_cutoff_pin_cuts_it_and_the_compute_raster_refuses_it(sessions, mre, write_patch):
    objects = "      - {primitive: sphere, radius: 0.6, color: [1, 0, 0, 0.4], alpha_cutoff: 0.5}"
    out = sessions.text(patch(objects)).render()
    assert not (out["position"][..., 3] == 1.0).any()  # alpha 0.4 < 0.5: cut out everywhere
    kept = sessions.text(patch(objects.replace("0.4]", "0.6]"))).render()
    assert (kept["position"][..., 3] == 1.0).sum() > 300
    res = mre("render", str(write_patch(patch(objects, raster="compute"))), "-o", "x.png")
    assert res.returncode == 1 and "alpha-masked" in res.stderr and "'raster'" in res.stderr, res.stderr
    assert "\n" not in res.stderr.strip()


def test_cut_out_leaves_cast_cut_out_shadows(sessions, tmp_path):
    """The shadow map of a quad whose left half is cut out holds about half the texels the opaque
    quad's does (same geometry, same fit)."""
    counts = {}
    for mode in ("OPAQUE", "MASK"):
        write_quad_gltf(tmp_path / f"{mode}.gltf", {"pbrMetallicRoughness": {}, "alphaMode": mode},
                        {"pbrMetallicRoughness.baseColorTexture": _half_transparent()},
                        sampler={"magFilter": NEAREST, "minFilter": NEAREST})
        text = f"""
mre: 1
settings: {{size: [32, 32]}}
nodes:
  sun: {{type: DirectionalLight, direction: [0, 0, -1]}}
  scene: {{type: Scene, objects: [{{file: {mode}.gltf}}]}}
  shadow: {{type: VSMShadowMap, size: 128}}
links: [scene.scene -> shadow.scene, sun.light -> shadow.light]
outputs: {{moments: shadow.moments}}
"""
        moments = sessions.text(text, base_dir=tmp_path).render("moments")
        counts[mode] = int((moments[..., 0] < 0.999).sum())
    assert counts["OPAQUE"] > 2000
    assert 0.4 < counts["MASK"] / counts["OPAQUE"] < 0.6, counts


def test_the_shipped_pbr_example_is_trimeshs_file_drawn_without_a_note(tmp_path, mre):
    """examples/material_study.py (trimesh's exporter) writes what patches/pbr.yaml draws: metals and
    non-metals sweeping roughness, a metallic-roughness map, an emissive strength, a masked
    double-sided panel; the shipped file is that script's, and the patch renders it with nothing
    ignored."""
    import subprocess
    import sys
    from pathlib import Path

    from mre_graph.render.gltf import read_gltf
    from mre_graph.resources import resource_dir
    script = Path(__file__).resolve().parents[1] / "examples" / "material_study.py"
    out = tmp_path / "study.glb"
    subprocess.run([sys.executable, str(script), str(out)], check=True, capture_output=True, timeout=120)
    shipped = resource_dir("patches") / "material_study.glb"
    assert out.read_bytes() == shipped.read_bytes()  # regenerate it: python examples/material_study.py
    materials = [p.material for p in read_gltf(shipped).primitives]
    metals = sorted(m.roughness for m in materials if m.metallic == 1.0 and m.metallic_roughness_texture is None)
    plastics = sorted(m.roughness for m in materials if m.metallic == 0.0 and not any(m.emissive))
    assert len(metals) == 5 and metals[0] < 0.1 and metals[-1] > 0.85 and len(plastics) >= 5
    assert sum(m.metallic_roughness_texture is not None for m in materials) == 1  # the floor
    assert [m.emissive[0] for m in materials if any(m.emissive)] == [pytest.approx(6.0)]
    assert [(m.alpha_mode, m.double_sided) for m in materials if m.alpha_mode != "OPAQUE"] == [("MASK", True)]
    res = mre("render", str(resource_dir("patches") / "pbr.yaml"), "-o", "x.png", "--size", "96x54")
    assert res.returncode == 0 and "note" not in res.stderr, res.stderr


# -- image-based light: FillFront's environment, and the ambient kept apart for the AO -------------
def uniform_sky(c) -> str:
    return (f"{{type: Cubemap, source: sky, size: 16, zenith: {list(c)}, horizon: {list(c)}, ground: {list(c)}, "
            "sun_intensity: 0}")


DARK_SUN = "{type: DirectionalLight, intensity: 1, direction: [0, 0, -1], color: [0, 0, 0], ambient: [5, 5, 5]}"


@pytest.mark.parametrize("metallic, roughness", [(0.0, 0.3), (0.0, 1.0), (1.0, 0.2), (1.0, 0.9), (0.5, 0.5)])
def test_a_uniform_environment_is_reflected_as_uniform_ambient_light(sessions, metallic, roughness):
    """Under a uniform environment every mip level and the irradiance are the environment itself:
    the image-based light is then the float64 reference's uniform ambient term, and the light's own
    ambient (5 here) is not added."""
    base, sky = (0.85, 0.45, 0.25), (0.6, 0.5, 0.4)
    s = sessions.text(patch(f"      - {{primitive: sphere, radius: 1, segments: 96, color: {list(base)}, "
                            f"metallic: {metallic}, roughness: {roughness}}}", light=DARK_SUN,
                            environment=uniform_sky(sky)))
    out = s.render()
    mask, n, v, l = shading_frame(s, out)
    stored = stored_uniform(s)
    np.testing.assert_allclose(stored, sky, rtol=2.0 ** -10)
    shade = lambda normal: reference(base, metallic, roughness, normal, v, l, (0, 0, 0), stored)  # noqa: E731
    want = shade(n)
    got = out["color"][..., :3].astype(np.float64)
    assert mask.sum() > 1500
    bad = (np.abs(got - want) > storage_tolerance(shade, n, want))[mask]
    assert bad.mean() <= 1e-3, bad.mean()


def test_a_white_non_metal_in_a_uniform_environment_reflects_it_whole_and_no_more(sessions):
    s = sessions.text(patch("      - {primitive: sphere, radius: 1, segments: 64, color: [1, 1, 1], metallic: 0, "
                            "roughness: 0.7}", light=DARK_SUN, environment=uniform_sky((0.6, 0.6, 0.6))))
    out = s.render()
    covered = out["position"][..., 3] == 1.0
    got = out["color"][covered][:, :3]
    stored = stored_uniform(s)
    np.testing.assert_allclose(got, np.broadcast_to(stored, got.shape), rtol=2.0 ** -10)
    assert got.max() <= stored.max() * (1 + 2.0 ** -11)  # at most the storage step above


def stored_uniform(s) -> np.ndarray:
    """The radiance the uniform cube map holds (half floats, as the device rounded them)."""
    faces = s.value("env.cubemap")[0].faces.reshape(-1, 3).astype(np.float64)
    assert np.all(faces == faces[0])
    return faces[0]


def _world(s, vectors: np.ndarray) -> np.ndarray:
    view = np.asarray(s.value("cam.camera")[0].view, np.float64)
    return vectors @ view[:3, :3]  # view -> world: the rotation's transpose


@pytest.mark.parametrize("raster", ["hardware", "compute"])
def test_a_direction_dependent_environment_mirror_metal_and_rough_dielectric(sessions, tmp_path, raster):
    """L(d) = 0.5 + 0.4 d (each axis its own channel): a white mirror-like metal shows
    share * L(r) around the mirror direction r; a white rough dielectric the exact diffuse part
    (1 - share) * (0.5 + 0.4 * 2/3 n), its specular part bounded by the environment's range."""
    from helpers import write_equirect
    fn = lambda d: 0.5 + 0.4 * d  # noqa: E731
    write_equirect(tmp_path / "env.exr", fn)
    env = f"{{type: Cubemap, source: equirect, file: {tmp_path / 'env.exr'}, size: 64}}"
    objects = ("      - {primitive: sphere, radius: 0.55, segments: 96, translate: [-0.6, 0, 0], color: [1, 1, 1], "
               "metallic: 1, roughness: 0}\n"
               "      - {primitive: sphere, radius: 0.55, segments: 96, translate: [0.6, 0, 0], color: [1, 1, 1], "
               "metallic: 0, roughness: 1}")
    s = sessions.text(patch(objects, light=DARK_SUN, environment=env, raster=raster, size=(112, 64)))
    out = s.render()
    mask, n, v, _ = shading_frame(s, out)
    nv = np.sum(n * v, axis=-1, keepdims=True)
    r = _world(s, 2 * nv * n - v)
    got = out["color"][..., :3].astype(np.float64)
    left = mask & (np.arange(112)[None, :] < 56)
    right = mask & (np.arange(112)[None, :] >= 56)
    assert left.sum() > 600 and right.sum() > 600
    metal = specular_share(np.ones(3), 0.045, np.maximum(nv, 0)) * fn(r)
    # texels of a 64-texel face interpolate the environment, and roughness 0.045 blends in a
    # quarter of the next mip level: a texel's worth of the gradient
    np.testing.assert_allclose(got[left], metal[left], atol=0.02)
    share = specular_share(np.full(3, 0.04), 1.0, np.maximum(nv, 0))
    diffuse = (1 - share) * (0.5 + 0.4 * (2.0 / 3.0) * _world(s, n))
    # the specular part is the coarsest mip's average of L, somewhere in L's range 0.1 .. 0.9
    assert np.all(got[right] >= diffuse[right] + share[right] * 0.1 - 3e-3)
    assert np.all(got[right] <= diffuse[right] + share[right] * 0.9 + 3e-3)
    # and the diffuse part follows the normal: the top of the sphere is bluer... greener (+y)
    assert np.corrcoef(got[right][:, 1], _world(s, n)[right][:, 1])[0, 1] > 0.95


AO_PATCH = """
mre: 1
settings: {{size: [96, 64]}}
nodes:
  cam: {{type: Camera, position: [0, 1.2, 3.4], target: [0, 0.1, 0], fov: 45}}
  sun: {{type: DirectionalLight, direction: [-0.4, -1, -0.5], ambient: [0.2, 0.2, 0.2]}}
  env: {sky}
  scene:
    type: Scene
    objects:
      - {{primitive: sphere, radius: 0.5, segments: 48, translate: [-0.6, 0.5, 0], color: [0.8, 0.6, 0.4], metallic: 1, roughness: 0.4}}
      - {{primitive: sphere, radius: 0.5, segments: 48, translate: [0.6, 0.5, 0], color: [0.5, 0.7, 0.3]}}
      - {{primitive: box, size: [3, 0.1, 2], translate: [0, -0.05, 0], color: [0.7, 0.7, 0.7], metallic: 0, roughness: 0.8}}
  front: {{type: FillFront, shader: PhongDirectional_MRT}}
  ssao: {{type: SSAO, radius: 0.6}}
  light: {{type: CubemapIllumination, diffuse: [0.4, 0.4, 0.4], specular: 0.1, ao_strength: 0.5}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - sun.light -> front.light
  - env.cubemap -> front.environment
  - front.position -> ssao.position
  - front.normal -> ssao.normal
  - cam.camera -> ssao.camera
  - front.color -> light.color
  - front.position -> light.position
  - front.normal -> light.normal
  - cam.camera -> light.camera
  - env.cubemap -> light.cubemap
  - ssao.ao -> light.ao
{ambient_link}
outputs: {{image: light.output, color: front.color, normal: front.normal, ao: ssao.ao{ambient_out}}}
"""


def test_the_ambient_kept_apart_is_occluded_by_the_ao_and_the_rest_is_as_before(sessions):
    """FillFront's ambient (PBR pixels, alpha 1) holds their environment light apart from colour;
    CubemapIllumination occludes it: out = color * mix(1, ao, s) + ao * ambient there, while Phong
    pixels (alpha 0) are lit by its formula exactly as without the link; without the ambient target
    the same light is in colour."""
    sky = "{type: Cubemap, source: sky, size: 32, sun_intensity: 0}"
    apart = sessions.text(AO_PATCH.format(sky=sky, ambient_link="  - front.ambient -> light.ambient",
                                          ambient_out=", ambient: front.ambient")).render()
    together = sessions.text(AO_PATCH.format(sky=sky, ambient_link="", ambient_out="")).render()
    own = apart["ambient"][..., 3] == 1.0
    phong = (apart["normal"][..., 3] > 0) & ~own
    assert own.sum() > 800 and phong.sum() > 300
    assert np.all(apart["ambient"][~own] == 0)
    c, a, ao = (apart[k].astype(np.float64) for k in ("color", "ambient", "ao"))
    want = c[..., :3] * (1 - 0.5 + 0.5 * ao[..., :1]) + ao[..., :1] * a[..., :3]
    np.testing.assert_allclose(apart["image"][own][:, :3], want[own], rtol=2.0 ** -10, atol=1e-3)
    assert np.abs(a[own][:, :3]).max() > 0.05 and (ao[own][:, 0] < 0.9).sum() > 20  # light there, and AO on it
    np.testing.assert_array_equal(apart["image"][phong], together["image"][phong])
    # the front pass's colour without the target is colour plus the ambient kept apart
    np.testing.assert_allclose(together["color"][own][:, :3], (c + a)[own][:, :3], rtol=2.0 ** -10, atol=1e-3)
