"""glTF files rewritten by gltfpack (meshoptimizer's optimiser, a writer this project did not
write; tests/data/exporters/README.md says how): its default output stores positions as 14-bit
integers scaled back by the node transform, normals as 8-bit and uvs as 12-bit normalised shorts
with a KHR_texture_transform that scales them back, colours as 8-bit, all under the required
KHR_mesh_quantization. Each file must draw as the exporter's original it was made from, within
what that quantization and fp16 storage allow; the meshopt-compressed form (``gltfpack -c``) is
refused with one line, nothing written.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from helpers import assert_one_line_error, interior, snapping_slack
from mre_graph.render.gltf_info import inspect_gltf
from mre_graph.session import Session
from test_gltf_exporters import gltf_json

DATA = Path(__file__).parent / "data" / "exporters"
ORIGINALS = {  # gltfpack's file -> the exporter's file it was made from
    "gltfpack_textured.glb": "blender_textured.gltf",
    "gltfpack_vertex_colours.glb": "blender_vertex_colours.glb",
    "gltfpack_metal_rough.glb": "blender_metal_rough.glb",
    "gltfpack_alpha_sides.glb": "blender_alpha_sides.glb",
    "gltfpack_emissive.glb": "blender_emissive.glb",
    "gltfpack_normal_map.glb": "blender_normal_map.glb",
    "gltfpack_hierarchy.glb": "blender_hierarchy.glb",
    "gltfpack_texture_transform.glb": "blender_texture_transform.glb",
    "gltfpack_assimp_two_quads.glb": "assimp_two_quads.glb",
    "gltfpack_second_uv.glb": "blender_second_uv.glb",
}

# Tolerances.
# UNLIT_ATOL: gltfpack rounds each COLOR_0 channel to 8 bits (at most half a step, 0.5/255, off
# the original; interpolation across a triangle is linear, so no pixel strays further), and each
# image's colour target rounds to fp16 (values below 1: half a unit in the last place, 2**-12, in
# each, so 2**-11 between them). Measured on llvmpipe: 0.00244 (the vertex-coloured quad).
UNLIT_ATOL = 0.5 / 255 + 2.0 ** -11 + 1e-5  # the last term: float32 interpolation
# LIT_RTOL: lit by a sun the values reach 1 to 4, where one fp16 unit in the last place is up to
# 2**-10 of the value; 14-bit positions and these flat quads' normals (exact in 8 bits) move the
# shading by less. Measured on llvmpipe: 8.7e-4 of the value (the hierarchy, at 2.2).
LIT_RTOL = 2.0 ** -10 + 1e-5
# SHIFT_STEPS: how far the quantization moves what a pixel sees, in sub-pixel steps (2**-8 of a
# pixel), applied to each pixel's largest change to a neighbour (a texel edge under bilinear
# filtering): half a 12-bit uv step is 0.0067 pixel here (a texture spans the 55-pixel quad),
# half a 14-bit position step 0.0036 pixel, and a driver that snaps vertices to the sub-pixel
# grid (NVIDIA) may put the two files' vertices a step apart (0.0039 pixel): 0.014, 3.6 steps.
# A GPU's texture unit also rounds the bilinear weights, to 8 fractional bits on NVIDIA (the
# D3D minimum): the two files' slightly different uvs can land a weight step (1/256 texel) apart
# in each of the two weights (across and up), and a texel of the cut-out quad's 8x8 texture spans
# 4.6 pixels here, so that is 2 x 4.6 steps (llvmpipe keeps more bits). Measured: 4 fp16 units at
# a texel edge of the cut-out quad, lit, on llvmpipe without any of it; on an H100 up to 8.3
# steps along one pixel row of that quad, past what one weight's step and the vertex terms allow.
SHIFT_STEPS = 3.6 + 2 * 4.6

CAMERA = (0.3, 0.2, 3.0)  # looking down -z without turning: world = view-space position + CAMERA


def patch(model: Path, shader: str) -> str:
    return f"""
mre: 1
settings: {{size: [96, 96]}}
nodes:
  cam: {{type: Camera, position: [{CAMERA[0]}, {CAMERA[1]}, {CAMERA[2]}], target: [{CAMERA[0]}, {CAMERA[1]}, 0], fov: 60}}
  scene: {{type: Scene, objects: [{{file: {model.name}}}]}}
  sun: {{type: DirectionalLight, direction: [-0.3, -0.5, -1]}}
  front: {{type: FillFront, shader: {shader}}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - sun.light -> front.light
outputs: {{image: front.color, position: front.position}}
"""


def render(model: Path, shader: str, world: bool = False):
    """The linear colour (RGB) and coverage of ``model`` drawn with ``shader`` (and with
    ``world``, the world x of each pixel)."""
    with Session.from_text(patch(model, shader), base_dir=model.parent) as session:
        out = session.render(["image", "position"])
    position = np.asarray(out["position"], np.float64)
    found = np.asarray(out["image"], np.float64)[..., :3], position[..., 3] == 1
    return (*found, position[..., 0] + CAMERA[0]) if world else found


def assert_same(got: np.ndarray, want: np.ndarray, where: np.ndarray, rtol: float, atol: float, name: str):
    """``got`` equals ``want`` on ``where`` within ``atol + rtol * |want|`` plus the shift slack."""
    allowed = atol + rtol * np.abs(want) + snapping_slack(want, where, SHIFT_STEPS)[..., None]
    off = (np.abs(got - want) > allowed) & where[..., None]
    assert not off.any(), (name, int(off.any(-1).sum()), float(np.abs(got - want)[where].max()))


def test_every_gltfpack_file_is_quantized_and_read_without_an_error():
    """The files are what the module says: gltfpack's, KHR_mesh_quantization required, integer
    or normalised positions; the reader refuses none of them."""
    for name in ORIGINALS:
        doc = gltf_json(DATA / name)
        assert doc["asset"]["generator"].startswith("gltfpack"), name
        assert "KHR_mesh_quantization" in doc["extensionsRequired"], name
        positions = [doc["accessors"][p["attributes"]["POSITION"]] for m in doc["meshes"] for p in m["primitives"]]
        assert all(a["componentType"] != 5126 for a in positions), name  # not float
        assert inspect_gltf(DATA / name).errors == [], name


@pytest.mark.parametrize("name", sorted(ORIGINALS))
def test_gltfpack_file_draws_as_the_exporters_original_unlit(name):
    """Constant_MRT shows the file's colour as authored (factor x texture x COLOR_0): equal to the
    original's on every pixel both cover away from the silhouettes, and the coverage differs only
    on silhouette pixels (14-bit positions move an edge by far less than a pixel)."""
    want, want_covered = render(DATA / ORIGINALS[name], "Constant_MRT")
    got, covered = render(DATA / name, "Constant_MRT")
    assert want_covered.sum() > 500
    assert not ((covered ^ want_covered) & (interior(covered) | interior(want_covered))).any(), name
    both = interior(covered) & interior(want_covered)
    assert_same(got, want, both, 0.0, UNLIT_ATOL, name)


LIT = sorted(set(ORIGINALS) - {"gltfpack_vertex_colours.glb"})


@pytest.mark.parametrize("name", LIT)
def test_gltfpack_file_draws_as_the_exporters_original_lit(name):
    """The metallic-roughness shader under a sun (specular, normal map, emissive, hierarchy,
    metallic-roughness map): the same light on every inner pixel. (The vertex colours' 8-bit
    rounding is checked unlit.)"""
    want, want_covered = render(DATA / ORIGINALS[name], "PBRDirectional_MRT")
    got, covered = render(DATA / name, "PBRDirectional_MRT")
    both = interior(covered) & interior(want_covered)
    assert both.sum() > 500
    assert_same(got, want, both, LIT_RTOL, 1e-6, name)


def test_a_map_with_a_uv_transform_of_its_own_is_drawn_with_it():
    """gltfpack gives the metallic-roughness map (on a material without a base-colour texture)
    the KHR_texture_transform that scales its 12-bit uvs back, and the quad beside it no texture:
    the map reads its own transform, so no note, and the mapped quad (right, x > 0) draws as the
    original (checked on every pixel by the test above)."""
    assert inspect_gltf(DATA / "gltfpack_metal_rough.glb").ignored == []
    doc = gltf_json(DATA / "gltfpack_metal_rough.glb")
    slots = [m["pbrMetallicRoughness"].get("metallicRoughnessTexture") for m in doc["materials"]]
    assert any(s and "KHR_texture_transform" in s.get("extensions", {}) for s in slots)
    want, want_covered, x = render(DATA / "blender_metal_rough.glb", "PBRDirectional_MRT", world=True)
    got, covered = render(DATA / "gltfpack_metal_rough.glb", "PBRDirectional_MRT")
    right = interior(covered) & interior(want_covered) & (x > 0.1)  # the quads: x in [-2.1, -0.1] and [0.1, 2.1]
    assert right.sum() > 300 and np.ptp(want[right], axis=0).max() > 0.05  # the map varies the shading there
    assert_same(got, want, right, LIT_RTOL, 1e-6, "gltfpack_metal_rough.glb")


@pytest.fixture
def mre(mre_here):
    return mre_here


def test_meshopt_compressed_gltfpack_file_is_refused_in_validate_and_render(tmp_path, mre):
    """``gltfpack -c`` requires EXT_meshopt_compression: one line naming the file and the
    extension, exit 1, from validate and render alike, and no image written."""
    model = DATA / "gltfpack_textured_meshopt.glb"
    assert "EXT_meshopt_compression" in gltf_json(model)["extensionsRequired"]
    (tmp_path / model.name).write_bytes(model.read_bytes())
    (tmp_path / "p.yaml").write_text(patch(tmp_path / model.name, "Constant_MRT"))
    for command in (["validate", "p.yaml"], ["render", "p.yaml", "-o", "out.png"]):
        err = assert_one_line_error(mre(*command), "p.yaml:6:", model.name, "EXT_meshopt_compression",
                                    "gltfpack without -c")
        assert len(err.splitlines()) == 1, err
    assert not (tmp_path / "out.png").exists()
