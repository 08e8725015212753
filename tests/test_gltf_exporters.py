"""glTF files written by exporters this project did not write (Blender 3.4's glTF-Blender-IO and
assimp 5.2; tests/data/exporters/README.md says how each was made), drawn by the engine and
checked against what the glTF 2.0 specification says each file means: base colour factor times
the sRGB-decoded texture, COLOR_0 interpolated, metallic-roughness factors and map, MASK and
doubleSided coverage, emissive strength, normal maps in the file's tangent frame, node
hierarchies, KHR_texture_transform, a second uv set. Colours are read as linear floats from FillFront's colour
target (RGBA16F), not from tone-mapped PNGs.

Every camera here looks down -z from (cam_x, 0, cam_z) without turning, so view space is world
space moved by the camera: world = position buffer + camera position.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from mre_graph.render.gltf_info import inspect_gltf
from mre_graph.session import Session

DATA = Path(__file__).parent / "data" / "exporters"

# the values make_blender.py authored (the same constants as there)
QUADRANTS = {"bottom_left": (200, 100, 50), "bottom_right": (50, 200, 100),
             "top_left": (100, 50, 200), "top_right": (128, 128, 128)}  # 8-bit sRGB texels
QUADRANT_CENTRES = {"bottom_left": (-0.5, -0.5), "bottom_right": (0.5, -0.5),
                    "top_left": (-0.5, 0.5), "top_right": (0.5, 0.5)}  # on a -1..1 quad with upright uvs
BASE_FACTOR = np.array([0.5, 1.0, 0.75])
METAL_BASE = np.array([0.9, 0.6, 0.2])
EMITTED = np.array([1.0, 0.5, 0.25]) * 4.0  # emissiveFactor times KHR_materials_emissive_strength
NORMAL_TEXEL = np.array([0.3, 0.5, 0.8])

# Tolerances.
# FP16: the colour and normal targets are RGBA16F, 11 significant bits: 2**-11 relative, and a
# little more for values interpolated across a triangle in float32 before they are stored.
FP16_RTOL = 2 ** -10
# SRGB_RTOL: 8-bit sRGB textures are uploaded as SRGB8_ALPHA8 and decoded by the GL driver; Mesa
# llvmpipe's decode is not the exact curve: these texels came out up to 0.63% off it (100 ->
# 0.1282 for 0.1274; fp16 holds 0.1274 within 6e-5). 1% keeps an undecoded texel (0.39 for 100)
# and a missing factor (x2 on red) far outside.
SRGB_RTOL = 1e-2


def srgb_decode(byte: float) -> float:
    """The sRGB transfer function (IEC 61966-2-1), an 8-bit value to linear."""
    c = byte / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def gltf_json(path: Path) -> dict:
    """The JSON of a .gltf, or of a .glb's first chunk (read here, not by the engine's reader)."""
    data = path.read_bytes()
    if data[:4] == b"glTF":
        length, kind = struct.unpack_from("<II", data, 12)
        assert kind == 0x4E4F534A
        data = data[20:20 + length]
    return json.loads(data)


def patch(model: str, shader: str = "Constant_MRT", size=(64, 64), cam=(0.0, 0.0, 3.0), fov: float = 60,
          light: str | None = None) -> str:
    sun = f"  sun: {{type: DirectionalLight, {light}}}\n" if light else ""
    link = "  - sun.light -> front.light\n" if light else ""
    x, y, z = cam
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:
  cam: {{type: Camera, position: [{x}, {y}, {z}], target: [{x}, {y}, {z - 1}], fov: {fov}}}
  scene: {{type: Scene, objects: [{{file: {model}}}]}}
{sun}  front: {{type: FillFront, shader: {shader}}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
{link}outputs: {{image: front.color, position: front.position, normal: front.normal}}
"""


def render(model: str, cam=(0.0, 0.0, 3.0), size=(64, 64), fov: float = 60, **kwargs) -> dict:
    """The file drawn: ``image`` (linear colour), ``normal``, ``covered``, ``world`` (x, y, z of
    what each pixel shows) and ``plane``: where each pixel's ray meets z = 0, drawn or not (every
    file here lies in that plane, as the check on the covered pixels says)."""
    with Session.from_text(patch(model, cam=cam, size=size, fov=fov, **kwargs), base_dir=DATA) as session:
        out = session.render(["image", "position", "normal"])
    out = {name: np.asarray(value, np.float64) for name, value in out.items()}
    out["covered"] = out["position"][..., 3] == 1
    out["world"] = out["position"][..., :3] + np.asarray(cam)
    (w, h), half = size, np.tan(np.radians(fov) / 2) * cam[2]  # half the view height at z = 0
    x = cam[0] + ((np.arange(w) + 0.5) / w * 2 - 1) * half * w / h
    y = cam[1] + (1 - (np.arange(h) + 0.5) / h * 2) * half  # the first row is the top
    out["plane"] = np.stack(np.broadcast_arrays(x[None, :], y[:, None]), axis=-1)
    # vertices snap to the rasteriser's subpixel grid: 8 bits on NVIDIA (1/256 of a pixel; measured
    # 1.8e-4 world units on an H100 with 0.054-unit pixels), finer on llvmpipe
    snap = 2 * half / h / 256
    np.testing.assert_allclose(out["world"][out["covered"]], np.c_[out["plane"][out["covered"]], np.zeros(
        out["covered"].sum())], atol=1e-4 + snap)
    return out


def near(out: dict, x: float, y: float, r: float = 0.15) -> np.ndarray:
    """Covered pixels whose world point lies within ``r`` (in x and y) of (x, y)."""
    world = out["world"]
    return out["covered"] & (np.abs(world[..., 0] - x) < r) & (np.abs(world[..., 1] - y) < r)


def test_every_file_draws_without_a_note_but_assimps_extensions():
    """What the engine ignores of these files, in its one-line note: nothing of Blender's files
    (KHR_texture_transform and KHR_materials_emissive_strength are drawn); of assimp's, the
    KHR_materials_pbrSpecularGlossiness copy of each material (the spec's fallback, the metallic-
    roughness part, is drawn) and FB_ngon_encoding (a hint about how triangles were made)."""
    for path in sorted(DATA.glob("blender_*.gl*")):
        info = inspect_gltf(path)
        assert info.errors == [] and info.ignored == [], (path.name, info)
        assert gltf_json(path)["asset"]["generator"].startswith("Khronos glTF Blender I/O v3.4"), path.name
    info = inspect_gltf(DATA / "assimp_two_quads.glb")
    assert info.errors == []
    assert info.ignored == ["extension KHR_materials_pbrSpecularGlossiness", "extension FB_ngon_encoding"]


def test_blender_base_colour_texture_times_its_factor_from_gltf_bin_and_png():
    """The .gltf + .bin + .png form: each quadrant of the 8x8 texture (4x4 texels of one colour,
    so linear filtering at its middle gives that texel) shows baseColorFactor (0.5, 1, 0.75) times
    the texel decoded from sRGB, upright (the image's top on the quad's top)."""
    doc = gltf_json(DATA / "blender_textured.gltf")
    assert doc["buffers"][0]["uri"] == "blender_textured.bin" and doc["images"][0]["uri"] == "quadrants.png"
    out = render("blender_textured.gltf")
    for quadrant, (x, y) in QUADRANT_CENTRES.items():
        pixels = out["image"][near(out, x, y)][:, :3]
        assert len(pixels) > 20, quadrant
        want = BASE_FACTOR * [srgb_decode(c) for c in QUADRANTS[quadrant]]
        np.testing.assert_allclose(pixels, np.broadcast_to(want, pixels.shape), rtol=SRGB_RTOL, atol=2e-4,
                                   err_msg=quadrant)


def test_blender_vertex_colours_are_interpolated_linear_colour_0():
    """COLOR_0 as Blender writes a float colour attribute (float VEC4, linear): its corners hold
    an affine function of the position, so every covered pixel is that function at its world
    point, whatever the triangulation (within fp16 storage)."""
    doc = gltf_json(DATA / "blender_vertex_colours.glb")
    colour = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]]
    assert (colour["componentType"], colour["type"]) == (5126, "VEC4")
    out = render("blender_vertex_colours.glb")
    covered = out["covered"]
    assert covered.sum() > 900  # the quad spans 2 of 3.46 view heights: about 37 x 37 pixels
    x, y = out["world"][..., 0][covered], out["world"][..., 1][covered]
    want = np.stack([0.5 + 0.4 * x, 0.45 + 0.35 * y, 0.3 - 0.1 * x + 0.15 * y], axis=1)
    np.testing.assert_allclose(out["image"][covered][:, :3], want, rtol=FP16_RTOL, atol=1e-3)


def _pbr_reference(world: np.ndarray, cam, base, metallic, roughness, light_dir, light) -> np.ndarray:
    """Light reflected by a surface facing +z under one directional light, float64: the spec's
    metallic-roughness BRDF (Appendix B, in its combined form: c_diff = base (1 - metallic),
    f0 = mix(0.04, base, metallic), F Schlick's, f = (1 - F) c_diff / pi + F D V) with GGX's D and
    the height-correlated Smith V (as docs/scenes.md says the engine computes it), times pi (the
    engine's light unit: lCol is what a white Lambert surface facing the light shows) and N.L."""
    n = np.array([0.0, 0.0, 1.0])
    v = np.asarray(cam) - world
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    l_vec = -np.asarray(light_dir, np.float64) / np.linalg.norm(light_dir)
    h = v + l_vec
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    nl, nv, nh = float(l_vec @ n), v @ n, h @ n
    vh = np.einsum("...i,...i->...", v, h)
    base = np.asarray(base, np.float64)
    f0 = 0.04 * (1 - metallic) + base * metallic
    fresnel = f0 + (1 - f0) * ((1 - vh) ** 5)[..., None]
    a2 = (roughness ** 2) ** 2
    d = a2 / (np.pi * (nh * nh * (a2 - 1) + 1) ** 2)
    vis = 0.5 / (nl * np.sqrt(nv * nv * (1 - a2) + a2) + nv * np.sqrt(nl * nl * (1 - a2) + a2))
    brdf = (1 - fresnel) * base * (1 - metallic) / np.pi + fresnel * (d * vis)[..., None]
    return np.pi * brdf * np.asarray(light) * nl


def test_blender_metallic_roughness_factors_and_map():
    """Under PBRDirectional_MRT, no ambient light: the left quad (metallicFactor 0.8,
    roughnessFactor 0.3) and the two halves of the right one's map (B metallic, G roughness:
    (0, 1) on the left half, (1, 128/255) on the right, its factors 1) reflect what the BRDF of
    those values gives at each pixel. Read wrongly (the map's channels swapped, a factor lost)
    they differ by far more than the tolerance: 2e-3 relative, twice fp16's step, for the view
    vectors and positions interpolated in float32 (measured on llvmpipe: under 1e-3)."""
    cam, light_dir, light = (0.0, 0.0, 5.0), (-0.3, -0.2, -1.0), 2.0
    doc = gltf_json(DATA / "blender_metal_rough.glb")
    mapped = doc["materials"][1]["pbrMetallicRoughness"]
    assert "metallicRoughnessTexture" in mapped and "metallicFactor" not in mapped
    out = render("blender_metal_rough.glb", cam=cam, size=(96, 48), fov=50, shader="PBRDirectional_MRT",
                 light=f"direction: {list(light_dir)}, intensity: {light}, ambient: [0, 0, 0]")
    world, x = out["world"], out["world"][..., 0]
    # away from the quads' edges and from the map's middle, where filtering mixes the halves
    inner = out["covered"] & (np.abs(world[..., 1]) < 0.8)
    regions = {"factors": (inner & (x > -1.9) & (x < -0.3), 0.8, 0.3),
               "map left": (inner & (x > 0.3) & (x < 0.9), 0.0, 1.0),
               "map right": (inner & (x > 1.3) & (x < 1.9), 1.0, 128 / 255)}
    for name, (where, metallic, roughness) in regions.items():
        assert where.sum() > 40, name
        want = _pbr_reference(world[where], cam, METAL_BASE, metallic, roughness, light_dir, light)
        np.testing.assert_allclose(out["image"][where][:, :3], want, rtol=2e-3, err_msg=name)
    # the three materials are far apart (so the checks above tell them apart)
    means = [out["image"][where][:, :3].mean(0) for where, _, _ in regions.values()]
    assert min(np.abs(a - b).max() for i, a in enumerate(means) for b in means[i + 1:]) > 0.1


def test_blender_alpha_clip_and_backface_culling():
    """alphaMode MASK (Blender's Alpha Clip, cutoff 0.5) with a texture whose top-left quadrant
    has alpha 0: that quadrant is cut out, the rest drawn with its texels. Two quads turned to face
    away from the camera: the one with backface culling off (doubleSided) is drawn in its colour
    with its normal turned towards the viewer; the one with it on is culled."""
    cam = (0.0, 0.0, 5.0)
    out = render("blender_alpha_sides.glb", cam=cam, size=(96, 48), fov=50)
    for quadrant, (x, y) in QUADRANT_CENTRES.items():
        at = (x - 1.1, y)  # the clipped quad sits at x = -1.1
        whole = (np.abs(out["plane"][..., 0] - at[0]) < 0.3) & (np.abs(out["plane"][..., 1] - at[1]) < 0.3)
        drawn = out["covered"] & whole
        if quadrant == "top_left":
            assert whole.sum() > 20 and not drawn.any()  # pixels there, none covered
        else:
            assert drawn.sum() > 20, quadrant
            want = [srgb_decode(c) for c in QUADRANTS[quadrant]]
            np.testing.assert_allclose(out["image"][drawn][:, :3], np.broadcast_to(want, (drawn.sum(), 3)),
                                       rtol=SRGB_RTOL, atol=2e-4, err_msg=quadrant)
    double = near(out, 1.1, 0.55, r=0.3)
    assert double.sum() > 25  # 0.6 x 0.6 of the quad: about 38 pixels
    np.testing.assert_allclose(out["image"][double][:, :3], np.broadcast_to([0.2, 0.7, 0.3], (double.sum(), 3)),
                               rtol=FP16_RTOL, atol=1e-4)
    assert np.all(out["normal"][double][:, 2] > 0.999)
    one_sided = (np.abs(out["plane"][..., 0] - 1.1) < 0.9) & (out["plane"][..., 1] < -0.1) & \
        (out["plane"][..., 1] > -0.9)
    assert one_sided.sum() > 40 and not (out["covered"] & one_sided).any()


def test_blender_emission_strength_multiplies_the_emissive_factor():
    """Emission (1, 0.5, 0.25) at strength 4 over a black base colour, under PBRDirectional_MRT
    with no light at all: every covered pixel is the emitted (4, 2, 1), which fp16 holds exactly
    (without the extension's strength it would be (1, 0.5, 0.25))."""
    doc = gltf_json(DATA / "blender_emissive.glb")
    assert doc["materials"][0]["extensions"]["KHR_materials_emissive_strength"]["emissiveStrength"] == 4
    out = render("blender_emissive.glb", shader="PBRDirectional_MRT", light="intensity: 0, ambient: [0, 0, 0]")
    pixels = out["image"][out["covered"]][:, :3]
    assert len(pixels) > 900
    np.testing.assert_allclose(pixels, np.broadcast_to(EMITTED, pixels.shape), rtol=FP16_RTOL)


def test_blender_normal_map_in_its_exported_tangent_frame():
    """A normal map of one texel (0.3, 0.5, 0.8) normalised, as 8 bits, with the TANGENT Blender
    wrote (+x, w = 1): the normal buffer (view space = world here) is normalize(T x + B y + N z) of
    the decoded texel, B = w N x T = +y (the image's up), within fp16 and the 8-bit decode."""
    doc = gltf_json(DATA / "blender_normal_map.glb")
    assert "TANGENT" in doc["meshes"][0]["primitives"][0]["attributes"]
    out = render("blender_normal_map.glb")
    normals = out["normal"][out["covered"]][:, :3]
    assert len(normals) > 900
    stored = np.round((NORMAL_TEXEL / np.linalg.norm(NORMAL_TEXEL) * 0.5 + 0.5) * 255)
    want = stored / 255 * 2 - 1
    want /= np.linalg.norm(want)
    np.testing.assert_allclose(normals, np.broadcast_to(want, normals.shape), atol=3e-3)


def test_blender_hierarchy_places_the_child_in_the_parents_frame():
    """A parent at (0.5, 0, 0) turned 90 degrees about +z and scaled 2, its child at (0.5, 0, 0) in
    the parent's frame: the parent's 0.25-half-size quad covers 0..1 x -0.5..0.5, the child's
    0.25 x 0.125 quad (turned, so tall) 0.25..0.75 x 0.5..1.5. Each colour's covered pixels lie
    within one pixel of that box and fill it (pixel count times pixel area within 15% of its area).
    Without the rotation the child would lie at (1.5, 0), wide; without the scale at (0.5, 0.5)."""
    cam = (0.5, 0.5, 4.0)
    out = render("blender_hierarchy.glb", cam=cam)
    pixel = 2 * 4.0 * np.tan(np.radians(30)) / 64  # world size of a pixel at z = 0
    for name, channel, (x0, x1, y0, y1) in (("parent", 0, (0.0, 1.0, -0.5, 0.5)),
                                            ("child", 2, (0.25, 0.75, 0.5, 1.5))):
        mine = out["covered"] & (out["image"][..., channel] > 0.5)
        xy = out["world"][mine][:, :2]
        assert xy.min(0) == pytest.approx([x0, y0], abs=pixel) and xy.max(0) == pytest.approx([x1, y1], abs=pixel)
        assert mine.sum() * pixel ** 2 == pytest.approx((x1 - x0) * (y1 - y0), rel=0.15), name


def assert_quadrants_show(out: dict, shows: dict[str, str]) -> None:
    """At each quadrant centre of the quad (``shows``' keys), the colour of the image's quadrant
    named beside it, sRGB-decoded."""
    for place, image_part in shows.items():
        pixels = out["image"][near(out, *QUADRANT_CENTRES[place])][:, :3]
        assert len(pixels) > 20, place
        want = [srgb_decode(c) for c in QUADRANTS[image_part]]
        np.testing.assert_allclose(pixels, np.broadcast_to(want, pixels.shape), rtol=SRGB_RTOL, atol=2e-4,
                                   err_msg=place)


def test_blender_mapping_node_as_khr_texture_transform():
    """A Mapping node (rotation 90 degrees, location (1, 0)), written as KHR_texture_transform
    (rotation pi/2, offset (0, 1)): glTF's uv' = (v, 1 - u), so the quad's bottom-left shows the
    image's bottom-right, its bottom-right the image's top-right, its top-right the top-left and
    its top-left the bottom-left, as Blender draws it."""
    doc = gltf_json(DATA / "blender_texture_transform.glb")
    transform = doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"]
    assert transform["KHR_texture_transform"]["rotation"] == pytest.approx(np.pi / 2)
    shows = {"bottom_left": "bottom_right", "bottom_right": "top_right", "top_right": "top_left",
             "top_left": "bottom_left"}
    out = render("blender_texture_transform.glb")
    assert_quadrants_show(out, shows)


def test_blender_a_second_uv_map_read_through_its_own_mapping():
    """Two uv maps: the base colour reads UVMap (upright), the emission the same image through
    UVMap.001 (turned: Blender's (v, 1 - u)) and a Mapping node (location (0.5, 0)), which the
    exporter writes as texCoord 1 with a KHR_texture_transform of its own (offset (0.5, 0)).
    Under no light only the emission shows: at each quadrant of the quad the texel Blender's
    nodes pick, (v + 0.5, 1 - u) wrapped, not the base colour's (u, v) nor the second set's
    without its transform."""
    doc = gltf_json(DATA / "blender_second_uv.glb")
    emissive = doc["materials"][0]["emissiveTexture"]
    assert emissive["texCoord"] == 1 and emissive["extensions"]["KHR_texture_transform"]["offset"] == [0.5, 0]
    assert "TEXCOORD_1" in doc["meshes"][0]["primitives"][0]["attributes"]
    shows = {"bottom_left": "top_right", "bottom_right": "bottom_right", "top_right": "bottom_left",
             "top_left": "top_left"}
    out = render("blender_second_uv.glb", shader="PBRDirectional_MRT", light="intensity: 0, ambient: [0, 0, 0]")
    assert_quadrants_show(out, shows)


def test_assimp_obj_to_glb_keeps_positions_and_material_colours():
    """An OBJ of two quads with Kd colours, converted by assimp: each quad is drawn where the OBJ
    put it (within a pixel) in the colour of its material's baseColorFactor (Kd), as Constant_MRT
    draws it; the other's colour nowhere."""
    cam = (0.0, 0.0, 5.0)
    out = render("assimp_two_quads.glb", cam=cam, size=(96, 48), fov=50)
    pixel = 2 * 5.0 * np.tan(np.radians(25)) / 48
    for colour, (x0, x1) in (((0.8, 0.4, 0.1), (-2.1, -0.1)), ((0.1, 0.3, 0.7), (0.1, 2.1))):
        mine = out["covered"] & (np.abs(out["image"][..., :3] - colour).max(-1) < 1e-3)
        xy = out["world"][mine][:, :2]
        assert xy.min(0) == pytest.approx([x0, -1], abs=pixel) and xy.max(0) == pytest.approx([x1, 1], abs=pixel)
        assert mine.sum() * pixel ** 2 == pytest.approx(4.0, rel=0.15)
    assert out["covered"].sum() == pytest.approx(8.0 / pixel ** 2, rel=0.15)  # no third colour anywhere
