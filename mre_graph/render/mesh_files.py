"""Mesh files as nodes load them: checked before reading, read once, kept in the mesh cache.
glTF goes through the engine's own reader (:mod:`mre_graph.render.gltf`), every other format
through trimesh."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .geometry import (CREASE_DEGREES, MeshData, MeshFileError, PbrParams, box_uvs, check_mesh_claims,
                       check_triangle_count, crease_normals, read_mesh_file, usable_normals, uv_tangents)
from .gltf import CLAMP_TO_EDGE, MIRRORED_REPEAT, REPEAT, GltfPrimitive, read_gltf
from .gltf_info import GLTF_SUFFIXES, check_gltf
from .mesh_cache import cached_meshes


def load_mesh_file(path: str | Path, crease: float = CREASE_DEGREES) -> list[MeshData]:
    """All meshes of a file (glTF/GLB, OBJ, PLY, STL, OFF), node transforms applied (float64),
    with the file's vertex normals and uvs where it has them, base colour and base-colour
    texture. Normals are computed (crease-split at ``crease`` degrees) only for meshes whose
    file carries none. The result is kept in the user's mesh cache
    (:mod:`mre_graph.render.mesh_cache`), so loading the file again is fast."""
    path = Path(path)
    if not path.is_file():
        raise MeshFileError(f"file not found: {path}")
    check_mesh_claims(path)
    if path.suffix.lower() in GLTF_SUFFIXES:
        check_gltf(path)  # what stops the file, before it is read
        return cached_meshes(path, crease, lambda: read_gltf_meshes(path, crease))
    return cached_meshes(path, crease, lambda: read_mesh_file(path, crease))


def read_gltf_meshes(path: Path, crease: float = CREASE_DEGREES) -> list[MeshData]:
    """The primitives of a glTF file as meshes (no cache): positions and normals in world space,
    the uvs its first texture reads (the base colour's where it has one: its TEXCOORD set, its
    KHR_texture_transform applied, turned to the engine's bottom-up v) and how each other map's
    follow from them, base colour factor and texture, doubleSided, unlit, and the
    metallic-roughness part (factors, maps, emissive)."""
    primitives = [p for p in read_gltf(path).primitives if len(p.faces)]
    if not primitives:
        raise MeshFileError(f"no triangles in {path}")
    check_triangle_count(path, sum(len(p.faces) for p in primitives))
    if not all(np.all(np.isfinite(p.positions)) for p in primitives):
        raise MeshFileError(f"{path.name}: non-finite (NaN or infinite) vertex positions")
    return [_mesh(p, crease) for p in primitives]


def _mesh(p: GltfPrimitive, crease: float) -> MeshData:
    material = p.material
    slots = {"tex0": material.base_color_texture, "texMetalRough": material.metallic_roughness_texture,
             "texOcclusion": material.occlusion_texture, "texEmissive": material.emissive_texture,
             "texNormal": material.normal_texture}
    slots = {name: ref for name, ref in slots.items() if ref is not None}
    lead = next(iter(slots.values()), None)  # the texture whose coordinates the mesh carries as uvs
    uv = _texture_uvs(p, lead)
    # the first texture on another TEXCOORD set (the file has it): that set is the mesh's uvs1
    second = next((ref for ref in slots.values() if uv is not None and ref.tex_coord != lead.tex_coord
                   and ref.tex_coord < len(p.uvs)), None)
    uv1 = p.uvs[second.tex_coord] @ FLIP_V[:2, :2].T + FLIP_V[:2, 2] if second is not None else None
    if p.normals is not None:
        normals = usable_normals(p.normals, p.positions, p.faces)
        data = MeshData(p.positions, normals, uv if uv is not None else box_uvs(p.positions, normals), p.faces, p.name)
        data.colors, data.uvs1, tangents = p.colors, uv1, p.tangents
    else:  # the spec asks for flat normals; the engine's crease split gives them at edges sharper than crease
        source, normals, faces = crease_normals(p.positions, p.faces, crease)
        uvs = uv[source] if uv is not None else box_uvs(p.positions[source], normals)
        data = MeshData(p.positions[source], normals, uvs, faces, p.name)
        data.colors = p.colors[source] if p.colors is not None else None
        data.uvs1 = uv1[source] if uv1 is not None else None
        tangents = None  # the file's, if any, belong to its own (smooth) normals: made anew below
    # a primitive without a material has the spec's default one (white, metallic 1, roughness 1);
    # the object's pins override either
    data.color = tuple(float(c) for c in material.base_color)
    texture = material.base_color_texture
    data.texture = texture.image if texture is not None else None
    data.double_sided = material.double_sided
    data.unlit = material.unlit
    if not material.unlit:
        data.pbr = _pbr(material)
    if lead is not None and uv is not None:
        data.map_uvs = {name: m for name, ref in slots.items() if (m := _map_uv(lead, second, ref)) is not None}
    if not material.unlit and data.pbr.normal_map is not None:  # the file's tangents, else frames from its uvs
        data.tangents = tangents if tangents is not None else uv_tangents(
            data.positions, data.normals, _map_coordinates(data, "texNormal"), data.faces)
    if material.alpha_mode != "OPAQUE":  # BLEND is drawn as MASK at its cutoff (no sorted transparency)
        data.alpha_cutoff = float(material.alpha_cutoff)
    data.samplers = {name: _sampler(ref) for name, ref in slots.items()}
    return data


def _map_uv(lead, second, ref) -> tuple[float, ...] | None:
    """How a texture's coordinates follow from the mesh's: (set, the 2x3 affine rows), set 0 from
    its uvs (the ``lead`` texture's: FLIP_V @ ref.transform @ lead.transform^-1 @ FLIP_V), set 1
    from its uvs1 (the ``second`` texture's set as stored: FLIP_V @ ref.transform @ FLIP_V); None
    where they are the uvs themselves. A texture on a third set, or beside a lead whose transform
    squashes the uvs flat, keeps the uvs (the file's note names a third set)."""
    if second is not None and ref.tex_coord == second.tex_coord:
        m = FLIP_V @ ref.transform @ FLIP_V
        return (1.0, *(float(v) for v in m[:2].ravel()))
    if ref.tex_coord != lead.tex_coord or np.array_equal(ref.transform, lead.transform):
        return None
    if abs(np.linalg.det(lead.transform[:2, :2])) < 1e-12:
        return None
    m = FLIP_V @ ref.transform @ np.linalg.inv(lead.transform) @ FLIP_V
    return (0.0, *(float(v) for v in m[:2].ravel()))


def _map_coordinates(data: MeshData, name: str) -> np.ndarray:
    """The (n, 2) coordinates a mesh's texture ``name`` reads (its map_uvs applied)."""
    entry = data.map_uvs.get(name)
    if entry is None:
        return data.uvs
    m = np.asarray(entry[1:], np.float64).reshape(2, 3)
    return (data.uvs1 if entry[0] else data.uvs) @ m[:, :2].T + m[:, 2]


WRAPS = {REPEAT: "repeat", CLAMP_TO_EDGE: "clamp", MIRRORED_REPEAT: "mirror"}
NEAREST, NEAREST_MIPMAP_NEAREST, NEAREST_MIPMAP_LINEAR, LINEAR = 9728, 9984, 9986, 9729


def _sampler(ref) -> tuple[str, str, str]:
    """A glTF sampler as (filter, wrap s, wrap t): nearest where both filters pick the nearest
    texel (pixel art); else minification linear where it uses no mipmaps, mip-mapped otherwise,
    and magnification by the nearest texel where magFilter says so."""
    if ref.mag_filter == NEAREST and ref.min_filter in (NEAREST, NEAREST_MIPMAP_NEAREST, NEAREST_MIPMAP_LINEAR):
        return "nearest", WRAPS[ref.wrap_s], WRAPS[ref.wrap_t]
    filter = "linear" if ref.min_filter in (NEAREST, LINEAR) else "mipmap"
    if ref.mag_filter == NEAREST:
        filter += "-magnify-nearest"
    return filter, WRAPS[ref.wrap_s], WRAPS[ref.wrap_t]


def _pbr(material) -> PbrParams:
    """A glTF material's metallic-roughness part (where its maps' coordinates differ from the
    mesh's, ``MeshData.map_uvs`` says how)."""
    def pixels(ref):
        return ref.image if ref is not None else None
    return PbrParams(material.metallic, material.roughness, material.occlusion_strength,
                     tuple(float(c) for c in material.emissive), pixels(material.metallic_roughness_texture),
                     pixels(material.occlusion_texture), pixels(material.emissive_texture),
                     pixels(material.normal_texture), float(material.normal_scale))


FLIP_V = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 1.0]])  # glTF's uv <-> the engine's (its own inverse)


def _texture_uvs(p: GltfPrimitive, texture) -> np.ndarray | None:
    """A texture's coordinates (its set, its transform applied) in the engine's convention (v up),
    or the first set without one."""
    index = texture.tex_coord if texture is not None else 0
    if index >= len(p.uvs):
        return None
    uv = p.uvs[index]
    if texture is not None:
        uv = uv @ texture.transform[:2, :2].T + texture.transform[:2, 2]  # glTF's uv space, top-left origin
    return np.c_[uv[:, 0], 1.0 - uv[:, 1]]
