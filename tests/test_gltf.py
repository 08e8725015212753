"""glTF files of the tests' own, one feature each: what stops a file is one line and exit 1,
what is ignored is one note per file, and doubleSided draws both faces of its primitive only."""
from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from helpers import assert_one_line_error
from mre_graph.render.gltf_info import inspect_gltf
from mre_graph.session import Session


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

# a unit quad in the xy plane facing +z (counter-clockwise seen from +z), with uvs
QUAD_POSITIONS = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
QUAD_UVS = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
QUAD_INDICES = np.array([0, 1, 2, 0, 2, 3], np.uint16)


def gltf_document(primitives: int = 1, material: dict | None = None, extra: dict | None = None,
                  attributes: dict | None = None, flip: bool = False) -> dict:
    """A glTF 2.0 document with ``primitives`` quads side by side (the n-th at x = 2.5 n), all one
    material, its buffer embedded as a data URI. ``flip`` turns the quads to face -z (the winding)."""
    positions = QUAD_POSITIONS
    indices = QUAD_INDICES[[0, 2, 1, 3, 5, 4]] if flip else QUAD_INDICES
    blob = positions.tobytes() + QUAD_UVS.tobytes() + indices.tobytes()
    doc = {
        "asset": {"version": "2.0", "generator": "mre tests"},
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": positions.min(0).tolist(), "max": positions.max(0).tolist()},
                      {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                      {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        "materials": [dict({"name": "panel", "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.6, 0.9, 1]}},
                           **(material or {}))],
        "meshes": [{"primitives": [{"attributes": dict({"POSITION": 0, "TEXCOORD_0": 1}, **(attributes or {})),
                                    "indices": 2, "material": 0}]} for _ in range(primitives)],
        "nodes": [{"mesh": i, "translation": [2.5 * i, 0, 0]} for i in range(primitives)],
        "scenes": [{"nodes": list(range(primitives))}], "scene": 0,
    }
    for key, value in (extra or {}).items():
        doc[key] = value
    return doc


def write_gltf(folder: Path, doc: dict, name: str = "model.gltf") -> Path:
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def write_glb(folder: Path, doc: dict, name: str = "model.glb") -> Path:
    body = json.dumps(doc).encode()
    body += b" " * (-len(body) % 4)
    path = folder / name
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(body)) + struct.pack("<II", len(body), 0x4E4F534A)
                     + body)
    return path


def patch_for(model: str, camera_z: float = 4.0, extra: str = "") -> str:
    return f"""
mre: 1
settings: {{size: [64, 48]}}
nodes:
  cam: {{type: Camera, position: [1.25, 0, {camera_z}], target: [1.25, 0, 0], fov: 60}}
  scene:
    type: Scene
    objects:
      - {{file: {model}{extra}}}
  front: {{type: FillFront, shader: Constant_MRT}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
outputs: {{image: front.color, position: front.position, normal: front.normal}}
"""


def under_sun(patch: str, sun: str) -> str:
    """A patch_for patch drawn by PhongDirectional_MRT under a DirectionalLight of the pins ``sun``."""
    return patch.replace("front: {type: FillFront, shader: Constant_MRT}",
                         f"sun: {{type: DirectionalLight, {sun}}}\n"
                         "  front: {type: FillFront, shader: PhongDirectional_MRT}").replace(
        "  - cam.camera -> front.camera", "  - cam.camera -> front.camera\n  - sun.light -> front.light")


@pytest.mark.parametrize("writer", [write_gltf, write_glb])
def test_a_required_extension_stops_the_file_in_validate_and_render(tmp_path, mre, writer):
    doc = gltf_document(extra={"extensionsUsed": ["KHR_draco_mesh_compression"],
                               "extensionsRequired": ["KHR_draco_mesh_compression"]})
    model = writer(tmp_path, doc)
    (tmp_path / "p.yaml").write_text(patch_for(model.name))
    for command in (["validate", "p.yaml"], ["render", "p.yaml", "-o", "out.png"]):
        err = assert_one_line_error(mre(*command), model.name, "KHR_draco_mesh_compression")
        assert "does not read" in err and "Traceback" not in err
    assert not (tmp_path / "out.png").exists()


def _with_blob(doc: dict, extra: bytes) -> int:
    """Append bytes to the document's one buffer; returns their offset."""
    blob = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    offset = len(blob)
    blob += extra
    doc["buffers"][0] = {"byteLength": len(blob),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}
    return offset


def _coverage(session) -> np.ndarray:
    return session.render("position")[..., 3] == 1


def test_sparse_positions_draw_as_the_dense_ones(tmp_path, gpu):
    """Positions given only as a sparse substitution over zeros (no bufferView) draw the same
    quad as the plain file; a sparse move of one corner changes exactly what it should."""
    write_gltf(tmp_path, gltf_document(), "dense.gltf")
    doc = gltf_document()
    at = _with_blob(doc, np.arange(4, dtype=np.uint16).tobytes() + QUAD_POSITIONS.tobytes())
    doc["bufferViews"] += [{"buffer": 0, "byteOffset": at, "byteLength": 8},
                           {"buffer": 0, "byteOffset": at + 8, "byteLength": 48}]
    dense = doc["accessors"][0]
    doc["accessors"][0] = {k: v for k, v in dense.items() if k != "bufferView"}
    doc["accessors"][0]["sparse"] = {"count": 4, "indices": {"bufferView": 3, "componentType": 5123},
                                     "values": {"bufferView": 4}}
    write_gltf(tmp_path, doc, "sparse.gltf")
    shrunk = gltf_document()  # the dense quad with corner 2 moved to the centre by a sparse accessor
    at = _with_blob(shrunk, np.array([2, 0], np.uint16).tobytes() + np.zeros(3, np.float32).tobytes())
    shrunk["bufferViews"] += [{"buffer": 0, "byteOffset": at, "byteLength": 2},
                              {"buffer": 0, "byteOffset": at + 4, "byteLength": 12}]
    shrunk["accessors"][0]["sparse"] = {"count": 1, "indices": {"bufferView": 3, "componentType": 5123},
                                        "values": {"bufferView": 4}}
    write_gltf(tmp_path, shrunk, "moved.gltf")
    covered = {}
    for name in ("dense", "sparse", "moved"):
        with Session.from_text(patch_for(f"{name}.gltf", camera_z=3.0), base_dir=tmp_path) as session:
            covered[name] = _coverage(session)
    assert covered["dense"].sum() > 300 and np.array_equal(covered["dense"], covered["sparse"])
    # moving the corner (1, 1) to the centre leaves half the quad: triangles (0,1,2) and (0,2,3) each keep area 1 of 2
    assert covered["moved"].sum() == pytest.approx(covered["dense"].sum() * 0.5, rel=0.15)
    assert not (covered["moved"] & ~covered["dense"]).any()


def test_texture_coordinates_follow_texcoord_and_texture_transform(tmp_path, gpu):
    """A texture red on its left half and green on its right: KHR_texture_transform's offset of
    half a texture swaps the halves on the quad, and a texture reading TEXCOORD_1 (the uvs
    mirrored) swaps them too."""
    from PIL import Image
    halves = np.zeros((32, 64, 3), np.uint8)
    halves[:, :32] = (255, 0, 0)
    halves[:, 32:] = (0, 255, 0)
    Image.fromarray(halves).save(tmp_path / "halves.png")

    def textured(texture: dict, mirrored_uv1: bool = False) -> dict:
        doc = gltf_document(material={"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1],
                                                               "baseColorTexture": texture}},
                            extra={"textures": [{"source": 0}], "images": [{"uri": "halves.png"}]})
        if mirrored_uv1:
            at = _with_blob(doc, (QUAD_UVS * [-1, 1] + [1, 0]).astype(np.float32).tobytes())
            doc["bufferViews"].append({"buffer": 0, "byteOffset": at, "byteLength": 32})
            doc["accessors"].append({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"})
            doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = 3
        return doc

    cases = {"plain": textured({"index": 0}),
             "offset": textured({"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0]}}}),
             "uv1": textured({"index": 0, "texCoord": 1}, mirrored_uv1=True)}
    sides = {}
    for name, doc in cases.items():
        write_gltf(tmp_path, doc, f"{name}.gltf")
        with Session.from_text(patch_for(f"{name}.gltf", camera_z=3.0), base_dir=tmp_path) as session:
            out = session.render(["image", "position"])
        covered = np.argwhere(out["position"][..., 3] == 1)
        (top, left), (bottom, right) = covered.min(0), covered.max(0)
        row = (top + bottom) // 2
        quarter = (right - left) // 4
        sides[name] = (out["image"][row, left + quarter, :3], out["image"][row, right - quarter, :3])
    red, green = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    np.testing.assert_allclose(sides["plain"], [red, green], atol=0.02)
    for name in ("offset", "uv1"):
        np.testing.assert_allclose(sides[name], [green, red], atol=0.02, err_msg=name)


def test_missing_images_are_one_line_errors(tmp_path, mre):
    doc = gltf_document(material={"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
                        extra={"textures": [{"source": 0}], "images": [{"uri": "wood%20grain.png"}]})
    write_gltf(tmp_path, doc, "textured.gltf")
    (tmp_path / "t.yaml").write_text(patch_for("textured.gltf"))
    for command in (["validate", "t.yaml"], ["render", "t.yaml", "-o", "t.png"]):
        assert_one_line_error(mre(*command), "textured.gltf", "image 'wood%20grain.png'", "material 'panel'",
                              "not found")
    assert not (tmp_path / "t.png").exists()


def test_indices_past_the_vertices_are_a_one_line_error(tmp_path, mre):
    doc = gltf_document()
    blob = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    blob = blob[:80] + np.array([0, 1, 2, 0, 2, 999], np.uint16).tobytes()
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    write_gltf(tmp_path, doc, "broken.gltf")
    (tmp_path / "p.yaml").write_text(patch_for("broken.gltf"))
    err = assert_one_line_error(mre("render", "p.yaml", "-o", "out.png"), "broken.gltf")
    assert "NodeBug" not in err and "error in Scene" not in err, err


def test_ignored_features_are_one_note_per_file(tmp_path, mre):
    """Three primitives using the same ignored features give one line naming each feature once;
    what is drawn (emissive, wrap modes, vertex colours) is not named."""
    doc = gltf_document(primitives=3, material={"alphaMode": "BLEND", "alphaCutoff": 0.5,
                                                "emissiveFactor": [1, 0.5, 0],
                                                "extensions": {"KHR_materials_clearcoat": {}}},
                        attributes={"COLOR_0": 3},
                        extra={"extensionsUsed": ["KHR_materials_clearcoat"],
                               "samplers": [{"wrapS": 33071}]})
    at = _with_blob(doc, np.ones((4, 4), np.float32).tobytes())  # COLOR_0: four opaque whites
    doc["bufferViews"].append({"buffer": 0, "byteOffset": at, "byteLength": 64})
    doc["accessors"].append({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"})
    write_gltf(tmp_path, doc)
    (tmp_path / "p.yaml").write_text(patch_for("model.gltf"))
    res = mre("render", "p.yaml", "-o", "out.png")
    assert res.returncode == 0, res.stderr
    notes = [line for line in res.stderr.splitlines() if line.startswith("mre: note:")]
    assert len(notes) == 1, res.stderr
    for feature in ("alphaMode BLEND", "KHR_materials_clearcoat"):
        assert notes[0].count(feature) == 1, notes
    assert "emissive" not in notes[0] and "wrap" not in notes[0] and "COLOR_0" not in notes[0]  # drawn
    assert "model.gltf" in notes[0]
    assert mre("render", "p.yaml", "-o", "out.png", "-q").stderr == ""  # quiet: not even the note
    plain = write_gltf(tmp_path, gltf_document(), "plain.gltf")
    assert inspect_gltf(plain).ignored == [] and inspect_gltf(plain).errors == []


@pytest.mark.parametrize("double_sided", [True, False])
def test_double_sided_draws_the_back_of_that_primitive_only(tmp_path, gpu, double_sided):
    """Quads facing away from the camera: drawn, with normals towards the camera, when their
    material is double-sided; culled otherwise. A one-sided quad in another file beside it stays
    culled either way."""
    write_gltf(tmp_path, gltf_document(material={"doubleSided": double_sided}, flip=True), "away.gltf")
    write_gltf(tmp_path, gltf_document(flip=True), "one_sided.gltf")
    text = patch_for("away.gltf").replace("      - {file: away.gltf}",
                                          "      - {file: away.gltf}\n      - {file: one_sided.gltf, "
                                          "translate: [2.5, 0, 0]}")
    with Session.from_text(text, base_dir=tmp_path) as s:
        out = s.render(["position", "normal"])
    drawn = out["position"][..., 3] == 1
    left, right = drawn[:, :32], drawn[:, 32:]
    assert not right.any()  # the one-sided file's quad, seen from behind
    if double_sided:
        assert left.sum() > 200
        assert np.all(out["normal"][..., 2][drawn] > 0.99)  # lit from the side seen
    else:
        assert not left.any()


def test_a_file_from_another_exporter(tmp_path, mre):
    """A GLB written by trimesh's exporter (not by these tests): it renders, its texture is drawn
    through its metallic-roughness material, and nothing is noted as ignored."""
    import trimesh
    from PIL import Image
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    box = trimesh.creation.box(extents=(1, 1, 1))
    texture = Image.fromarray(np.full((8, 8, 3), (200, 40, 40), np.uint8))
    uv = np.random.default_rng(0).random((len(box.vertices), 2))
    box.visual = TextureVisuals(uv=uv, material=PBRMaterial(baseColorTexture=texture, metallicFactor=0.2,
                                                            roughnessFactor=0.7, doubleSided=True))
    box.export(tmp_path / "exported.glb")
    (tmp_path / "p.yaml").write_text(patch_for("exported.glb").replace("[1.25, 0, 4.0], target: [1.25, 0, 0]",
                                                                        "[2, 1.5, 2.5], target: [0, 0, 0]"))
    res = mre("render", "p.yaml", "-o", "out.png")
    assert res.returncode == 0, res.stderr
    assert "ignored" not in res.stderr, res.stderr
    centre = np.asarray(Image.open(tmp_path / "out.png"))[24, 32, :3].astype(int)
    assert centre[0] > 150 and centre[1] < 60 and centre[2] < 60, centre  # the red texture


def test_an_unlit_material_draws_its_base_colour_as_it_is(tmp_path, gpu):
    """KHR_materials_unlit: under a Phong front pass with a dim grazing light, the unlit quad's
    colour is its base colour factor exactly (as Constant_MRT draws it), the lit one's is not;
    the extension is drawn, so it is no note, and a file may require it."""
    lit = gltf_document()
    unlit = gltf_document(material={"extensions": {"KHR_materials_unlit": {}}},
                          extra={"extensionsUsed": ["KHR_materials_unlit"],
                                 "extensionsRequired": ["KHR_materials_unlit"]})
    colours = {}
    for name, doc in (("lit", lit), ("unlit", unlit)):
        write_gltf(tmp_path, doc, f"{name}.gltf")
        text = under_sun(patch_for(f"{name}.gltf", camera_z=3.0), "direction: [1, 0, -0.2], intensity: 0.3")
        with Session.from_text(text, base_dir=tmp_path) as session:
            out = session.render(["image", "position"])
        colours[name] = out["image"][out["position"][..., 3] == 1][:, :3]
        assert len(colours[name]) > 200
    np.testing.assert_allclose(colours["unlit"], np.broadcast_to([0.2, 0.6, 0.9], colours["unlit"].shape), atol=2e-3)
    assert np.abs(colours["lit"] - [0.2, 0.6, 0.9]).max() > 0.1
    assert inspect_gltf(tmp_path / "unlit.gltf").ignored == [] and inspect_gltf(tmp_path / "unlit.gltf").errors == []


# four vertex colours of the quad (red, green, blue, white with a falling alpha), as floats and
# as the normalised unsigned bytes exporters often write
QUAD_COLORS = np.array([[1, 0, 0, 1], [0, 1, 0, 0.75], [0, 0, 1, 0.5], [1, 1, 1, 0.25]], np.float64)


def _with_vertex_colors(doc: dict, stored: str) -> dict:
    """The document's quads with COLOR_0: ``float3`` (alpha 1), ``float4`` or ``ubyte4`` (normalised)."""
    if stored == "ubyte4":
        data, ctype, kind = np.round(QUAD_COLORS * 255).astype(np.uint8).tobytes(), 5121, "VEC4"
    elif stored == "float4":
        data, ctype, kind = QUAD_COLORS.astype(np.float32).tobytes(), 5126, "VEC4"
    else:
        data, ctype, kind = QUAD_COLORS[:, :3].astype(np.float32).tobytes(), 5126, "VEC3"
    at = _with_blob(doc, data)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": at, "byteLength": len(data)})
    doc["accessors"].append(dict({"bufferView": len(doc["bufferViews"]) - 1, "componentType": ctype, "count": 4,
                                  "type": kind}, **({"normalized": True} if ctype != 5126 else {})))
    for mesh in doc["meshes"]:
        mesh["primitives"][0]["attributes"]["COLOR_0"] = len(doc["accessors"]) - 1
    return doc


def _interpolated(position: np.ndarray, colors: np.ndarray, camera_x: float = 1.25) -> np.ndarray:
    """Per-vertex ``colors`` of the quad at the origin interpolated at each pixel's world point, in
    the triangle it lies in (float64, from the view-space position the front pass wrote; the
    camera looks down -z from x = camera_x, y = 0)."""
    corners = QUAD_POSITIONS[:, :2].astype(np.float64)
    x, y = position[..., 0].astype(np.float64) + camera_x, position[..., 1].astype(np.float64)
    lower = y <= x  # the triangle (0, 1, 2) of the quad's two, (0, 2, 3) above the diagonal
    out = np.zeros(position.shape[:2] + (colors.shape[1],))
    for tri, mask in (((0, 1, 2), lower), ((0, 2, 3), ~lower)):
        a, b, c = corners[list(tri)]
        det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
        wb = ((x - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (y - a[1])) / det
        wc = ((b[0] - a[0]) * (y - a[1]) - (x - a[0]) * (b[1] - a[1])) / det
        mixed = (1.0 - wb - wc)[..., None] * colors[tri[0]] + wb[..., None] * colors[tri[1]] \
            + wc[..., None] * colors[tri[2]]
        out[mask] = mixed[mask]
    return out


def _expected_vertex_colors(position: np.ndarray, stored: str) -> np.ndarray:
    """glTF's base colour at each pixel of the quad: the factor times COLOR_0 as stored, interpolated."""
    colors = QUAD_COLORS.copy()
    if stored == "ubyte4":
        colors = np.round(colors * 255) / 255
    elif stored == "float3":
        colors[:, 3] = 1.0
    return _interpolated(position, colors) * np.array([0.2, 0.6, 0.9, 1.0])


@pytest.mark.parametrize("stored", ["float3", "float4", "ubyte4"])
def test_vertex_colours_multiply_the_base_colour_as_interpolated(tmp_path, gpu, stored):
    """COLOR_0 (vec3 floats, vec4 floats, normalised bytes): every covered pixel of a Constant
    quad is the base colour factor times the vertex colours interpolated at its point (a float64
    reference from the position buffer, within half-float storage), and no note is given."""
    write_gltf(tmp_path, _with_vertex_colors(gltf_document(), stored))
    with Session.from_text(patch_for("model.gltf", camera_z=3.0), base_dir=tmp_path) as session:
        out = session.render(["image", "position"])
    covered = out["position"][..., 3] == 1
    assert covered.sum() > 500
    want = _expected_vertex_colors(out["position"], stored)
    got = out["image"][covered][:, :3].astype(np.float64)
    np.testing.assert_allclose(got, want[covered][:, :3], atol=2e-3, rtol=2 ** -10)
    assert got[:, 0].max() - got[:, 0].min() > 0.15 and got[:, 2].max() - got[:, 2].min() > 0.5  # it varies
    assert inspect_gltf(tmp_path / "model.gltf").ignored == []


def test_vertex_colour_alpha_cuts_out_with_the_mask(tmp_path, gpu):
    """alphaMode MASK reads the base colour's alpha, COLOR_0's included: with a cutoff of 0.6 the
    quad is cut where the interpolated alpha (1, 0.75, 0.5, 0.25 at the corners) is below it."""
    write_gltf(tmp_path, _with_vertex_colors(gltf_document(material={"alphaMode": "MASK", "alphaCutoff": 0.6}),
                                             "float4"))
    with Session.from_text(patch_for("model.gltf", camera_z=3.0), base_dir=tmp_path) as session:
        position = session.render("position")
    covered = position[..., 3] == 1
    alpha = _expected_vertex_colors(position, "float4")[..., 3]
    # away from the cut (where half-float positions decide the side), coverage is the alpha test
    clear = covered & (np.abs(alpha - 0.6) > 0.02)
    assert clear.sum() > 200 and np.all(alpha[clear] >= 0.6)
    assert covered.sum() < 0.8 * (_coverage_without_mask(tmp_path)).sum()


def _coverage_without_mask(tmp_path) -> np.ndarray:
    write_gltf(tmp_path, _with_vertex_colors(gltf_document(), "float4"), "opaque.gltf")
    with Session.from_text(patch_for("opaque.gltf", camera_z=3.0), base_dir=tmp_path) as session:
        return _coverage(session)


def test_vertex_coloured_objects_are_drawn_one_by_one_beside_batches(tmp_path, gpu, mre):
    """A scene of plain boxes and one vertex-coloured file: the boxes stay batched, the file is
    drawn on its own with its colours (the same pixels as alone); the compute raster, which does
    not read COLOR_0, is a one-line error, and auto draws with the hardware."""
    write_gltf(tmp_path, _with_vertex_colors(gltf_document(), "float4"))
    boxes = "\n".join(f"      - {{primitive: box, size: [0.2, 0.2, 0.2], translate: [{x}, 1.6, -1]}}"
                      for x in (-1.0, 0.0, 1.0, 2.0, 3.0))
    alone = patch_for("model.gltf", camera_z=3.0)
    mixed = alone.replace("      - {file: model.gltf}", f"      - {{file: model.gltf}}\n{boxes}")
    with Session.from_text(alone, base_dir=tmp_path) as session:
        single = session.render(["image", "position"])
    with Session.from_text(mixed, base_dir=tmp_path) as session:
        both = session.render(["image", "position"])
        draws = session.stats.notes["front"]["draws"]
    quad = single["position"][..., 3] == 1
    assert quad.sum() > 500
    np.testing.assert_array_equal(both["image"][quad], single["image"][quad])
    if draws != "per object":  # where the device batches (indirect multi-draws)
        assert draws == "batched, 1 object(s) one by one", draws
    forced = mixed.replace("front: {type: FillFront, shader: Constant_MRT}",
                           "front: {type: FillFront, shader: Constant_MRT, raster: compute}")
    (tmp_path / "p.yaml").write_text(forced)
    if gpu.version_code >= 430:
        assert_one_line_error(mre("render", "p.yaml", "-o", "x.png"), "vertex colours", "raster")


def test_a_ply_with_vertex_colours_is_drawn_with_them(tmp_path, gpu):
    """A PLY quad with 8-bit sRGB vertex colours (trimesh's exporter writes them, as scanners
    do): drawn under Constant_MRT each pixel is the colours decoded to linear and interpolated
    (read as linear, the mid values would be off by up to 0.29)."""
    import trimesh

    from mre_graph.imageio import srgb_to_linear
    stored = np.array([[255, 128, 0, 255], [0, 255, 64, 255], [64, 0, 255, 255], [128, 128, 128, 255]], np.uint8)
    quad = trimesh.Trimesh(QUAD_POSITIONS, QUAD_INDICES.reshape(-1, 3), vertex_colors=stored, process=False)
    (tmp_path / "quad.ply").write_bytes(trimesh.exchange.ply.export_ply(quad, vertex_normal=True))
    text = patch_for("quad.ply", camera_z=3.0).replace("- {file: quad.ply}", "- {file: quad.ply, color: [1, 1, 1, 1]}")
    with Session.from_text(text, base_dir=tmp_path) as session:
        out = session.render(["image", "position"])
    covered = out["position"][..., 3] == 1
    assert covered.sum() > 500
    expect = _interpolated(out["position"], srgb_to_linear(stored[:, :3] / 255.0))
    np.testing.assert_allclose(out["image"][covered][:, :3], expect[covered], atol=2e-3, rtol=2 ** -10)


def _normal_mapped(tmp_path, texel, scale: float = 1.0, tangent=None, name: str = "mapped.gltf") -> Path:
    """The quad with a normal map of one tangent-space normal ``texel`` (x, y, z in -1..1, stored as
    8-bit), its ``scale``; ``tangent`` (x, y, z, w) as the file's TANGENT of every vertex (with NORMAL
    +z), else neither."""
    from PIL import Image
    stored = np.round((np.asarray(texel) * 0.5 + 0.5) * 255).astype(np.uint8)
    Image.fromarray(np.broadcast_to(stored, (4, 4, 3)).copy()).save(tmp_path / "normal.png")
    doc = gltf_document(material={"normalTexture": {"index": 0, "scale": scale}},
                        extra={"textures": [{"source": 0}], "images": [{"uri": "normal.png"}]})
    if tangent is not None:  # with normals: a file's tangents go with its normals (the spec ignores them without)
        for attribute, value, kind in (("NORMAL", (0, 0, 1), "VEC3"), ("TANGENT", tangent, "VEC4")):
            data = np.tile(np.asarray(value, np.float32), (4, 1)).tobytes()
            at = _with_blob(doc, data)
            doc["bufferViews"].append({"buffer": 0, "byteOffset": at, "byteLength": len(data)})
            doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1, "componentType": 5126, "count": 4,
                                     "type": kind})
            doc["meshes"][0]["primitives"][0]["attributes"][attribute] = len(doc["accessors"]) - 1
    return write_gltf(tmp_path, doc, name)


@pytest.mark.parametrize("tangent, scale", [(None, 1.0), ((1, 0, 0, 1), 1.0), ((1, 0, 0, -1), 1.0), (None, 0.5)])
def test_a_normal_map_turns_the_normal_in_its_tangent_frame(tmp_path, gpu, tangent, scale):
    """A quad facing +z, u along +x and the image's up along +y, with a normal map of one texel
    (0.3, 0.5, 0.8): the normal buffer (view space: this camera only translates) holds
    normalize(T x s + B y s + N z), the frame built from the uvs or read from TANGENT, whose w
    turns B over; ``scale`` s scales x and y. Without the map the normal is +z."""
    texel = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    model = _normal_mapped(tmp_path, texel, scale, tangent)
    with Session.from_text(patch_for(model.name, camera_z=3.0), base_dir=tmp_path) as session:
        out = session.render(["normal", "position"])
    covered = out["position"][..., 3] == 1
    assert covered.sum() > 500
    decoded = np.round((texel * 0.5 + 0.5) * 255) / 255 * 2 - 1  # what the 8-bit map holds
    w = -1.0 if tangent is not None and tangent[3] < 0 else 1.0
    want = np.array([decoded[0] * scale, w * decoded[1] * scale, decoded[2]])
    want /= np.linalg.norm(want)
    np.testing.assert_allclose(out["normal"][covered][:, :3], np.broadcast_to(want, (covered.sum(), 3)), atol=3e-3)
    assert inspect_gltf(model).ignored == []
    write_gltf(tmp_path, gltf_document(), "plain.gltf")
    with Session.from_text(patch_for("plain.gltf", camera_z=3.0), base_dir=tmp_path) as session:
        plain = session.render(["normal", "position"])
    flat = plain["normal"][plain["position"][..., 3] == 1][:, :3]
    np.testing.assert_allclose(flat, np.broadcast_to([0.0, 0.0, 1.0], flat.shape), atol=1e-3)


def test_normal_maps_light_the_surface_and_leave_the_batches_and_the_compute_raster_as_said(tmp_path, gpu, mre):
    """Under a directional light from +x the map's normal tilted towards +x lights the quad more
    than the flat one; normal-mapped objects are drawn one by one beside batched boxes; the compute
    raster refuses them in one line."""
    tilted = np.array([0.5, 0.0, 0.8]) / np.linalg.norm([0.5, 0.0, 0.8])
    _normal_mapped(tmp_path, tilted)
    write_gltf(tmp_path, gltf_document(), "plain.gltf")
    boxes = "\n".join(f"      - {{primitive: box, size: [0.2, 0.2, 0.2], translate: [{x}, 1.6, -1]}}"
                      for x in (-1.0, 0.0, 1.0))
    lit = {}
    for name in ("mapped", "plain"):
        text = under_sun(patch_for(f"{name}.gltf", camera_z=3.0).replace(
            f"      - {{file: {name}.gltf}}", f"      - {{file: {name}.gltf}}\n{boxes}"),
            "direction: [-1, 0, -1], intensity: 1, ambient: [0, 0, 0]")
        with Session.from_text(text, base_dir=tmp_path) as session:
            out = session.render(["image", "position"])
            notes = session.stats.notes["front"]
        quad = (out["position"][..., 3] == 1) & (out["position"][..., 2] > -3.5)  # the quad, not the boxes
        lit[name] = float(out["image"][quad][:, :3].mean())
        if name == "mapped":  # the hardware draws it (the plain scene may take the compute raster: no draws)
            assert notes["raster"] == "hardware", notes
            if notes["draws"] != "per object":
                assert notes["draws"] == "batched, 1 object(s) one by one", notes
        (tmp_path / f"{name}.yaml").write_text(text.replace("shader: PhongDirectional_MRT",
                                                            "shader: PhongDirectional_MRT, raster: compute"))
    assert lit["mapped"] > 1.1 * lit["plain"], lit
    if gpu.version_code >= 430:
        assert_one_line_error(mre("render", "mapped.yaml", "-o", "x.png"), "normal maps", "raster")


def _broken(doc: dict, case: str, folder: Path) -> None:
    """Damage the quad document the way ``case`` says (each a file `mre render` cannot draw)."""
    if case == "undecodable image":
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        doc["textures"], doc["images"] = [{"source": 0}], [{"uri": "grain.png"}]
        (folder / "grain.png").write_bytes(b"these bytes are no image at all")
    elif case == "missing buffer":
        doc["buffers"][0]["uri"] = "gone.bin"
    elif case == "accessor past its buffer":
        doc["accessors"][0]["count"] = 400
    elif case == "index past the vertices":
        at = _with_blob(doc, np.array([0, 1, 2, 0, 2, 7], np.uint16).tobytes())
        doc["bufferViews"][2]["byteOffset"] = at


@pytest.mark.parametrize("case, needle", [
    ("undecodable image", "not an image format"),
    ("missing buffer", "gone.bin"),
    ("accessor past its buffer", "accessor 0"),
    ("index past the vertices", "index 7 is past its 4 vertices"),
])
def test_validate_refuses_what_render_refuses_with_the_same_line(tmp_path, mre, case, needle):
    """`mre validate` reads a mesh file as the render does, so what stops the render stops
    validate first: one line, exit 1, the same message, no Python object in it."""
    doc = gltf_document()
    _broken(doc, case, tmp_path)
    write_gltf(tmp_path, doc)
    (tmp_path / "p.yaml").write_text(patch_for("model.gltf"))
    validated = assert_one_line_error(mre("validate", "p.yaml"), "p.yaml:", "model.gltf", needle)
    rendered = assert_one_line_error(mre("render", "p.yaml", "-o", "out.png"), "model.gltf", needle)
    assert validated.split("model.gltf: ", 1)[1] == rendered.split("model.gltf: ", 1)[1]
    assert " at 0x" not in validated and not (tmp_path / "out.png").exists()


def test_validate_of_a_good_mesh_file_fills_the_cache_the_render_reads(tmp_path, mre, monkeypatch):
    """The file validate read is not read again by the render after it: the mesh cache hit."""
    monkeypatch.setenv("MRE_CACHE_DIR", str(tmp_path / "cache"))
    write_gltf(tmp_path, gltf_document())
    (tmp_path / "p.yaml").write_text(patch_for("model.gltf"))
    assert mre("validate", "p.yaml").returncode == 0
    entries = sorted((tmp_path / "cache").rglob("*.npz"))
    assert len(entries) == 1
    stored = entries[0].stat().st_ino  # an entry is written to a temporary file and renamed in
    assert mre("render", "p.yaml", "-o", "out.png").returncode == 0
    assert sorted((tmp_path / "cache").rglob("*.npz")) == entries and entries[0].stat().st_ino == stored


def test_points_and_lines_primitives_are_named_in_the_note(tmp_path, mre):
    """Points and lines beside a triangle primitive: the triangles are drawn, the rest named."""
    doc = gltf_document()
    quad = doc["meshes"][0]["primitives"][0]
    doc["meshes"][0]["primitives"] += [dict(quad, mode=0), dict(quad, mode=1)]
    write_gltf(tmp_path, doc)
    (tmp_path / "p.yaml").write_text(patch_for("model.gltf"))
    res = mre("render", "p.yaml", "-o", "out.png")
    assert res.returncode == 0, res.stderr
    notes = [line for line in res.stderr.splitlines() if line.startswith("mre: note:")]
    assert len(notes) == 1 and "points and lines primitives (not drawn)" in notes[0], res.stderr


@pytest.mark.parametrize("shader", ["Constant_MRT", "PBRDirectional_MRT"])
def test_a_primitive_without_a_material_has_the_specs_default_material(tmp_path, gpu, shader):
    """The specification's default material is an empty material: base colour white, metallic 1,
    roughness 1. A primitive naming no material draws exactly as one naming ``{}``, and unlit its
    colour is that white (not the engine's 0.8 grey for objects without a colour)."""
    bare, empty = gltf_document(), gltf_document()
    del bare["meshes"][0]["primitives"][0]["material"], bare["materials"]
    empty["materials"] = [{}]
    write_gltf(tmp_path, bare, "bare.gltf")
    write_gltf(tmp_path, empty, "empty.gltf")
    images = []
    for name in ("bare", "empty"):
        text = patch_for(f"{name}.gltf", camera_z=3.0)
        if shader != "Constant_MRT":
            text = under_sun(text, "direction: [0.3, -0.2, -1], intensity: 1").replace("PhongDirectional_MRT", shader)
        with Session.from_text(text, base_dir=tmp_path) as session:
            out = session.render(["image", "position"])
            images.append(np.asarray(out["image"], np.float64))
    covered = np.asarray(out["position"])[..., 3] == 1
    assert covered.sum() > 500
    np.testing.assert_array_equal(images[0], images[1])
    if shader == "Constant_MRT":
        np.testing.assert_array_equal(images[0][covered][:, :3], 1.0)


def test_a_glb_whose_json_is_padded_with_zeros_is_read(tmp_path, mre):
    """The spec pads a GLB's JSON chunk with spaces; some writers use zero bytes: read alike
    (by validate's checks and by the reader)."""
    path = write_glb(tmp_path, gltf_document())
    data = bytearray(path.read_bytes())
    length = struct.unpack_from("<I", data, 12)[0]
    body = bytes(data[20:20 + length]).rstrip(b" ") + b"\0" * 8
    body += b"\0" * (-len(body) % 4)
    data = struct.pack("<III", 0x46546C67, 2, 20 + len(body)) + struct.pack("<II", len(body), 0x4E4F534A) + body
    path.write_bytes(data)
    (tmp_path / "p.yaml").write_text(patch_for("model.glb"))
    assert mre("validate", "p.yaml").returncode == 0
    assert mre("render", "p.yaml", "-o", "out.png").returncode == 0
