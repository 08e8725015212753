"""CPU geometry: procedural primitives, mesh files (via trimesh), normals and texture coordinates.

Everything here is float64 NumPy, so tests can use the same data for ray-cast
ground truth. Meshes are indexed triangle lists with per-vertex normals and uvs.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..imageio import srgb_to_linear

PRIMITIVES = ("plane", "box", "sphere", "cylinder", "torus", "capsule")
CREASE_DEGREES = 30.0


@dataclass
class MeshData:
    """An indexed triangle mesh in object space."""

    positions: np.ndarray  # (n, 3) float64
    normals: np.ndarray  # (n, 3) float64, unit length
    uvs: np.ndarray  # (n, 2) float64
    faces: np.ndarray  # (m, 3) int64, counter-clockwise seen from outside
    name: str = ""
    color: tuple[float, float, float, float] | None = None  # base colour from the file's material
    texture: np.ndarray | None = None  # (h, w, 4) uint8 sRGB, top row first, from the file's material
    double_sided: bool = False  # the file's material draws both faces (glTF doubleSided)
    unlit: bool = False  # the file's material is unlit (KHR_materials_unlit): its colour as it is
    pbr: "PbrParams | None" = None  # the file's metallic-roughness material (glTF); None: not authored
    alpha_cutoff: float | None = None  # glTF alphaMode MASK (and BLEND, drawn as MASK): cut out below it
    # how the file samples each texture, by the uniform that reads it (tex0, texMetalRough, ...):
    # (filter, wrap across, wrap up) as Sample takes them; a texture not named repeats, mip-mapped
    samplers: dict[str, tuple[str, str, str]] = field(default_factory=dict)
    # where a texture reads other coordinates than ``uvs`` (its own KHR_texture_transform, or the
    # second set ``uvs1``), by its uniform: (set: 0 uvs, 1 uvs1; then the 2x3 affine rows, row-major,
    # that take that set to its coordinates)
    map_uvs: dict[str, tuple[float, ...]] = field(default_factory=dict)
    uvs1: np.ndarray | None = None  # (n, 2) float64: a second uv set some texture reads (glTF TEXCOORD_n), v up
    colors: np.ndarray | None = None  # (n, 4) float64 linear RGBA per vertex (glTF COLOR_0); None: white
    # (n, 4) float64: unit tangent along +u and the bitangent's sign w (bitangent = w * normal x
    # tangent, along +v of the engine's uvs, up the image); where a normal map is drawn, else None
    tangents: np.ndarray | None = None

    @property
    def bounds(self) -> np.ndarray:
        return np.array([self.positions.min(axis=0), self.positions.max(axis=0)])

    def triangles(self) -> np.ndarray:
        return self.positions[self.faces]


@dataclass
class PbrParams:
    """A file's metallic-roughness material beside the base colour (glTF's, the spec's defaults):
    factors, and the maps as (h, w, 4) uint8 pixels, top row first. The metallic-roughness map
    holds roughness in G and metallic in B, the occlusion map occlusion in R (both linear); the
    emissive map is sRGB; the normal map holds tangent-space normals (linear, x right, y up the
    image), its x and y scaled by ``normal_scale``. The maps read the base-colour texture's
    coordinates."""

    metallic: float = 1.0
    roughness: float = 1.0
    occlusion_strength: float = 1.0
    emissive: tuple[float, float, float] = (0.0, 0.0, 0.0)  # linear, emissive strength applied
    metal_rough_map: np.ndarray | None = None
    occlusion_map: np.ndarray | None = None
    emissive_map: np.ndarray | None = None
    normal_map: np.ndarray | None = None
    normal_scale: float = 1.0

    MAPS = ("metal_rough_map", "occlusion_map", "emissive_map", "normal_map")

    @property
    def factors(self) -> np.ndarray:
        """(metallic, roughness, occlusion strength, emissive r, g, b, normal scale) as float64
        (what the cache stores)."""
        return np.array([self.metallic, self.roughness, self.occlusion_strength, *self.emissive, self.normal_scale],
                        np.float64)

    @classmethod
    def of_factors(cls, factors, **maps) -> "PbrParams":
        f = [float(v) for v in factors]
        return cls(f[0], f[1], f[2], (f[3], f[4], f[5]), normal_scale=f[6], **maps)


def face_normals(positions: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals and face areas (degenerate faces: zero normal, zero area)."""
    p = np.asarray(positions, np.float64)
    a = p[faces[:, 0]]
    u, v = p[faces[:, 1]] - a, p[faces[:, 2]] - a
    cross = np.empty_like(u)  # u x v by columns (np.cross is several times slower on many rows)
    cross[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    cross[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    cross[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    length = np.sqrt(np.einsum("ij,ij->i", cross, cross))
    normals = np.divide(cross, length[:, None], out=np.zeros_like(cross), where=length[:, None] > 0)
    return normals, 0.5 * length


def weld(positions: np.ndarray) -> np.ndarray:
    """An id per vertex, the same for vertices at exactly the same position."""
    p = np.asarray(positions, np.float64) + 0.0  # -0.0 is 0.0
    order = np.lexsort(p.T[::-1])
    s = p[order]
    new = np.r_[True, np.any(s[1:] != s[:-1], axis=1)]
    ids = np.empty(len(p), np.int64)
    ids[order] = np.cumsum(new) - 1
    return ids


def components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected components of ``count`` nodes joined by the edges a[i]-b[i]: each node's label is
    its component's smallest node (hooking roots onto smaller roots, then pointer jumping)."""
    label = np.arange(count, dtype=a.dtype)
    while True:
        la, lb = label[a], label[b]
        differ = la != lb
        if not differ.any():
            return label
        np.minimum.at(label, np.maximum(la, lb)[differ], np.minimum(la, lb)[differ])
        while True:
            up = label[label]
            if np.array_equal(up, label):
                break
            label = up


def crease_normals(positions: np.ndarray, faces: np.ndarray, crease_degrees: float = CREASE_DEGREES
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-vertex normals, smooth across edges flatter than the crease angle and split along
    edges that fold more sharply: the corners around a vertex form fans between sharp edges
    (smoothing groups, as DCC tools' auto-smooth), and each fan gets its faces' area-weighted
    normal (boxes get flat faces, spheres stay smooth). Edges join faces through welded
    positions, so a seam of duplicated vertices (a uv seam) stays invisible. Linear in the
    mesh apart from sorts. Returns (source, normals, faces): the split mesh's vertex ``i`` is a
    copy of input vertex ``source[i]`` with ``normals[i]``."""
    faces = np.asarray(faces, dtype=np.int64)
    fn, area = face_normals(positions, faces)
    m = len(faces)
    index = np.int32 if 3 * m < 2 ** 31 else np.int64
    point = weld(positions)[faces]  # (m, 3) the welded point of each corner
    corner = np.arange(3 * m, dtype=index).reshape(m, 3)
    # edge k of a face runs from its corner k to corner k+1: key it by its two points, unordered,
    # and note the face's corner at the lower and at the higher point
    nxt_point, nxt_corner = np.roll(point, -1, axis=1), np.roll(corner, -1, axis=1)
    swap = point > nxt_point
    at_lo = np.where(swap, nxt_corner, corner).ravel()
    at_hi = np.where(swap, corner, nxt_corner).ravel()
    key = np.minimum(point, nxt_point) * (int(point.max()) + 1) + np.maximum(point, nxt_point)
    folded = (point == nxt_point).any(axis=1)  # a face with two corners at one point joins nothing
    key[folded] = -1 - np.arange(3 * folded.sum()).reshape(-1, 3)
    key = key.ravel()
    del nxt_point, nxt_corner, swap, corner
    order = np.argsort(key, kind="stable").astype(index)
    shared = np.flatnonzero(key[order[1:]] == key[order[:-1]])  # neighbours in order: one edge, two faces
    del key
    e1, e2 = order[shared], order[shared + 1]
    del order, shared
    smooth = np.einsum("ij,ij->i", fn[e1 // 3], fn[e2 // 3]) >= math.cos(math.radians(crease_degrees)) - 1e-9
    e1, e2 = e1[smooth], e2[smooth]
    fan = components(3 * m, np.r_[at_lo[e1], at_hi[e1]], np.r_[at_lo[e2], at_hi[e2]])
    del at_lo, at_hi, e1, e2
    vertex = faces.ravel()
    _, first, inverse = np.unique(vertex * (3 * m) + fan, return_index=True, return_inverse=True)
    weighted = fn * area[:, None]
    sums = np.stack([np.bincount(fan, weights=np.repeat(weighted[:, axis], 3), minlength=3 * m)[fan[first]]
                     for axis in range(3)], axis=1)
    length = np.linalg.norm(sums, axis=1)
    fan_area = np.bincount(fan, weights=np.repeat(area, 3), minlength=3 * m)[fan[first]]
    cancelled = length <= 1e-9 * fan_area  # faces that cancel out (a folded sheet): the face's own normal
    normals = np.where(cancelled[:, None] | (length[:, None] <= 0), fn[first // 3],
                       sums / np.maximum(length, 1e-300)[:, None])
    return vertex[first], normals, inverse.reshape(-1, 3)


def crease_split(positions: np.ndarray, faces: np.ndarray,
                 crease_degrees: float = CREASE_DEGREES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`crease_normals` as (positions, normals, faces) of the split mesh."""
    source, normals, faces = crease_normals(positions, faces, crease_degrees)
    return np.asarray(positions)[source], normals, faces


def box_uvs(positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Box mapping: each vertex projects along its normal's dominant axis onto [0, 1]²
    of the mesh bounds (exact for planes and boxes)."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    extent = np.where(hi - lo > 0, hi - lo, 1.0)
    unit = (positions - lo) / extent
    axis = np.argmax(np.abs(normals), axis=1)
    sign = np.sign(normals[np.arange(len(normals)), axis])
    sign[sign == 0] = 1
    u = np.where(axis == 0, np.where(sign > 0, 1 - unit[:, 2], unit[:, 2]),
                 np.where(axis == 1, unit[:, 0], np.where(sign > 0, unit[:, 0], 1 - unit[:, 0])))
    v = np.where(axis == 1, np.where(sign > 0, 1 - unit[:, 2], unit[:, 2]), unit[:, 1])
    return np.c_[u, v]


class DegeneratePrimitive(ValueError):
    """A primitive whose proportions leave no triangle (a tube thinner than rounding)."""


def _finish(positions, faces, name, crease_degrees: float = CREASE_DEGREES) -> MeshData:
    if not len(faces):
        raise DegeneratePrimitive(f"the {name} has no triangle left at these proportions (one of its sizes "
                                  "is below rounding against the others)")
    positions, normals, faces = crease_split(positions, faces, crease_degrees)
    return MeshData(positions, normals, box_uvs(positions, normals), np.asarray(faces, np.int64), name)


def plane(size=(1.0, 1.0), segments: int = 1) -> MeshData:
    """A plane in xz facing +y, centred on the origin; uv (0, 0) at the (-x, +z) corner."""
    n = max(1, int(segments))
    xs = np.linspace(-size[0] / 2, size[0] / 2, n + 1)
    zs = np.linspace(-size[1] / 2, size[1] / 2, n + 1)
    gx, gz = np.meshgrid(xs, zs, indexing="xy")
    positions = np.c_[gx.ravel(), np.zeros(gx.size), gz.ravel()]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.r_[np.c_[a, c, b], np.c_[b, c, d]]
    normals = np.tile([0.0, 1.0, 0.0], (len(positions), 1))
    extent = np.maximum(np.asarray(size[:2], np.float64), 1e-300)  # a plane of size 0 draws nothing
    uvs = np.c_[(positions[:, 0] + size[0] / 2) / extent[0], (positions[:, 2] + size[1] / 2) / extent[1]]
    uvs[:, 1] = 1.0 - uvs[:, 1]
    return MeshData(positions, normals, uvs, faces, "plane")


def uv_sphere(radius: float = 0.5, segments: int = 32) -> np.ndarray:
    """Sphere vertices and faces from latitude/longitude rings (exact radius at vertices)."""
    rings, sectors = max(3, segments // 2), max(3, segments)
    theta = np.linspace(0, math.pi, rings + 1)
    phi = np.linspace(0, 2 * math.pi, sectors + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.c_[(np.sin(t) * np.cos(p)).ravel(), np.cos(t).ravel(), (-np.sin(t) * np.sin(p)).ravel()]
    idx = np.arange((rings + 1) * (sectors + 1)).reshape(rings + 1, sectors + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.r_[np.c_[a, c, b], np.c_[b, c, d]]
    tri = unit[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    faces = faces[area > 1e-12]  # drop the degenerate triangles at the poles
    uvs = np.c_[(p / (2 * math.pi)).ravel(), 1.0 - (t / math.pi).ravel()]
    return unit * radius, unit, uvs, faces


def primitive(kind: str, size=(1.0, 1.0, 1.0), radius: float = 0.5, height: float = 1.0,
              tube: float = 0.2, segments: int = 32, crease: float = CREASE_DEGREES) -> MeshData:
    """A procedural primitive centred on the origin (y up). Planes and spheres get exact
    normals; the others crease-split normals (``crease`` degrees). trimesh builds each shape at
    unit scale, scaled afterwards: its vertex merging rounds coordinates to integers, which
    overflows for huge sizes."""
    import trimesh

    segments = max(3, int(segments))
    if kind == "plane":
        return plane((size[0], size[2]), 1)
    if kind == "box":
        mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
        return _finish(mesh.vertices * np.asarray(size, np.float64), mesh.faces, "box", crease)
    if kind == "sphere":
        positions, normals, uvs, faces = uv_sphere(radius, segments)
        return MeshData(positions, normals, uvs, faces, "sphere")
    if kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=segments)
        return _finish(_y_up(mesh.vertices * [radius, radius, height]), mesh.faces, "cylinder", crease)
    scale = max(abs(radius), abs(tube if kind == "torus" else height), 1e-300)
    if kind == "torus":
        mesh = trimesh.creation.torus(major_radius=radius / scale, minor_radius=tube / scale,
                                      major_sections=segments, minor_sections=max(3, segments // 2))
        return _finish(_y_up(mesh.vertices * scale), mesh.faces, "torus", crease)
    if kind == "capsule":
        mesh = trimesh.creation.capsule(height=height / scale, radius=radius / scale, count=[segments, segments])
        return _finish(_y_up(mesh.vertices * scale), mesh.faces, "capsule", crease)
    raise ValueError(f"unknown primitive '{kind}' (choose from {', '.join(PRIMITIVES)})")


def _y_up(vertices: np.ndarray) -> np.ndarray:
    """trimesh builds round primitives around z; ours stand on y."""
    v = np.asarray(vertices, dtype=np.float64)
    return np.c_[v[:, 0], v[:, 2], -v[:, 1]]


class MeshFileError(Exception):
    """A mesh file could not be read (the message says why)."""


MAX_TRIANGLES = 32_000_000  # per file: more is refused before it is read


def check_mesh_claims(path: Path) -> None:
    """Refuse files whose headers claim more elements than the limit or than their size can hold
    (a tiny file claiming ten million faces must not make the loader allocate for them)."""
    size = path.stat().st_size
    suffix = path.suffix.lower()
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if suffix == ".stl" and not head[:5].lower() == b"solid" and len(head) >= 84:
        count = int.from_bytes(head[80:84], "little")
        if 84 + 50 * count != size:
            raise MeshFileError(f"{path.name}: binary STL claims {count} triangles, which needs {84 + 50 * count} "
                                f"bytes; the file has {size}")
        check_triangle_count(path, count)
    elif suffix == ".ply" and head.startswith(b"ply"):
        text = head.split(b"end_header", 1)[0].decode("latin-1")
        counts = {m.group(1): int(m.group(2)) for m in re.finditer(r"element\s+(\w+)\s+(\d+)", text)}
        binary = "binary" in text.split("\n", 2)[1] if "\n" in text else False
        vertices, faces = counts.get("vertex", 0), counts.get("face", 0)
        least = vertices * (12 if binary else 6) + faces * (13 if binary else 8)
        if least > size:
            raise MeshFileError(f"{path.name}: PLY header claims {vertices} vertices and {faces} faces, which need "
                                f"at least {least} bytes; the file has {size}")
        check_triangle_count(path, faces)
    elif suffix == ".off":
        numbers = re.findall(rb"\d+", head.split(b"\n", 2)[0][3:] or head.split(b"\n", 2)[1])[:2]
        if len(numbers) == 2:
            vertices, faces = int(numbers[0]), int(numbers[1])
            if vertices * 6 + faces * 8 > size:
                raise MeshFileError(f"{path.name}: OFF header claims {vertices} vertices and {faces} faces; "
                                    f"the file has only {size} bytes")
            check_triangle_count(path, faces)


def check_triangle_count(path: Path, triangles: int) -> None:
    if triangles > MAX_TRIANGLES:
        raise MeshFileError(f"{path.name}: {triangles} triangles is over the limit of {MAX_TRIANGLES} per file")


def read_mesh_file(path: Path, crease: float = CREASE_DEGREES) -> list[MeshData]:
    """All meshes of a file as trimesh reads it, node transforms applied (float64), with the
    file's normals and uvs where it has them (computed, crease-split, where it has none), base
    colour and base-colour texture; no cache (:func:`mre_graph.render.mesh_files.load_mesh_file`
    adds it and the checks before reading)."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
        # Scene.dump() would copy each mesh and drop the normals the file carried
        placed = [(loaded.geometry[name], np.asarray(matrix, np.float64))
                  for matrix, name in (loaded.graph[node] for node in loaded.graph.nodes_geometry)]
    except Exception as exc:
        raise MeshFileError(f"cannot load mesh {path}: {type(exc).__name__}: {exc}") from None
    out = [_from_trimesh(m, matrix, f"{path.name}:{i}", crease) for i, (m, matrix) in enumerate(placed)
           if isinstance(m, trimesh.Trimesh) and len(m.faces)]
    if not out:
        raise MeshFileError(f"no triangles in {path}")
    check_triangle_count(path, sum(len(m.faces) for m in out))
    if not all(np.all(np.isfinite(m.positions)) for m in out):
        raise MeshFileError(f"{path.name}: non-finite (NaN or infinite) vertex positions")
    return out


def file_normals(mesh) -> np.ndarray | None:
    """The vertex normals a loaded file carried (OBJ vn, PLY nx ny nz, glTF NORMAL), or None.
    trimesh keeps them in its cache; asking ``vertex_normals`` otherwise computes some."""
    if "vertex_normals" not in mesh._cache:
        return None
    normals = np.asarray(mesh.vertex_normals, np.float64)
    return normals if normals.shape == (len(mesh.vertices), 3) else None


def _from_trimesh(mesh, matrix: np.ndarray, name: str, crease: float) -> MeshData:
    positions = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) and (faces.min() < 0 or faces.max() >= len(positions)):
        raise MeshFileError(f"{name.rsplit(':', 1)[0]}: a face names vertex {int(faces.max())}, but the mesh has "
                            f"{len(positions)}")
    normals = file_normals(mesh)
    uv = getattr(mesh.visual, "uv", None)
    uv = np.asarray(uv, np.float64) if uv is not None and len(uv) == len(positions) else None
    colors = vertex_colors(mesh)
    # the node transform, applied here in float64 (normals by the inverse transpose)
    positions = positions @ matrix[:3, :3].T + matrix[:3, 3]
    if np.linalg.det(matrix[:3, :3]) < 0:  # a mirroring transform turns the winding over
        faces = faces[:, ::-1].copy()
    if normals is not None:
        normals = usable_normals(normals @ np.linalg.inv(matrix[:3, :3]), positions, faces)
        data = MeshData(positions, normals, uv if uv is not None else box_uvs(positions, normals), faces, name)
        data.colors = colors
    else:
        source, normals, split_faces = crease_normals(positions, faces, crease)
        uvs = uv[source] if uv is not None else box_uvs(positions[source], normals)
        data = MeshData(positions[source], normals, uvs, split_faces, name)
        data.colors = colors[source] if colors is not None else None
    material = getattr(mesh.visual, "material", None)
    if material is not None:
        factor = getattr(material, "baseColorFactor", None)
        if factor is not None:
            data.color = tuple(float(c) / (255.0 if np.asarray(factor).dtype == np.uint8 else 1.0) for c in factor)
        image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
        if image is not None:
            data.texture = np.asarray(image.convert("RGBA"), dtype=np.uint8)
        data.double_sided = bool(getattr(material, "doubleSided", False))
    return data


def uv_tangents(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-vertex tangent frames from the texture coordinates, where a file gives none (as
    MikkTSpace builds them, less its splits): each face's direction of +u and of +v, summed at its
    corners weighted by the corner angle, made orthogonal to the vertex normal; w is the sign that
    makes ``w * normal x tangent`` point along +v. A vertex without a usable +u (degenerate uvs)
    gets any direction orthogonal to its normal."""
    p, uv = np.asarray(positions, np.float64), np.asarray(uvs, np.float64)
    a, b, c = (faces[:, k] for k in range(3))
    e1, e2 = p[b] - p[a], p[c] - p[a]
    d1, d2 = uv[b] - uv[a], uv[c] - uv[a]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    inv = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1.0, det), 0.0)[:, None]
    du = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv  # dP/du of the face
    dv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv  # dP/dv
    tangent, bitangent = np.zeros_like(p), np.zeros_like(p)
    for k, (corner, x, y) in enumerate(((a, b, c), (b, c, a), (c, a, b))):
        u, v = p[x] - p[corner], p[y] - p[corner]
        cos = np.einsum("ij,ij->i", u, v) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
        angle = np.arccos(np.clip(cos, -1.0, 1.0))[:, None]
        np.add.at(tangent, corner, du * angle)
        np.add.at(bitangent, corner, dv * angle)
    n = np.asarray(normals, np.float64)
    t = tangent - n * np.einsum("ij,ij->i", tangent, n)[:, None]
    length = np.linalg.norm(t, axis=1)
    fallback = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    t = np.where((length > 1e-12)[:, None], t / np.maximum(length, 1e-300)[:, None], fallback)
    t /= np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    w = np.where(np.einsum("ij,ij->i", np.cross(n, t), bitangent) < 0.0, -1.0, 1.0)
    return np.c_[t, w]


def vertex_colors(mesh) -> np.ndarray | None:
    """A PLY's or OBJ's per-vertex colours as linear RGBA (n, 4), or None: files store them as
    8-bit sRGB (as viewers show them); the alpha is linear."""
    visual = mesh.visual
    if getattr(visual, "kind", None) != "vertex":
        return None
    stored = np.asarray(visual.vertex_colors)
    if stored.shape != (len(mesh.vertices), 4):
        return None
    rgba = stored.astype(np.float64) / 255.0
    rgba[:, :3] = srgb_to_linear(rgba[:, :3])
    return rgba


def usable_normals(normals: np.ndarray, positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals; zero-length or non-finite ones become the area-weighted mean of the
    faces around the vertex (+y where there is none) rather than NaN."""
    length = np.linalg.norm(normals, axis=1)
    bad = ~(np.isfinite(length) & (length > 1e-12))
    out = np.where(bad[:, None], 0.0, normals) / np.where(bad, 1.0, length)[:, None]
    if bad.any():
        fn, area = face_normals(positions, faces)
        smooth = np.zeros_like(positions)
        for k in range(3):
            np.add.at(smooth, faces[:, k], fn * area[:, None])
        size = np.linalg.norm(smooth, axis=1)
        smooth = np.where(size[:, None] > 1e-300, smooth / np.maximum(size, 1e-300)[:, None], [0.0, 1.0, 0.0])
        out[bad] = smooth[bad]
    return out
