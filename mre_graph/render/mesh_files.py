"""Mesh files as nodes load them: checked before reading, read once, kept in the mesh cache."""
from __future__ import annotations

from pathlib import Path

from .geometry import CREASE_DEGREES, MeshData, MeshFileError, check_mesh_claims, read_mesh_file
from .gltf_info import GLTF_SUFFIXES, check_gltf
from .mesh_cache import cached_meshes


def load_mesh_file(path: str | Path, crease: float = CREASE_DEGREES) -> list[MeshData]:
    """All meshes of a file trimesh reads (glTF/GLB, OBJ, PLY, STL, OFF), node transforms
    applied (float64), with the file's vertex normals and uvs where it has them, base colour
    and base-colour texture. Normals are computed (crease-split at ``crease`` degrees) only
    for meshes whose file carries none. The result is kept in the user's mesh cache
    (:mod:`mre_graph.render.mesh_cache`), so loading the file again is fast."""
    path = Path(path)
    if not path.is_file():
        raise MeshFileError(f"file not found: {path}")
    check_mesh_claims(path)
    if path.suffix.lower() in GLTF_SUFFIXES:
        check_gltf(path)  # what stops the file, before trimesh reads it without a word
    return cached_meshes(path, crease, lambda: read_mesh_file(path, crease))
