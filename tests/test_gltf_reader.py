"""The glTF 2.0 reader (mre_graph.render.gltf) against the Khronos specification: small files of
the tests' own, one feature each, checked with references computed here independently of the
reader (float64), and files written by other exporters checked against trimesh."""
from __future__ import annotations

import base64
import io
import json
import math
import os
import site
import struct
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mre_graph.render.geometry import MeshFileError
from mre_graph.render.gltf import CLAMP_TO_EDGE, MIRRORED_REPEAT, REPEAT, _Reader, read_gltf

DTYPE_OF = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
TYPE_OF = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}
# a unit quad in the xy plane facing +z (counter-clockwise seen from +z)
QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float64)
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])


class Gltf:
    """A glTF document under construction: one binary buffer, views and accessors appended to it."""

    def __init__(self):
        self.blob = bytearray()
        self.doc: dict = {"asset": {"version": "2.0", "generator": "mre tests"}, "buffers": [{"byteLength": 0}],
                          "bufferViews": [], "accessors": [], "meshes": [], "nodes": []}

    def view(self, data: bytes, stride: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            view["byteStride"] = stride
        self.blob += data
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, values, ctype: int = 5126, normalized: bool = False, **fields) -> int:
        values = np.asarray(values)
        values = values.reshape(len(values), -1)
        acc = {"bufferView": self.view(values.astype(DTYPE_OF[ctype]).tobytes()), "componentType": ctype,
               "count": len(values), "type": TYPE_OF[values.shape[1]]}
        if normalized:
            acc["normalized"] = True
        return self.add("accessors", dict(acc, **fields))

    def add(self, key: str, item: dict) -> int:
        self.doc.setdefault(key, []).append(item)
        return len(self.doc[key]) - 1

    def quad(self, faces=QUAD_FACES, **attributes) -> dict:
        """A primitive of the unit quad (indices given as uint16) with extra attribute accessors."""
        return {"attributes": dict(POSITION=self.accessor(QUAD), **attributes),
                "indices": self.accessor(np.ravel(faces), 5123)}

    def mesh_node(self, *primitives: dict, **node) -> int:
        mesh = self.add("meshes", {"primitives": list(primitives)})
        return self.add("nodes", dict(mesh=mesh, **node))

    def write(self, folder: Path, name: str = "model.gltf", form: str = "bin") -> Path:
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"][0]["byteLength"] = len(self.blob)
        path = folder / name
        if form == "glb":
            body = json.dumps(doc).encode() + b" " * (-len(json.dumps(doc).encode()) % 4)
            blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
            chunks = struct.pack("<II", len(body), 0x4E4F534A) + body + struct.pack("<II", len(blob), 0x004E4942) + blob
            path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks)
            return path
        if form == "data":
            doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()
        else:
            (folder / "model data.bin").write_bytes(bytes(self.blob))
            doc["buffers"][0]["uri"] = "model%20data.bin"
        path.write_text(json.dumps(doc))
        return path


def quad_file(tmp_path: Path, form: str = "bin", **node) -> tuple[Gltf, Path]:
    g = Gltf()
    g.mesh_node(g.quad(), **node)
    return g, g.write(tmp_path, form=form)


def only(path: Path):
    prims = read_gltf(path).primitives
    assert len(prims) == 1
    return prims[0]


def face_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (positions[faces[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def rodrigues(axis, angle: float) -> np.ndarray:
    """A rotation matrix from axis and angle (independent of any quaternion formula)."""
    k = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


def quaternion(axis, angle: float) -> list[float]:
    k = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    return [*(k * math.sin(angle / 2)), math.cos(angle / 2)]


def trs(t, axis, angle, s) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rodrigues(axis, angle) @ np.diag(s)
    m[:3, 3] = t
    return m


def assert_error(path: Path, *needles: str) -> str:
    """The file raises MeshFileError: one line, starting with the file's name, not its folder."""
    with pytest.raises(MeshFileError) as info:
        read_gltf(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path.name}: "), message
    assert str(path.parent) not in message, message
    for needle in needles:
        assert needle in message, (needle, message)
    return message


# -- containers -------------------------------------------------------------------------------

def test_external_bin_with_a_percent_encoded_uri_and_a_data_uri_read_alike(tmp_path):
    _, external = quad_file(tmp_path)
    (tmp_path / "d").mkdir()
    _, embedded = quad_file(tmp_path / "d", form="data")
    for path in (external, embedded):
        prim = only(path)
        np.testing.assert_array_equal(prim.positions, QUAD)
        np.testing.assert_array_equal(prim.faces, QUAD_FACES)
        assert prim.positions.dtype == np.float64 and prim.faces.dtype == np.int64
        assert prim.name == "model.gltf:0:0" and prim.normals is None and prim.uvs == []


def test_glb_with_its_bin_chunk_reads_as_the_gltf_form(tmp_path):
    g = Gltf()
    png = io.BytesIO()
    Image.fromarray(np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)).save(png, "PNG")
    image = g.add("images", {"bufferView": g.view(png.getvalue()), "mimeType": "image/png"})
    g.add("textures", {"source": image})
    g.add("materials", {"name": "m", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}})
    g.mesh_node(dict(g.quad(NORMAL=g.accessor(np.tile([0, 0, 1], (4, 1))), TEXCOORD_0=g.accessor(QUAD[:, :2])),
                     material=0), translation=[1, 2, 3])
    text, binary = read_gltf(g.write(tmp_path)), read_gltf(g.write(tmp_path, "model.glb", "glb"))
    a, b = text.primitives[0], binary.primitives[0]
    for field in ("positions", "normals", "faces"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    np.testing.assert_array_equal(a.uvs[0], b.uvs[0])
    np.testing.assert_array_equal(a.material.base_color_texture.image, b.material.base_color_texture.image)
    assert b.material.base_color_texture.image[0, 1].tolist() == [0, 255, 0, 255]  # top row first
    assert b.name == "model.glb:0:0" and text.notes == binary.notes == []


def glb_bytes(tmp_path) -> bytes:
    g = Gltf()
    g.mesh_node(g.quad())
    return g.write(tmp_path, "ok.glb", "glb").read_bytes()


@pytest.mark.parametrize("damage, needle", [
    (lambda b: b"gLTF" + b[4:], "magic"),
    (lambda b: b[:4] + struct.pack("<I", 1) + b[8:], "version 1"),
    (lambda b: b[:8] + struct.pack("<I", len(b) + 4) + b[12:], "header says"),
    (lambda b: b[:-4], "header says"),
    (lambda b: b[:12] + struct.pack("<I", 10_000) + b[16:], "past the end"),
    (lambda b: b[:16] + struct.pack("<I", 0x004E4942) + b[20:], "JSON chunk first"),
])
def test_glb_header_and_chunk_lengths_are_validated(tmp_path, damage, needle):
    path = tmp_path / "bad.glb"
    path.write_bytes(damage(glb_bytes(tmp_path)))
    assert_error(path, needle)


# -- accessors --------------------------------------------------------------------------------

def test_interleaved_strided_attributes_with_view_and_accessor_offsets(tmp_path):
    g = Gltf()
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    uvs = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float64)
    records = np.zeros(4, [("p", "<f4", 3), ("n", "<f4", 3), ("uv", "<f4", 2), ("pad", "<f4", 2)])  # 40 bytes
    records["p"], records["n"], records["uv"] = QUAD, normals, uvs
    g.view(b"junk" * 5)  # the interleaved view starts at a byteOffset into the buffer
    view = g.view(records.tobytes(), stride=40)
    acc = [g.add("accessors", {"bufferView": view, "byteOffset": off, "componentType": 5126, "count": 4,
                               "type": kind}) for off, kind in ((0, "VEC3"), (12, "VEC3"), (24, "VEC2"))]
    g.mesh_node({"attributes": {"POSITION": acc[0], "NORMAL": acc[1], "TEXCOORD_0": acc[2]}})
    prim = only(g.write(tmp_path))
    assert g.doc["bufferViews"][view]["byteOffset"] == 20
    np.testing.assert_array_equal(prim.positions, QUAD)
    np.testing.assert_array_equal(prim.normals, normals)
    np.testing.assert_array_equal(prim.uvs[0], uvs)


def test_no_indices_means_sequential_vertices(tmp_path):
    g = Gltf()
    g.mesh_node({"attributes": {"POSITION": g.accessor(np.r_[QUAD[:3], QUAD[[0, 2, 3]]])}})
    assert only(g.write(tmp_path)).faces.tolist() == [[0, 1, 2], [3, 4, 5]]


COMPONENTS = {5120: [-128, -127, -1, 0, 1, 127, 5, -5], 5121: [0, 1, 128, 255, 7, 9, 0, 2],
              5122: [-32768, -32767, -1, 0, 1, 32767, 100, -100], 5123: [0, 1, 32768, 65535, 3, 4, 5, 6],
              5125: [0, 1, 2 ** 31, 2 ** 32 - 1, 3, 4, 5, 6], 5126: [-1.5, 0.25, 3.0, 1e-3, 0, 1, 2, 3]}


@pytest.mark.parametrize("ctype", sorted(COMPONENTS))
@pytest.mark.parametrize("normalized", [False, True])
def test_every_component_type_with_and_without_normalized(tmp_path, ctype, normalized):
    g = Gltf()
    stored = np.array(COMPONENTS[ctype], DTYPE_OF[ctype]).reshape(4, 2)
    g.mesh_node(g.quad(TEXCOORD_0=g.accessor(stored, ctype, normalized)))
    path = g.write(tmp_path)
    if normalized and ctype in (5125, 5126):  # the spec forbids normalized for these
        assert_error(path, "normalized", str(ctype))
        return
    expected = stored.astype(np.float64)
    if normalized:
        biggest = {5120: 127, 5121: 255, 5122: 32767, 5123: 65535}[ctype]
        expected = np.maximum(expected / biggest, -1.0)  # signed: max(c / (2^(b-1) - 1), -1)
    uv = only(path).uvs[0]
    assert uv.dtype == np.float64
    np.testing.assert_array_equal(uv, expected)


def test_matrix_accessors_keep_their_column_padding(tmp_path):
    g = Gltf()
    mat2 = bytes([1, 2, 0, 0, 3, 4, 0, 0])  # MAT2 of bytes: each column padded to 4 bytes
    mat3 = np.array([1, 2, 3, 0, 4, 5, 6, 0, 7, 8, 9, 0], np.int16).tobytes()  # MAT3 of shorts: 8-byte columns
    mat4 = np.arange(16, dtype=np.float32).tobytes()
    for data, ctype, kind in ((mat2, 5121, "MAT2"), (mat3, 5122, "MAT3"), (mat4, 5126, "MAT4")):
        g.add("accessors", {"bufferView": g.view(data), "componentType": ctype, "count": 1, "type": kind})
    reader = _Reader(g.write(tmp_path))  # no primitive reads matrices: the accessor reader directly
    assert reader.accessor(0).tolist() == [[1, 2, 3, 4]]
    assert reader.accessor(1).tolist() == [[1, 2, 3, 4, 5, 6, 7, 8, 9]]
    assert reader.accessor(2).tolist() == [list(range(16))]


def test_sparse_values_replace_the_base_accessor(tmp_path):
    g = Gltf()
    prim = g.quad()
    sparse = {"count": 2, "indices": {"bufferView": g.view(np.array([1, 3], np.uint8).tobytes()),
                                      "componentType": 5121},
              "values": {"bufferView": g.view(np.array([[2, 0, 0], [0, 2, 5]], np.float32).tobytes())}}
    g.doc["accessors"][prim["attributes"]["POSITION"]]["sparse"] = sparse
    g.mesh_node(prim)
    expected = QUAD.copy()
    expected[[1, 3]] = [[2, 0, 0], [0, 2, 5]]
    np.testing.assert_array_equal(only(g.write(tmp_path)).positions, expected)


def test_an_accessor_without_buffer_view_is_zeros_with_sparse_on_top(tmp_path):
    g = Gltf()
    values = g.view(np.array([[0.5, 0.25]], np.float32).tobytes())
    uv = g.add("accessors", {"componentType": 5126, "count": 4, "type": "VEC2", "sparse": {
        "count": 1, "indices": {"bufferView": g.view(np.array([2], np.uint32).tobytes()), "componentType": 5125},
        "values": {"bufferView": values}}})
    colour = g.add("accessors", {"componentType": 5121, "normalized": True, "count": 4, "type": "VEC3"})
    g.mesh_node(g.quad(TEXCOORD_0=uv, COLOR_0=colour))
    prim = only(g.write(tmp_path))
    np.testing.assert_array_equal(prim.uvs[0], [[0, 0], [0, 0], [0.5, 0.25], [0, 0]])
    np.testing.assert_array_equal(prim.colors, np.tile([0, 0, 0, 1.0], (4, 1)))


def test_a_sparse_index_past_the_accessor_is_an_error(tmp_path):
    g = Gltf()
    prim = g.quad()
    g.doc["accessors"][prim["attributes"]["POSITION"]]["sparse"] = {
        "count": 1, "indices": {"bufferView": g.view(bytes([9])), "componentType": 5121},
        "values": {"bufferView": g.view(np.zeros(3, np.float32).tobytes())}}
    g.mesh_node(prim)
    assert_error(g.write(tmp_path), "sparse", "index 9")


def test_an_accessor_reading_past_its_buffer_is_an_error(tmp_path):
    g, _ = quad_file(tmp_path)
    g.doc["accessors"][0]["count"] = 5
    assert_error(g.write(tmp_path, "long.gltf"), "accessor 0", "bufferView of 48 bytes")
    g.doc["accessors"][0]["count"] = 4
    g.doc["bufferViews"][0]["byteLength"] = 4096
    assert_error(g.write(tmp_path, "view.gltf"), "bufferView 0", "past its buffer")


# -- primitives -------------------------------------------------------------------------------

def test_triangle_strips_alternate_their_winding_as_the_spec_says(tmp_path):
    g = Gltf()
    zigzag = np.array([[0, 1, 0], [0, 0, 0], [1, 1, 0], [1, 0, 0], [2, 1, 0], [2, 0, 0]], np.float64)
    g.mesh_node({"attributes": {"POSITION": g.accessor(zigzag)}, "mode": 5})
    prim = only(g.write(tmp_path))
    assert prim.faces.tolist() == [[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]]  # p_i = {v_i, v_i+(1+i%2), v_i+(2-i%2)}
    np.testing.assert_allclose(face_normals(prim.positions, prim.faces), np.tile([0, 0, 1.0], (4, 1)))


def test_triangle_fans_turn_around_the_first_vertex(tmp_path):
    g = Gltf()
    angles = np.radians([0, 40, 80, 120, 160])
    rim = np.c_[np.cos(angles), np.sin(angles), np.zeros(5)]
    g.mesh_node({"attributes": {"POSITION": g.accessor(np.r_[[[0, 0, 0]], rim])},
                 "indices": g.accessor(np.array([0, 1, 2, 3, 4, 5]), 5121), "mode": 6})
    prim = only(g.write(tmp_path))
    assert prim.faces.tolist() == [[1, 2, 0], [2, 3, 0], [3, 4, 0], [4, 5, 0]]  # p_i = {v_i+1, v_i+2, v_0}
    np.testing.assert_allclose(face_normals(prim.positions, prim.faces), np.tile([0, 0, 1.0], (4, 1)))


def test_points_and_lines_are_skipped_and_noted(tmp_path):
    g = Gltf()
    position = g.accessor(QUAD)
    g.mesh_node({"attributes": {"POSITION": position}, "mode": 0}, {"attributes": {"POSITION": position}, "mode": 3},
                {"attributes": {"POSITION": position}, "indices": g.accessor(np.array([0, 1, 2]), 5121)})
    result = read_gltf(g.write(tmp_path))
    assert [p.name for p in result.primitives] == ["model.gltf:0:2"]
    assert result.notes == ["points primitives", "lines primitives"]


def test_an_index_past_the_vertices_is_an_error(tmp_path):
    g = Gltf()
    g.mesh_node(g.quad(faces=[[0, 1, 2], [0, 2, 4]]))
    assert_error(g.write(tmp_path), "index 4", "4 vertices")


# -- nodes ------------------------------------------------------------------------------------

def test_trs_matrix_and_a_hierarchy_compose_in_float64(tmp_path):
    a = trs([1.5, -2, 0.25], [1, 2, 3], 0.7, [2, 0.5, 1.25])
    b = trs([0, 3, -1], [-1, 0.5, 0.2], 2.1, [1, 1, 3])
    c = trs([0.1, 0.2, 0.3], [0, 0, 1], -0.4, [0.3, 0.3, 0.3])
    g = Gltf()
    mesh = g.add("meshes", {"primitives": [g.quad()]})
    g.add("nodes", {"mesh": mesh, "translation": [1.5, -2, 0.25], "rotation": quaternion([1, 2, 3], 0.7),
                    "scale": [2, 0.5, 1.25]})
    g.add("nodes", {"mesh": mesh, "matrix": a.T.ravel().tolist()})  # column-major
    g.add("nodes", {"mesh": mesh, "translation": [1.5, -2, 0.25], "rotation": quaternion([1, 2, 3], 0.7),
                    "scale": [2, 0.5, 1.25], "children": [3]})
    g.add("nodes", {"matrix": b.T.ravel().tolist(), "children": [4]})
    g.add("nodes", {"mesh": mesh, "translation": [0.1, 0.2, 0.3], "rotation": quaternion([0, 0, 1], -0.4),
                    "scale": [0.3, 0.3, 0.3]})
    g.doc["scenes"] = [{"nodes": [0, 1, 2]}]
    prims = read_gltf(g.write(tmp_path)).primitives
    homogeneous = np.c_[QUAD, np.ones(4)]
    for prim, matrix in zip(prims, (a, a, a, a @ b @ c)):
        np.testing.assert_allclose(prim.positions, (homogeneous @ matrix.T)[:, :3], rtol=0, atol=1e-13)
    assert len(prims) == 4 and len({p.name for p in prims}) == 4


def test_normals_go_by_the_inverse_transpose(tmp_path):
    g = Gltf()
    slope = np.array([[0, 0, 0], [0, 0, 1], [1, -1, 0]], np.float64)  # a plane with normal (1, 1, 0) / sqrt 2
    normal = np.tile([1, 1, 0] / np.sqrt(2), (3, 1))
    g.mesh_node({"attributes": {"POSITION": g.accessor(slope), "NORMAL": g.accessor(normal)}}, scale=[1, 3, 0.5])
    prim = only(g.write(tmp_path))
    np.testing.assert_allclose(prim.normals, np.tile(face_normals(prim.positions, prim.faces), (3, 1)), atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(prim.normals, axis=1), 1.0)


def test_a_mirroring_node_flips_the_winding_and_the_tangent_sign(tmp_path):
    g = Gltf()
    normal, tangent = np.tile([0, 0, 1.0], (4, 1)), np.tile([1, 0, 0, 1.0], (4, 1))
    g.mesh_node(g.quad(NORMAL=g.accessor(normal), TANGENT=g.accessor(tangent)), scale=[-1, 1, 1])
    prim = only(g.write(tmp_path))
    np.testing.assert_array_equal(prim.positions, QUAD * [-1, 1, 1])
    np.testing.assert_array_equal(prim.faces, QUAD_FACES[:, ::-1])
    np.testing.assert_allclose(face_normals(prim.positions, prim.faces), np.tile([0, 0, 1.0], (2, 1)))
    np.testing.assert_allclose(prim.normals, normal)
    np.testing.assert_allclose(prim.tangents, np.tile([-1, 0, 0, -1.0], (4, 1)))
    # the bitangent cross(N, T) * w is the mirrored object-space bitangent (0, 1, 0)
    bitangent = np.cross(prim.normals, prim.tangents[:, :3]) * prim.tangents[:, 3:]
    np.testing.assert_allclose(bitangent, np.tile([0, 1, 0.0], (4, 1)))


def test_a_mesh_instanced_by_two_nodes_gives_two_primitives(tmp_path):
    g = Gltf()
    mesh = g.add("meshes", {"name": "panel", "primitives": [g.quad()]})
    g.add("nodes", {"mesh": mesh})
    g.add("nodes", {"mesh": mesh, "translation": [5, 0, 0]})
    prims = read_gltf(g.write(tmp_path)).primitives
    assert [p.name for p in prims] == ["model.gltf:panel:0", "model.gltf:panel:0#2"]
    np.testing.assert_array_equal(prims[1].positions, QUAD + [5, 0, 0])
    assert prims[0].material is not None and prims[0].material.name == "default"


@pytest.mark.parametrize("scenes, xs", [
    ({"scenes": [{"nodes": [0]}, {"nodes": [1]}], "scene": 1}, [10, 30]),  # node 1 and its child 2 (10 + 20)
    ({"scenes": [{"nodes": [0]}, {"nodes": [1]}]}, [0]),  # no 'scene': scene 0
    ({"scenes": []}, [0, 10, 30, 30]),  # no scenes: every root node (0, 1 with its child 2, 3)
])
def test_the_scene_is_scene_then_scene_0_then_every_root(tmp_path, scenes, xs):
    g = Gltf()
    for x in range(4):
        g.mesh_node(g.quad(), translation=[10.0 * x, 0, 0])
    g.doc["nodes"][1]["children"] = [2]
    g.doc.update(scenes)
    assert [p.positions[0, 0] for p in read_gltf(g.write(tmp_path)).primitives] == xs


def test_a_node_hierarchy_with_a_cycle_is_an_error(tmp_path):
    g = Gltf()
    g.mesh_node(g.quad(), children=[1])
    g.add("nodes", {"children": [0]})
    g.doc["scenes"] = [{"nodes": [0]}]
    assert_error(g.write(tmp_path), "node 0", "not a tree")


def test_default_morph_weights_are_applied(tmp_path):
    g = Gltf()
    up, right = np.tile([0, 0, 1.0], (4, 1)), np.tile([1.0, 0, 0], (4, 1))
    prim = g.quad(NORMAL=g.accessor(np.tile([0, 0, 1.0], (4, 1))))
    prim["targets"] = [{"POSITION": g.accessor(up)}, {"POSITION": g.accessor(right), "NORMAL": g.accessor(right)}]
    mesh = g.add("meshes", {"primitives": [prim], "weights": [0.5, 0.0]})
    g.add("nodes", {"mesh": mesh})
    g.add("nodes", {"mesh": mesh, "weights": [0.0, 1.0]})  # the node's weights win
    result = read_gltf(g.write(tmp_path))
    np.testing.assert_allclose(result.primitives[0].positions, QUAD + [0, 0, 0.5])
    np.testing.assert_allclose(result.primitives[1].positions, QUAD + [1, 0, 0])
    np.testing.assert_allclose(result.primitives[1].normals, np.tile([1, 0, 1] / np.sqrt(2), (4, 1)))
    assert result.notes == ["morph targets (default weights applied)"]


# -- attributes, materials, textures ----------------------------------------------------------

@pytest.mark.parametrize("stored, ctype, expected", [
    (np.array([[0.1, 0.2, 0.3]] * 4), 5126, [0.1, 0.2, 0.3, 1.0]),
    (np.array([[255, 0, 51, 102]] * 4), 5121, [1.0, 0.0, 0.2, 0.4]),
    (np.array([[65535, 0, 13107, 65535]] * 4), 5123, [1.0, 0.0, 0.2, 1.0]),
    (np.array([[255, 51, 0]] * 4), 5121, [1.0, 0.2, 0.0, 1.0]),
])
def test_color_0_vec3_and_vec4_float_and_normalized(tmp_path, stored, ctype, expected):
    g = Gltf()
    g.mesh_node(g.quad(COLOR_0=g.accessor(stored, ctype, normalized=ctype != 5126)))
    colors = only(g.write(tmp_path)).colors
    assert colors.shape == (4, 4) and colors.dtype == np.float64
    np.testing.assert_allclose(colors, np.tile(expected, (4, 1)), rtol=1e-7)


def write_png(folder: Path, name: str = "tex.png") -> Path:
    pixels = np.zeros((2, 3, 4), np.uint8)
    pixels[0, 0], pixels[1, 2] = (255, 0, 0, 255), (0, 0, 255, 128)
    Image.fromarray(pixels, "RGBA").save(folder / name)
    return folder / name


def textured(tmp_path: Path, slot: dict, sampler: dict | None = None, **material) -> Path:
    g = Gltf()
    write_png(tmp_path)
    g.add("images", {"uri": "tex.png"})
    g.add("textures", dict({"source": 0}, **({"sampler": g.add("samplers", sampler)} if sampler is not None else {})))
    g.add("materials", dict({"name": "wood", "pbrMetallicRoughness": {"baseColorTexture": dict({"index": 0}, **slot)}},
                            **material))
    g.mesh_node(dict(g.quad(TEXCOORD_0=g.accessor(QUAD[:, :2]), TEXCOORD_1=g.accessor(QUAD[:, :2] * 2)), material=0))
    return g.write(tmp_path)


def test_data_uri_and_16_bit_grey_images(tmp_path):
    png = io.BytesIO()
    Image.fromarray(np.array([[0, 65535], [257 * 100, 257 * 200]], np.uint16)).save(png, "PNG")
    g = Gltf()
    g.add("images", {"uri": "data:image/png;base64," + base64.b64encode(png.getvalue()).decode(), "name": "grey"})
    g.add("textures", {"source": 0})
    g.add("materials", {"occlusionTexture": {"index": 0}})
    g.mesh_node(dict(g.quad(), material=0))
    texture = only(g.write(tmp_path)).material.occlusion_texture
    assert texture.image_name == "grey"
    assert texture.image[..., 0].tolist() == [[0, 255], [100, 200]] and (texture.image[..., 3] == 255).all()


def test_texcoord_1_and_the_slot_that_uses_it(tmp_path):
    prim = only(textured(tmp_path, {"texCoord": 1}))
    assert len(prim.uvs) == 2
    np.testing.assert_array_equal(prim.uvs[1], QUAD[:, :2] * 2)
    texture = prim.material.base_color_texture
    assert texture.tex_coord == 1 and texture.image_name == "tex.png"
    assert texture.image.shape == (2, 3, 4) and texture.image.dtype == np.uint8
    assert texture.image[0, 0].tolist() == [255, 0, 0, 255] and texture.image[1, 2].tolist() == [0, 0, 255, 128]
    np.testing.assert_array_equal(texture.transform, np.eye(3))


def test_sampler_wrap_modes_and_filters(tmp_path):
    texture = only(textured(tmp_path, {}, {"wrapS": CLAMP_TO_EDGE, "wrapT": MIRRORED_REPEAT, "magFilter": 9728,
                                           "minFilter": 9987})).material.base_color_texture
    assert (texture.wrap_s, texture.wrap_t, texture.mag_filter, texture.min_filter) == (33071, 33648, 9728, 9987)
    (tmp_path / "b").mkdir()
    texture = only(textured(tmp_path / "b", {})).material.base_color_texture  # no sampler: repeat, auto filters
    assert (texture.wrap_s, texture.wrap_t, texture.mag_filter, texture.min_filter) == (REPEAT, REPEAT, None, None)


def test_texture_transform_follows_the_formula(tmp_path):
    offset, rotation, scale = (0.25, -0.5), 0.3, (2.0, 0.75)
    slot = {"texCoord": 0, "extensions": {"KHR_texture_transform": {"offset": offset, "rotation": rotation,
                                                                    "scale": scale, "texCoord": 1}}}
    texture = only(textured(tmp_path, slot)).material.base_color_texture
    assert texture.tex_coord == 1  # the extension's texCoord overrides the slot's
    uv = np.random.default_rng(1).random((20, 2))
    mapped = (np.c_[uv, np.ones(20)] @ texture.transform.T)[:, :2]
    c, s = math.cos(rotation), math.sin(rotation)
    u, v = uv[:, 0] * scale[0], uv[:, 1] * scale[1]  # T * R * S: scale, then rotate, then offset
    np.testing.assert_allclose(mapped, np.c_[c * u + s * v + offset[0], -s * u + c * v + offset[1]], atol=1e-15)


def test_texture_transform_the_spec_example_uses_the_lower_left_quadrant(tmp_path):
    """KHR_texture_transform's README: offset (0, 1), rotation pi/2, scale 0.5 'utilizes only the lower
    left quadrant of the source image, rotated clockwise 90 degrees' (v runs down the image)."""
    slot = {"extensions": {"KHR_texture_transform": {"offset": [0, 1], "rotation": 1.57079632679,
                                                     "scale": [0.5, 0.5]}}}
    transform = only(textured(tmp_path, slot)).material.base_color_texture.transform
    corners = (np.array([[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]) @ transform.T)[:, :2]
    np.testing.assert_allclose(corners, [[0, 1], [0, 0.5], [0.5, 0.5], [0.5, 1]], atol=1e-9)


def test_material_fields_and_their_defaults(tmp_path):
    g = Gltf()
    g.add("materials", {"name": "glow", "emissiveFactor": [1, 0.5, 0.25], "alphaMode": "MASK", "alphaCutoff": 0.3,
                        "doubleSided": True, "normalTexture": None,
                        "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.2, 0.3, 0.4], "metallicFactor": 0.25,
                                                 "roughnessFactor": 0.6},
                        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4},
                                       "KHR_materials_unlit": {}}})
    g.add("materials", {})
    g.mesh_node(dict(g.quad(), material=0), dict(g.quad(), material=1), g.quad())
    g.doc["extensionsUsed"] = ["KHR_materials_emissive_strength", "KHR_materials_unlit"]
    result = read_gltf(g.write(tmp_path))
    glow, plain, default = (p.material for p in result.primitives)
    assert (glow.base_color, glow.metallic, glow.roughness) == ((0.1, 0.2, 0.3, 0.4), 0.25, 0.6)
    assert glow.emissive == (4.0, 2.0, 1.0) and glow.unlit and glow.double_sided
    assert (glow.alpha_mode, glow.alpha_cutoff) == ("MASK", 0.3)
    for m in (plain, default):
        assert (m.base_color, m.metallic, m.roughness, m.emissive) == ((1, 1, 1, 1), 1, 1, (0, 0, 0))
        assert (m.alpha_mode, m.alpha_cutoff, m.double_sided, m.unlit) == ("OPAQUE", 0.5, False, False)
        assert m.base_color_texture is m.normal_texture is m.emissive_texture is None
        assert (m.normal_scale, m.occlusion_strength) == (1.0, 1.0)
    assert plain.name == "#1" and result.notes == []


def test_every_texture_slot_resolves(tmp_path):
    g = Gltf()
    write_png(tmp_path, "a b.png")
    g.add("images", {"uri": "a%20b.png"})
    g.add("textures", {"source": 0})
    g.add("materials", {"name": "all", "normalTexture": {"index": 0, "scale": 0.5},
                        "occlusionTexture": {"index": 0, "strength": 0.7, "texCoord": 1},
                        "emissiveTexture": {"index": 0, "extensions": {"KHR_texture_transform": {"offset": [1, 0]}}},
                        "pbrMetallicRoughness": {"metallicRoughnessTexture": {"index": 0}}})
    g.mesh_node(dict(g.quad(), material=0))
    m = only(g.write(tmp_path)).material
    assert m.normal_scale == 0.5 and m.occlusion_strength == 0.7 and m.occlusion_texture.tex_coord == 1
    assert m.metallic_roughness_texture.image_name == "a%20b.png" and m.normal_texture.image.shape == (2, 3, 4)
    np.testing.assert_array_equal(m.emissive_texture.transform, [[1, 0, 1], [0, 1, 0], [0, 0, 1]])


def test_basisu_and_webp_fall_back_to_source(tmp_path):
    g = Gltf()
    write_png(tmp_path)
    g.add("images", {"uri": "tex.png"})
    g.add("images", {"uri": "tex.ktx2"})
    g.add("textures", {"source": 0, "extensions": {"KHR_texture_basisu": {"source": 1}}})
    g.add("textures", {"extensions": {"EXT_texture_webp": {"source": 1}}})
    g.add("materials", {"name": "m", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}})
    g.mesh_node(dict(g.quad(), material=0))
    g.doc["extensionsUsed"] = ["KHR_texture_basisu"]
    result = read_gltf(g.write(tmp_path))
    assert result.primitives[0].material.base_color_texture.image_name == "tex.png"
    assert result.notes == ["extension KHR_texture_basisu"]
    g.doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"] = 1
    assert_error(g.write(tmp_path, "webp.gltf"), "texture 1", "EXT_texture_webp", "material 'm'")


def test_mesh_quantization_positions_as_shorts(tmp_path):
    g = Gltf()
    g.mesh_node({"attributes": {"POSITION": g.accessor(QUAD * 1000, 5122)},
                 "indices": g.accessor(QUAD_FACES.ravel(), 5121)}, scale=[1e-3] * 3)
    g.doc["extensionsUsed"] = g.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    np.testing.assert_allclose(only(g.write(tmp_path)).positions, QUAD, atol=1e-15)


def test_notes_name_what_is_not_brought_once_in_a_fixed_order(tmp_path):
    g = Gltf()
    g.mesh_node(g.quad())
    g.doc.update(animations=[{"channels": [], "samplers": []}], skins=[{"joints": [0]}],
                 cameras=[{"type": "perspective", "perspective": {"yfov": 1, "znear": 0.1}}],
                 extensionsUsed=["KHR_lights_punctual", "KHR_texture_transform", "KHR_materials_clearcoat",
                                 "KHR_lights_punctual"])
    assert read_gltf(g.write(tmp_path)).notes == ["animations", "skins", "cameras", "extension KHR_lights_punctual",
                                                  "extension KHR_materials_clearcoat"]


# -- errors -----------------------------------------------------------------------------------

def test_required_extensions(tmp_path):
    g, _ = quad_file(tmp_path)
    for ext in ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_materials_volume"):
        g.doc["extensionsUsed"] = g.doc["extensionsRequired"] = [ext]
        message = assert_error(g.write(tmp_path, "req.gltf"), ext)
        assert ("compress" in message) == (ext != "KHR_materials_volume"), message
    g.doc["extensionsRequired"] = ["KHR_texture_transform", "KHR_materials_unlit", "KHR_materials_emissive_strength"]
    assert len(read_gltf(g.write(tmp_path, "fine.gltf")).primitives) == 1


def test_missing_files_and_bad_data(tmp_path):
    g, _ = quad_file(tmp_path)
    doc = json.loads((tmp_path / "model.gltf").read_text())
    doc["buffers"][0]["uri"] = "gone.bin"
    (tmp_path / "buf.gltf").write_text(json.dumps(doc))
    assert_error(tmp_path / "buf.gltf", "buffer 'gone.bin'", "not found")
    doc["buffers"][0]["uri"] = "model%20data.bin"
    doc["buffers"][0]["byteLength"] += 8
    (tmp_path / "short.gltf").write_text(json.dumps(doc))
    assert_error(tmp_path / "short.gltf", "byteLength")
    (tmp_path / "bad.gltf").write_text('{"asset": {"version": "2.0"}, "meshes": [')
    assert_error(tmp_path / "bad.gltf", "JSON")
    (tmp_path / "old.gltf").write_text('{"asset": {"version": "1.0"}}')
    assert_error(tmp_path / "old.gltf", "version 1.0")
    g.doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 99
    assert_error(g.write(tmp_path, "index.gltf"), "accessor 99")
    g.doc["nodes"][0]["mesh"] = 7
    assert_error(g.write(tmp_path, "mesh.gltf"), "mesh 7")


def test_image_errors_name_the_image_and_the_material(tmp_path):
    path = textured(tmp_path, {})
    (tmp_path / "tex.png").unlink()
    assert_error(path, "image 'tex.png' of material 'wood' not found")
    (tmp_path / "tex.png").write_bytes(b"not a png at all")
    assert_error(path, "image 'tex.png' of material 'wood'", "cannot be decoded")


def test_draco_primitives_without_fallback_name_draco(tmp_path):
    g = Gltf()
    position = g.add("accessors", {"componentType": 5126, "count": 4, "type": "VEC3"})
    g.mesh_node({"attributes": {"POSITION": position},
                 "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}})
    g.view(b"\0" * 4)
    g.doc["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    assert_error(g.write(tmp_path), "KHR_draco_mesh_compression")


# -- files from other writers, against trimesh ------------------------------------------------

def assert_same_as_trimesh(path: Path) -> None:
    """Same triangle count and the same world-space vertex positions (as sets) as trimesh reads."""
    trimesh = pytest.importorskip("trimesh")
    spatial = pytest.importorskip("scipy.spatial")
    scene = trimesh.load(str(path), force="scene", process=False)
    theirs, triangles = [], 0
    for node in scene.graph.nodes_geometry:
        matrix, name = scene.graph[node]
        mesh = scene.geometry[name]
        if isinstance(mesh, trimesh.Trimesh) and len(mesh.faces):
            theirs.append(np.asarray(mesh.vertices, np.float64) @ matrix[:3, :3].T + matrix[:3, 3])
            triangles += len(mesh.faces)
    prims = read_gltf(path).primitives
    assert sum(len(p.faces) for p in prims) == triangles
    ours, theirs = np.concatenate([p.positions for p in prims]), np.concatenate(theirs)
    tolerance = 1e-6 * max(np.abs(theirs).max(), 1e-30)
    assert spatial.cKDTree(theirs).query(ours)[0].max() <= tolerance
    assert spatial.cKDTree(ours).query(theirs)[0].max() <= tolerance


def test_trimesh_exported_scenes_read_as_trimesh_reads_them(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(extents=(1, 2, 3)), transform=trs([1, 2, 3], [1, 1, 0], 0.5, [1, 1, 1]))
    scene.add_geometry(trimesh.creation.icosphere(2), transform=trs([-4, 0, 1], [0, 1, 0], 1.0, [2, 2, 2]))
    scene.add_geometry(trimesh.creation.cylinder(0.5, 2.0, sections=12), transform=np.diag([-1.0, 1, 1, 1]))
    for name in ("scene.glb", "scene.gltf"):
        data = scene.export(file_type=name.split(".")[1])
        if isinstance(data, dict):  # .gltf: the JSON and its buffers by file name
            for file, blob in data.items():
                (tmp_path / file).write_bytes(blob)
            (tmp_path / "model.gltf").rename(tmp_path / name)
        else:
            (tmp_path / name).write_bytes(data)
        assert_same_as_trimesh(tmp_path / name)


def test_a_hierarchy_with_a_mirror_strips_and_quantized_shorts_reads_as_trimesh_reads_it(tmp_path):
    g = Gltf()
    mesh = g.add("meshes", {"primitives": [g.quad()]})
    zigzag = np.array([[0, 1, 0], [0, 0, 0], [1, 1, 0], [1, 0, 0], [2, 1, 0], [2, 0, 0]], np.float64)
    shorts = g.accessor(QUAD * 1000, 5122)
    strip = g.add("meshes", {"primitives": [{"attributes": {"POSITION": g.accessor(zigzag)}, "mode": 5},
                                            {"attributes": {"POSITION": shorts}, "indices": g.accessor(
                                                QUAD_FACES.ravel(), 5121)}]})
    g.add("nodes", {"mesh": mesh, "translation": [1.5, -2, 0.25], "rotation": quaternion([1, 2, 3], 0.7),
                    "scale": [2, 0.5, 1.25], "children": [1]})
    g.add("nodes", {"mesh": mesh, "matrix": trs([0, 3, -1], [-1, 0.5, 0.2], 2.1, [1, -1, 3]).T.ravel().tolist(),
                    "children": [2]})
    g.add("nodes", {"mesh": strip, "translation": [0, 0, 5]})
    g.doc["scenes"] = [{"nodes": [0]}]
    for form, name in (("data", "h.gltf"), ("glb", "h.glb")):  # trimesh does not percent-decode uris
        assert_same_as_trimesh(g.write(tmp_path, name, form))


def installed_gltf_files() -> list[Path]:
    """glTF files that came with what is installed here (site-packages, /usr/share)."""
    roots = {*site.getsitepackages(), sysconfig.get_paths()["purelib"], "/usr/share", "/usr/lib/python3/dist-packages"}
    found = []
    for root in sorted(r for r in roots if os.path.isdir(r)):
        for folder, _, files in os.walk(root):
            found += [Path(folder, f) for f in files if f.lower().endswith((".glb", ".gltf"))]
    return sorted(found)[:20]


@pytest.mark.parametrize("path", installed_gltf_files() or [None], ids=lambda p: p.name if p else "none")
def test_installed_gltf_files_read_as_trimesh_reads_them(path):
    if path is None:
        pytest.skip("no .glb or .gltf file is installed on this machine")
    try:
        read_gltf(path)
    except MeshFileError as exc:
        if "requires" in str(exc):
            pytest.skip(str(exc))  # an extension neither reader draws
        raise
    assert_same_as_trimesh(path)
