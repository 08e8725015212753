"""A glTF 2.0 reader for what a renderer needs, after the Khronos specification, in NumPy.

.gltf (external files, data: URIs) and .glb; every accessor layout (strided, normalized, sparse,
matrix padding); node hierarchies in float64; triangle lists, strips and fans; default morph
weights; metallic-roughness materials, samplers, KHR_texture_transform, KHR_materials_unlit,
KHR_materials_emissive_strength and KHR_mesh_quantization. What a file uses and the reader does
not bring is in :attr:`GltfFile.notes`; what stops a file is a one-line :class:`MeshFileError`.
"""
from __future__ import annotations

import base64
import binascii
import io
import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn
from urllib.parse import unquote, unquote_to_bytes

import numpy as np
from PIL import Image, UnidentifiedImageError

from .geometry import MeshFileError

REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT = 10497, 33071, 33648
WRAP_MODES = (REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT)
SUPPORTED_EXTENSIONS = ("KHR_texture_transform", "KHR_materials_unlit", "KHR_materials_emissive_strength",
                        "KHR_mesh_quantization")
COMPRESSION = {"KHR_draco_mesh_compression": "Draco-compressed meshes (export without Draco compression)",
               "EXT_meshopt_compression": "meshopt-compressed buffers (export without meshopt compression)"}
DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}  # signed: max(c / 127, -1)
SHAPES = {"SCALAR": (1, 1), "VEC2": (1, 2), "VEC3": (1, 3), "VEC4": (1, 4),
          "MAT2": (2, 2), "MAT3": (3, 3), "MAT4": (4, 4)}  # (columns, rows)
SIZES = {"POSITION": (3,), "NORMAL": (3,), "TANGENT": (4,), "TEXCOORD": (2,), "COLOR_0": (3, 4)}
GLB_MAGIC, GLB_JSON, GLB_BIN = b"glTF", 0x4E4F534A, 0x004E4942
POINTS, LINES, TRIANGLES, STRIP, FAN = 0, 1, 4, 5, 6
MAX_ZEROS = 100_000_000  # elements of an accessor without bufferView


@dataclass
class TextureRef:
    """One material texture slot: the decoded image, its sampler and its uv set and transform."""

    image: np.ndarray  # (h, w, 4) uint8 RGBA, top row first (shared by slots using one image)
    wrap_s: int  # REPEAT, CLAMP_TO_EDGE or MIRRORED_REPEAT
    wrap_t: int
    mag_filter: int | None
    min_filter: int | None
    tex_coord: int  # the TEXCOORD_n set, after KHR_texture_transform's texCoord
    transform: np.ndarray  # 3x3 float64: uv' = transform @ (u, v, 1)
    image_name: str  # the image's uri or name, for messages


@dataclass
class GltfMaterial:
    """A metallic-roughness material with the spec's defaults filled in."""

    name: str
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    base_color_texture: TextureRef | None = None
    metallic: float = 1.0
    roughness: float = 1.0
    metallic_roughness_texture: TextureRef | None = None
    normal_texture: TextureRef | None = None
    normal_scale: float = 1.0
    occlusion_texture: TextureRef | None = None
    occlusion_strength: float = 1.0
    emissive: tuple[float, float, float] = (0.0, 0.0, 0.0)  # factor times emissive strength
    emissive_texture: TextureRef | None = None
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    unlit: bool = False


DEFAULT_MATERIAL = GltfMaterial("default")  # the spec's material of a primitive that names none (shared)


@dataclass
class GltfPrimitive:
    """One triangle list placed in the scene (world space, float64)."""

    name: str  # "<file>:<mesh name or index>:<primitive index>", made unique in the file
    positions: np.ndarray  # (n, 3)
    normals: np.ndarray | None  # (n, 3) unit, by the inverse transpose
    tangents: np.ndarray | None  # (n, 4), w the handedness after the transform
    uvs: list[np.ndarray]  # TEXCOORD_0, TEXCOORD_1, ... each (n, 2), as stored
    colors: np.ndarray | None  # COLOR_0 as (n, 4) linear
    faces: np.ndarray  # (m, 3) int64, counter-clockwise front faces
    material: GltfMaterial


@dataclass
class GltfFile:
    """The primitives of the file's scene and what the file uses that the reader does not bring."""

    primitives: list[GltfPrimitive]
    notes: list[str]


@dataclass
class GltfCamera:
    """A perspective camera of the file, placed: camera -> world (rotation and translation only,
    any scale on its nodes taken out), the vertical field of view in degrees and the clip planes
    (``zfar`` None: infinite)."""

    world: np.ndarray
    fov: float
    znear: float
    zfar: float | None


def read_gltf(path: str | Path) -> GltfFile:
    """Read a .gltf or .glb file: the primitives of its scene, materials resolved, and notes."""
    return _read(Path(path), lambda reader: GltfFile(reader.primitives(), reader.notes()))


def read_gltf_camera(path: str | Path) -> GltfCamera:
    """The file's first camera in scene order (depth first through its node hierarchy), with its
    node's world transform; a one-line :class:`MeshFileError` where there is none, or where it
    is orthographic (not drawn)."""
    return _read(Path(path), lambda reader: reader.camera())


def _read(path: Path, part):
    """``part`` of the file's reader; a file the reader trips over is a one-line MeshFileError."""
    try:
        return part(_Reader(path))
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        message = f"{path.name}: malformed glTF ({type(exc).__name__}: {_one_line(exc)})"
    raise MeshFileError(message)


def _one_line(value: object) -> str:
    return " ".join(str(value).split())


def _list(value: object) -> list:
    return value if isinstance(value, list) else []


class _Reader:
    """One file's JSON, buffers and decoded parts (each read once)."""

    def __init__(self, path: Path):
        self.path, self.name = path, path.name
        if not path.is_file():
            self.fail("file not found")
        data = path.read_bytes()
        self.bin: memoryview | None = None
        if path.suffix.lower() == ".glb" or data[:4] == GLB_MAGIC:
            data = self._glb(data)
        self.doc = self._json(data)
        self.buffers: dict[int, memoryview] = {}
        self.images: dict[int, tuple[np.ndarray, str]] = {}
        self.materials: dict[int, GltfMaterial] = {}
        self._check_extensions()

    def fail(self, message: str) -> NoReturn:
        raise MeshFileError(f"{self.name}: {_one_line(message)}")

    def _glb(self, data: bytes) -> bytes:
        """The JSON chunk of a binary glTF (the BIN chunk, if any, kept as ``self.bin``)."""
        if len(data) < 12 or data[:4] != GLB_MAGIC:
            self.fail("not a binary glTF (no 'glTF' magic)")
        version, length = struct.unpack_from("<II", data, 4)
        if version != 2:
            self.fail(f"binary glTF version {version}, the reader reads version 2")
        if length != len(data):
            self.fail(f"binary glTF header says {length} bytes, the file has {len(data)}")
        chunks, at = [], 12
        while at < length:
            size, kind = struct.unpack_from("<II", data, at) if at + 8 <= length else (length, 0)
            if at + 8 + size > length:
                self.fail(f"binary glTF chunk at byte {at} runs past the end of the file")
            chunks.append((kind, memoryview(data)[at + 8:at + 8 + size]))
            at += 8 + size
        if not chunks or chunks[0][0] != GLB_JSON:
            self.fail("binary glTF without a JSON chunk first")
        if len(chunks) > 1 and chunks[1][0] == GLB_BIN:
            self.bin = chunks[1][1]
        return bytes(chunks[0][1]).rstrip(b"\0")  # some writers pad with zeros, not spaces

    def _json(self, data: bytes) -> dict:
        try:
            doc = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            self.fail(f"the glTF JSON does not parse: {exc}")
        if not isinstance(doc, dict):
            self.fail("the glTF JSON is not an object")
        version = str((doc.get("asset") or {}).get("version", "2.0"))
        if not version.startswith("2"):
            self.fail(f"glTF version {version}, the reader reads 2.x")
        return doc

    def _check_extensions(self) -> None:
        for ext in _list(self.doc.get("extensionsRequired")):
            if ext in COMPRESSION:
                self.fail(f"requires {ext}: {COMPRESSION[ext]} are not supported")
            if ext not in SUPPORTED_EXTENSIONS:
                self.fail(f"requires the glTF extension {ext}, which the reader does not support")

    def item(self, key: str, index: object) -> dict:
        """``doc[key][index]``, or a one-line error for a bad index."""
        items, what = _list(self.doc.get(key)), key[:-2] if key == "meshes" else key[:-1]
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
            self.fail(f"{what} {index!r} does not exist (the file has {len(items)} {key})")
        if not isinstance(items[index], dict):
            self.fail(f"{what} {index} is not a JSON object")
        return items[index]

    def _uri(self, uri: str, what: str) -> bytes:
        """The bytes a URI names: a data: URI, or a file relative to the glTF (percent-decoded)."""
        if uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            try:
                return base64.b64decode(payload, validate=True) if head.endswith(";base64") \
                    else unquote_to_bytes(payload)
            except (binascii.Error, ValueError):
                self.fail(f"{what} is a data URI whose base64 does not decode")
        if re.match(r"[A-Za-z][A-Za-z0-9+.-]+:", uri):
            self.fail(f"{what} is not a relative file URI")
        file = self.path.parent / unquote(uri)
        if not file.is_file():
            self.fail(f"{what} not found")
        return file.read_bytes()

    def buffer(self, index: int) -> memoryview:
        """A buffer's bytes (its byteLength of them): its URI's, or the GLB's BIN chunk."""
        if index not in self.buffers:
            buf = self.item("buffers", index)
            uri, length = buf.get("uri"), int(buf.get("byteLength", 0))
            what = f"buffer '{uri}'" if isinstance(uri, str) and not uri.startswith("data:") else f"buffer {index}"
            if not isinstance(uri, str) and (index or self.bin is None):
                self.fail(f"{what} has no uri and no binary chunk to stand for it")
            data = memoryview(self._uri(uri, what)) if isinstance(uri, str) else self.bin
            if len(data) < length:
                self.fail(f"{what} holds {len(data)} bytes, its byteLength is {length}")
            self.buffers[index] = data[:length]
        return self.buffers[index]

    def view(self, index: int) -> tuple[memoryview, int | None]:
        """A buffer view's bytes and its byteStride (None: tightly packed)."""
        view = self.item("bufferViews", index)
        data = self.buffer(view.get("buffer"))
        start, length = int(view.get("byteOffset", 0)), int(view["byteLength"])
        if start < 0 or start + length > len(data):
            self.fail(f"bufferView {index} (bytes {start} to {start + length}) runs past its buffer "
                      f"of {len(data)} bytes")
        return data[start:start + length], view.get("byteStride")

    def accessor(self, index: int) -> np.ndarray:
        """The accessor's elements as stored, (count, components), sparse substitution applied."""
        acc = self.item("accessors", index)
        ctype, kind, count = acc.get("componentType"), acc.get("type"), int(acc.get("count", -1))
        if ctype not in DTYPES or kind not in SHAPES or count < 0:
            self.fail(f"accessor {index}: componentType {ctype!r}, type {kind!r}, count {count} "
                      "is not a glTF accessor layout")
        if "bufferView" in acc:
            data, stride = self.view(acc["bufferView"])
            out = self._elements(data, int(acc.get("byteOffset", 0)), count, stride, ctype, kind, f"accessor {index}")
        elif count > MAX_ZEROS:  # no data to bound it: refuse a tiny file claiming huge arrays
            self.fail(f"accessor {index} claims {count} elements without a bufferView")
        else:
            out = np.zeros((count, SHAPES[kind][0] * SHAPES[kind][1]), DTYPES[ctype])
        if isinstance(acc.get("sparse"), dict):
            self._sparse(out, acc["sparse"], ctype, kind, index)
        return out

    def _elements(self, data: memoryview, offset: int, count: int, stride: int | None, ctype: int, kind: str,
                  what: str) -> np.ndarray:
        (cols, rows), dtype = SHAPES[kind], np.dtype(DTYPES[ctype])
        column = rows * dtype.itemsize if cols == 1 else -(-rows * dtype.itemsize // 4) * 4  # 4-byte aligned
        size = cols * column
        stride = size if stride is None else int(stride)
        if stride < size:
            self.fail(f"{what}: byteStride {stride} is smaller than its {size}-byte element")
        end = offset + stride * (count - 1) + size
        if count and (offset < 0 or end > len(data)):
            self.fail(f"{what} reads bytes {offset} to {end} of a bufferView of {len(data)} bytes")
        if not count:
            return np.zeros((0, cols * rows), dtype)
        array = np.ndarray((count, cols, rows), dtype, data, offset, (stride, column, dtype.itemsize))
        return array.copy().reshape(count, cols * rows)

    def _sparse(self, out: np.ndarray, sparse: dict, ctype: int, kind: str, index: int) -> None:
        count, what = int(sparse["count"]), f"accessor {index} (sparse)"
        ind, val = sparse["indices"], sparse["values"]
        if ind.get("componentType") not in (5121, 5123, 5125):
            self.fail(f"{what}: index componentType {ind.get('componentType')!r} is not unsigned")
        data, _ = self.view(ind["bufferView"])
        where = self._elements(data, int(ind.get("byteOffset", 0)), count, None, ind["componentType"], "SCALAR",
                               what)[:, 0].astype(np.int64)
        data, _ = self.view(val["bufferView"])
        values = self._elements(data, int(val.get("byteOffset", 0)), count, None, ctype, kind, what)
        if count and where.max() >= len(out):
            self.fail(f"{what}: index {int(where.max())} is past its {len(out)} elements")
        out[where] = values

    def floats(self, index: int, sizes: tuple[int, ...], what: str) -> np.ndarray:
        """A float64 attribute (normalized integers decoded), checked for its component count."""
        values, ctype = self.accessor(index), self.item("accessors", index)["componentType"]
        if values.shape[1] not in sizes:
            self.fail(f"{what}: accessor {index} has {values.shape[1]} components, expected {sizes}")
        if not self.item("accessors", index).get("normalized"):
            return values.astype(np.float64)
        if ctype not in NORMALIZE:
            self.fail(f"accessor {index}: normalized is not allowed for componentType {ctype}")
        return np.maximum(values / NORMALIZE[ctype], -1.0)

    def image(self, index: int, material: str) -> tuple[np.ndarray, str]:
        """An image decoded to (h, w, 4) uint8 RGBA, and its uri or name."""
        if index not in self.images:
            image = self.item("images", index)
            uri = image.get("uri")
            label = uri if isinstance(uri, str) and not uri.startswith("data:") else \
                str(image.get("name") or f"image {index}")
            what = f"image '{label}' of material '{material}'"
            if isinstance(uri, str):
                data = self._uri(uri, what)
            elif "bufferView" in image:
                data = bytes(self.view(image["bufferView"])[0])
            else:
                self.fail(f"{what} has neither a uri nor a bufferView")
            try:
                with Image.open(io.BytesIO(data)) as pil:
                    self.images[index] = (_rgba(pil), label)
            except UnidentifiedImageError:
                self.fail(f"{what} cannot be decoded: its bytes are not an image format Pillow reads "
                          f"(PNG, JPEG, ...; {len(data)} bytes)")
            except Exception as exc:  # Pillow raises many kinds for undecodable data
                self.fail(f"{what} cannot be decoded: {type(exc).__name__}: {exc}")
        return self.images[index]

    def texture(self, info: object, material: str) -> TextureRef | None:
        """The texture a material's textureInfo names, with sampler and uv transform."""
        if info is None:
            return None
        if not isinstance(info, dict):
            self.fail(f"material '{material}': a texture slot is not an object")
        texture = self.item("textures", info.get("index"))
        if (source := texture.get("source")) is None:
            kinds = ", ".join(texture.get("extensions") or {}) or "no image"
            self.fail(f"texture {info['index']} of material '{material}' has {kinds} and no 'source' image "
                      "the reader can decode")
        pixels, label = self.image(source, material)
        sampler = self.item("samplers", texture["sampler"]) if "sampler" in texture else {}
        wrap = (sampler.get("wrapS", REPEAT), sampler.get("wrapT", REPEAT))
        if any(mode not in WRAP_MODES for mode in wrap):
            self.fail(f"sampler {texture['sampler']}: wrap mode {wrap} is not a glTF wrap mode")
        tex_coord, transform = int(info.get("texCoord", 0)), np.eye(3)
        ext = (info.get("extensions") or {}).get("KHR_texture_transform")
        if isinstance(ext, dict):
            transform = uv_transform(ext.get("offset", (0, 0)), ext.get("rotation", 0.0), ext.get("scale", (1, 1)))
            tex_coord = int(ext.get("texCoord", tex_coord))
        return TextureRef(pixels, int(wrap[0]), int(wrap[1]), sampler.get("magFilter"), sampler.get("minFilter"),
                          tex_coord, transform, label)

    def material(self, index: int | None) -> GltfMaterial:
        """The material of a primitive (the spec's default material for None), each made once."""
        if index is None:
            return DEFAULT_MATERIAL
        if index not in self.materials:
            self.materials[index] = self._material(self.item("materials", index), index)
        return self.materials[index]

    def _material(self, m: dict, index: int) -> GltfMaterial:
        name = str(m.get("name") or f"#{index}")
        pbr, ext = m.get("pbrMetallicRoughness") or {}, m.get("extensions") or {}
        normal, occlusion = m.get("normalTexture"), m.get("occlusionTexture")
        strength = float((ext.get("KHR_materials_emissive_strength") or {}).get("emissiveStrength", 1.0))
        alpha_mode = m.get("alphaMode", "OPAQUE")
        if alpha_mode not in ("OPAQUE", "MASK", "BLEND"):
            self.fail(f"material '{name}': alphaMode {alpha_mode!r} is not OPAQUE, MASK or BLEND")
        return GltfMaterial(
            name=name, base_color=self._factor(pbr.get("baseColorFactor", (1, 1, 1, 1)), 4, name),
            base_color_texture=self.texture(pbr.get("baseColorTexture"), name),
            metallic=float(pbr.get("metallicFactor", 1.0)), roughness=float(pbr.get("roughnessFactor", 1.0)),
            metallic_roughness_texture=self.texture(pbr.get("metallicRoughnessTexture"), name),
            normal_texture=self.texture(normal, name), normal_scale=float((normal or {}).get("scale", 1.0)),
            occlusion_texture=self.texture(occlusion, name),
            occlusion_strength=float((occlusion or {}).get("strength", 1.0)),
            emissive=tuple(c * strength for c in self._factor(m.get("emissiveFactor", (0, 0, 0)), 3, name)),
            emissive_texture=self.texture(m.get("emissiveTexture"), name), alpha_mode=alpha_mode,
            alpha_cutoff=float(m.get("alphaCutoff", 0.5)), double_sided=bool(m.get("doubleSided", False)),
            unlit="KHR_materials_unlit" in ext)

    def _factor(self, value: object, n: int, material: str) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != n:
            self.fail(f"material '{material}': a colour factor {value!r} is not {n} numbers")
        return tuple(map(float, value))

    def _roots(self) -> list:
        if _list(self.doc.get("scenes")) or "scene" in self.doc:
            return _list(self.item("scenes", self.doc.get("scene", 0)).get("nodes"))
        nodes = _list(self.doc.get("nodes"))
        children = {c for node in nodes if isinstance(node, dict) for c in _list(node.get("children"))}
        return [i for i in range(len(nodes)) if i not in children]

    def placed(self) -> list[tuple[dict, np.ndarray]]:
        """(node, world matrix) of every node of the scene, depth first."""
        out, seen = [], set()
        stack = [(root, np.eye(4)) for root in reversed(self._roots())]
        while stack:
            index, parent = stack.pop()
            node = self.item("nodes", index)
            if index in seen:
                self.fail(f"node {index} is reached twice (the node hierarchy is not a tree)")
            seen.add(index)
            world = parent @ node_matrix(node)
            out.append((node, world))
            stack += [(child, world) for child in reversed(_list(node.get("children")))]
        return out

    def camera(self) -> GltfCamera:
        """The first node of the scene that holds a camera, as :func:`read_gltf_camera` says."""
        placed = next(((node, world) for node, world in self.placed() if "camera" in node), None)
        if placed is None:
            self.fail("no node of its scene holds a camera" if _list(self.doc.get("cameras"))
                      else "the file has no camera")
        node, world = placed
        camera = self.item("cameras", node["camera"])
        if camera.get("type") != "perspective" or not isinstance(camera.get("perspective"), dict):
            self.fail(f"camera {node['camera']} is {camera.get('type')!r}: only perspective cameras are drawn")
        lens = camera["perspective"]
        yfov, znear = float(lens["yfov"]), float(lens["znear"])
        zfar = float(lens["zfar"]) if lens.get("zfar") is not None else None
        if not (0 < yfov < np.pi and znear > 0 and (zfar is None or zfar > znear)):
            self.fail(f"camera {node['camera']}: yfov {yfov}, znear {znear}, zfar {zfar} do not make a frustum")
        axes = np.linalg.norm(world[:3, :3], axis=0)
        if not np.all(axes > 1e-12) or not np.all(np.isfinite(world)):
            self.fail(f"camera {node['camera']}: its node's transform is degenerate")
        rigid = world.copy()
        rigid[:3, :3] /= axes  # the spec's camera nodes carry no scale; a scaled one keeps its axes
        return GltfCamera(rigid, float(np.degrees(yfov)), znear, zfar)

    def primitives(self) -> list[GltfPrimitive]:
        """One primitive per triangle primitive of each mesh instance of the scene."""
        out, names = [], set()
        for node, world in self.placed():
            if "mesh" not in node:
                continue
            mesh = self.item("meshes", node["mesh"])
            label, weights = mesh.get("name") or str(node["mesh"]), _list(node.get("weights", mesh.get("weights")))
            where = f"mesh '{label}'" if mesh.get("name") else f"mesh {label}"
            for p, prim in enumerate(_list(mesh.get("primitives"))):
                made = self._primitive(prim, f"{where} primitive {p}", world, weights)
                if made is not None:
                    made.name = _unique(f"{self.name}:{label}:{p}", names)
                    out.append(made)
        return out

    def _primitive(self, prim: dict, where: str, world: np.ndarray, weights: list) -> GltfPrimitive | None:
        attributes, mode = prim.get("attributes") or {}, prim.get("mode", TRIANGLES)
        if mode not in (POINTS, LINES, 2, 3, TRIANGLES, STRIP, FAN):
            self.fail(f"{where}: mode {mode!r} is not a glTF primitive mode")
        if mode not in (TRIANGLES, STRIP, FAN) or "POSITION" not in attributes:
            return None  # noted by notes()
        if "KHR_draco_mesh_compression" in (prim.get("extensions") or {}) and \
                "bufferView" not in self.item("accessors", attributes["POSITION"]):
            self.fail(f"{where}: KHR_draco_mesh_compression: {COMPRESSION['KHR_draco_mesh_compression']} "
                      "are not supported")
        values = {name: self.floats(acc, _sizes(name), f"{where} {name}") for name, acc in attributes.items()
                  if _sizes(name)}
        n = len(values["POSITION"])
        if any(len(v) != n for v in values.values()):
            counts = ", ".join(f"{name} {len(v)}" for name, v in values.items())
            self.fail(f"{where}: its attributes have different counts ({counts})")
        self._morph(values, _list(prim.get("targets")), weights, where)
        indices = self._indices(prim, n, where)
        return _place(values, primitive_faces(indices, mode), world, self.material(prim.get("material")))

    def _indices(self, prim: dict, n: int, where: str) -> np.ndarray:
        if "indices" not in prim:
            return np.arange(n, dtype=np.int64)
        acc = self.item("accessors", prim["indices"])
        if acc.get("componentType") not in (5121, 5123, 5125) or acc.get("type") != "SCALAR":
            self.fail(f"{where}: indices accessor {prim['indices']} is not unsigned SCALAR")
        indices = self.accessor(prim["indices"])[:, 0].astype(np.int64)
        if len(indices) and indices.max() >= n:
            self.fail(f"{where}: index {int(indices.max())} is past its {n} vertices")
        return indices

    def _morph(self, values: dict[str, np.ndarray], targets: list, weights: list, where: str) -> None:
        """Add each morph target's deltas times its default weight to the attributes it moves."""
        for t, (target, weight) in enumerate(zip(targets, weights)):
            if not weight or not isinstance(target, dict):
                continue
            for name, acc in target.items():
                if name in values:
                    base = values[name]
                    delta = self.floats(acc, tuple(range(1, base.shape[1] + 1)), f"{where} target {t} {name}")
                    if len(delta) != len(base):
                        self.fail(f"{where} target {t} {name}: {len(delta)} deltas for {len(base)} vertices")
                    base[:, :delta.shape[1]] += float(weight) * delta

    def notes(self) -> list[str]:
        """What the file uses that the reader does not bring, short names in a fixed order."""
        doc = self.doc
        prims = [p for mesh in _list(doc.get("meshes")) if isinstance(mesh, dict)
                 for p in _list(mesh.get("primitives")) if isinstance(p, dict)]
        modes = {p.get("mode", TRIANGLES) for p in prims}
        found = [("animations", bool(_list(doc.get("animations")))),
                 ("skins", bool(_list(doc.get("skins")))),
                 ("morph targets (default weights applied)", any(_list(p.get("targets")) for p in prims)),
                 ("points primitives", POINTS in modes),
                 ("lines primitives", bool(modes & {LINES, 2, 3})),
                 ("primitives without POSITION", any("POSITION" not in (p.get("attributes") or {}) for p in prims)),
                 ("cameras", bool(_list(doc.get("cameras"))))]
        notes = [name for name, used in found if used]
        for ext in _list(doc.get("extensionsUsed")):
            if ext not in SUPPORTED_EXTENSIONS and f"extension {ext}" not in notes:
                notes.append(f"extension {ext}")
        return notes


def _sizes(name: str) -> tuple[int, ...]:
    """The component counts an attribute may have (empty: an attribute the reader leaves out)."""
    return SIZES["TEXCOORD"] if re.fullmatch(r"TEXCOORD_\d+", name) else SIZES.get(name, ())


def _unique(name: str, names: set[str]) -> str:
    """``name``, or ``name#2``, ``name#3``... if it is taken; then taken."""
    k = 1 + sum(1 for n in names if n == name or n.startswith(f"{name}#"))
    names.add(out := name if k == 1 else f"{name}#{k}")
    return out


def _rgba(image) -> np.ndarray:
    """A Pillow image as (h, w, 4) uint8 RGBA (16-bit greys scaled down, not clipped)."""
    if image.mode.startswith("I"):
        grey = np.asarray(image, dtype=np.float64) / 257.0
        image = Image.fromarray(np.clip(np.round(grey), 0, 255).astype(np.uint8), "L")
    return np.array(image.convert("RGBA"), dtype=np.uint8)


def uv_transform(offset, rotation: float, scale) -> np.ndarray:
    """KHR_texture_transform as a 3x3 matrix T * R * S on (u, v, 1). The rotation turns uvs
    counter-clockwise in glTF's top-left-origin uv space: (u, v) -> (c u + s v, -s u + c v)."""
    c, s = np.cos(float(rotation)), np.sin(float(rotation))
    t = np.array([[1.0, 0.0, float(offset[0])], [0.0, 1.0, float(offset[1])], [0.0, 0.0, 1.0]])
    r = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return t @ r @ np.diag([float(scale[0]), float(scale[1]), 1.0])


def quaternion_matrix(q) -> np.ndarray:
    """The 3x3 rotation of a quaternion (x, y, z, w), normalised first."""
    x, y, z, w = np.asarray(q, np.float64) / (np.linalg.norm(np.asarray(q, np.float64)) or 1.0)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def node_matrix(node: dict) -> np.ndarray:
    """A node's local 4x4 matrix: ``matrix`` (column-major) or T * R * S."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T
    out = np.eye(4)
    out[:3, :3] = quaternion_matrix(node.get("rotation", (0, 0, 0, 1))) * np.asarray(node.get("scale", (1, 1, 1)))
    out[:3, 3] = node.get("translation", (0, 0, 0))
    return out


def primitive_faces(indices: np.ndarray, mode: int) -> np.ndarray:
    """Triangles of a triangle list, strip or fan, in the spec's vertex order."""
    if mode == TRIANGLES:
        return indices[:len(indices) // 3 * 3].reshape(-1, 3)
    i = np.arange(max(len(indices) - 2, 0))
    if mode == STRIP:  # triangle i: v_i, v_{i + 1 + i % 2}, v_{i + 2 - i % 2}
        odd = i % 2
        return np.stack([indices[i], indices[i + 1 + odd], indices[i + 2 - odd]], axis=1)
    return np.stack([indices[i + 1], indices[i + 2], np.full_like(i, indices[0] if len(indices) else 0)], axis=1)


def _unit(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 0)


def _place(values: dict[str, np.ndarray], faces: np.ndarray, world: np.ndarray,
           material: GltfMaterial) -> GltfPrimitive:
    """Object-space attributes moved to world space by the node's matrix."""
    m, t = world[:3, :3], world[:3, 3]
    det = float(np.linalg.det(m))
    # the cofactor matrix is det(M) times the inverse transpose, and defined for singular M too
    cofactor = np.stack([np.cross(m[:, 1], m[:, 2]), np.cross(m[:, 2], m[:, 0]), np.cross(m[:, 0], m[:, 1])], axis=1)
    sign = -1.0 if det < 0 else 1.0
    normals = tangents = colors = None
    if "NORMAL" in values:
        normals = _unit(values["NORMAL"] @ (sign * cofactor).T)
    if "TANGENT" in values:  # a mirroring transform turns the bitangent's sign over
        tangents = np.c_[_unit(values["TANGENT"][:, :3] @ m.T), sign * values["TANGENT"][:, 3]]
    if "COLOR_0" in values:  # vec3 colours get alpha 1
        colors = np.c_[values["COLOR_0"], np.ones(len(values["COLOR_0"]))][:, :4]
    uvs = []
    while f"TEXCOORD_{len(uvs)}" in values:
        uvs.append(values[f"TEXCOORD_{len(uvs)}"])
    faces = np.ascontiguousarray(faces[:, ::-1] if det < 0 else faces, dtype=np.int64)
    return GltfPrimitive("", values["POSITION"] @ m.T + t, normals, tangents, uvs, colors, faces, material)
