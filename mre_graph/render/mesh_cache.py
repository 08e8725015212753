"""A user-level cache of prepared mesh files: what :func:`load_mesh_file` made of a file
(parsed, transformed, crease normals computed), stored as one ``.npz`` per key so another
process loading the same file with the same crease skips trimesh and the normals.

The key is a sha256 of the file's content and of the files it references (a ``.gltf``'s
buffers and images, an ``.obj``'s ``.mtl`` files and their textures), the crease angle, the
file's name (mesh names derive from it) and the code that prepares meshes. The cache only
ever speeds a load up: an unusable entry is rebuilt, an unwritable folder is skipped silently.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import re
from pathlib import Path
from typing import Callable
from urllib.parse import unquote

import numpy as np

from ..files import remove_stale_temps, temp_path
from . import geometry
from .geometry import MeshData, PbrParams

LOADERS = ("geometry.py", "gltf.py", "mesh_files.py")  # the sources that prepare an entry (in this folder)
FORMAT_VERSION = 6  # bump when the stored layout or the preparation of meshes changes
DEFAULT_MAX_BYTES = 4 << 30
CHUNK = 1 << 20
_OFF = {"", "off", "0", "none"}
_ENTRY = re.compile(r"^[0-9a-f]{64}\.npz$")
_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]+)", re.M)
_MTL_TEXTURE = re.compile(rb"^[ \t]*(?:map_kd|map_ka|map_bump|bump|norm)[ \t]+([^\r\n]+)", re.M | re.I)


def cache_dir() -> Path | None:
    """The cache folder: ``MRE_CACHE_DIR`` (``off``, ``0``, ``none`` or empty: no cache, None),
    else ``$XDG_CACHE_HOME/mre/meshes``, else ``~/.cache/mre/meshes``."""
    value = os.environ.get("MRE_CACHE_DIR")
    if value is not None:
        return None if value.strip().lower() in _OFF else Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "mre" / "meshes"


def max_bytes() -> int:
    """The folder's size bound: ``MRE_CACHE_MAX_BYTES`` (bytes), default 4 GiB."""
    try:
        return int(os.environ["MRE_CACHE_MAX_BYTES"])
    except (KeyError, ValueError):
        return DEFAULT_MAX_BYTES


def cached_meshes(path: Path, crease: float, build: Callable[[], list[MeshData]]) -> list[MeshData]:
    """The meshes of ``path`` from the cache when a valid entry exists, else ``build()``'s,
    stored for next time. Errors of ``build`` pass through; the cache's own never do."""
    folder = cache_dir()
    key = _key_or_none(Path(path), crease) if folder is not None else None
    if key is None:
        return build()
    entry = folder / f"{key}.npz"
    meshes = _read(entry)
    if meshes is not None:
        with contextlib.suppress(OSError):
            os.utime(entry)  # recently used: evicted last
        return meshes
    meshes = build()
    if _key_or_none(Path(path), crease) == key:  # not edited while it was being read
        _store(entry, meshes)
    return meshes


def entry_key(path: Path, crease: float) -> str:
    """The hex sha256 naming ``path``'s entry (raises OSError when the file cannot be read)."""
    h = hashlib.sha256()
    for part in (f"mre-mesh-cache {FORMAT_VERSION}", _code_version(), repr(float(crease)), path.name):
        h.update(part.encode() + b"\0")
    _hash_file(h, path)
    for name, ref in _references(path):
        h.update(b"ref\0" + name.encode("utf-8", "surrogateescape") + b"\0")
        if ref.is_file():
            _hash_file(h, ref)
        else:
            h.update(b"missing\0")
    return h.hexdigest()


def _key_or_none(path: Path, crease: float) -> str | None:
    try:
        return entry_key(path, crease)
    except Exception:
        return None


@functools.cache
def _code_version() -> str:
    """trimesh's version and the loaders' sources (the trimesh path, the glTF reader and what
    turns its primitives into meshes): changing any invalidates every entry."""
    from importlib import metadata

    try:
        trimesh = metadata.version("trimesh")
    except metadata.PackageNotFoundError:
        trimesh = "?"
    h = hashlib.sha256()
    for source in LOADERS:  # read beside this module, not imported (mesh_files imports this one)
        try:
            h.update(Path(geometry.__file__).with_name(source).read_bytes())
        except OSError:
            h.update(b"?")
    return f"trimesh {trimesh} loaders {h.hexdigest()}"


def _hash_file(h, path: Path) -> None:
    h.update(b"size\0" + str(path.stat().st_size).encode() + b"\0")
    with open(path, "rb") as fh:
        while chunk := fh.read(CHUNK):
            h.update(chunk)


def _references(path: Path) -> list[tuple[str, Path]]:
    """Files ``path`` refers to, as (name as written, path): a ``.gltf``'s relative buffer and
    image uris, an ``.obj``'s ``mtllib`` files and their texture maps. Never raises."""
    try:
        suffix = path.suffix.lower()
        if suffix == ".gltf":
            return _gltf_references(path)
        if suffix == ".obj":
            out = []
            for name, mtl in _line_references(path, _MTLLIB):
                out.append((name, mtl))
                if mtl.is_file():
                    out.extend(_line_references(mtl, _MTL_TEXTURE, last_token=True))
            return out
    except Exception:
        pass
    return []


def _gltf_references(path: Path) -> list[tuple[str, Path]]:
    data = json.loads(path.read_bytes())
    out = []
    for group in ("buffers", "images"):
        items = data.get(group) if isinstance(data, dict) else None
        for item in items if isinstance(items, list) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:") and "://" not in uri:
                out.append((uri, path.parent / unquote(uri)))
    return out


def _line_references(path: Path, pattern: re.Pattern, last_token: bool = False) -> list[tuple[str, Path]]:
    """Names matched by ``pattern`` in a text file read in chunks (an OBJ can be large)."""
    found, tail = [], b""
    with open(path, "rb") as fh:
        while chunk := fh.read(CHUNK):
            text, _, tail = (tail + chunk).rpartition(b"\n")
            found += pattern.findall(text)
    found += pattern.findall(tail)
    out = []
    for raw in found:
        name = raw.decode("utf-8", "surrogateescape").strip()
        if last_token and name.startswith("-"):  # options (-s 1 1 1 file.png): the file is last
            name = name.split()[-1]
        if name:
            out.append((name, path.parent / name))
    return out


def _read(entry: Path) -> list[MeshData] | None:
    """The entry's meshes, or None: absent, or unusable (then deleted, to be stored again)."""
    try:
        with np.load(entry, allow_pickle=False) as data:
            if int(data["version"]) != FORMAT_VERSION:
                raise ValueError("foreign entry")
            return [_mesh(data, i) for i in range(int(data["count"]))]
    except FileNotFoundError:
        return None
    except Exception:
        with contextlib.suppress(OSError):
            os.unlink(entry)
        return None


def _mesh(data, i: int) -> MeshData:
    positions, normals = data[f"m{i}_positions"], data[f"m{i}_normals"]
    uvs, faces = data[f"m{i}_uvs"], data[f"m{i}_faces"]
    n = len(positions)
    if not (positions.shape == (n, 3) and normals.shape == (n, 3) and uvs.shape == (n, 2)
            and faces.ndim == 2 and faces.shape[1] == 3 and np.issubdtype(faces.dtype, np.integer)
            and (not faces.size or (faces.min() >= 0 and faces.max() < n))):
        raise ValueError("mismatched arrays")
    mesh = MeshData(positions, normals, uvs, faces.astype(np.int64, copy=False), str(data[f"m{i}_name"][()]))
    if f"m{i}_color" in data:
        color = data[f"m{i}_color"]
        if color.ndim != 1:
            raise ValueError("bad colour")
        mesh.color = tuple(float(c) for c in color)
    if f"m{i}_texture" in data:
        texture = data[f"m{i}_texture"]
        if texture.ndim != 3 or texture.shape[2] != 4 or texture.dtype != np.uint8:
            raise ValueError("bad texture")
        mesh.texture = texture
    mesh.double_sided = bool(data[f"m{i}_double_sided"]) if f"m{i}_double_sided" in data else False
    mesh.unlit = bool(data[f"m{i}_unlit"]) if f"m{i}_unlit" in data else False
    if f"m{i}_pbr" in data:
        factors = data[f"m{i}_pbr"]
        if factors.shape != (7,):
            raise ValueError("bad material factors")
        maps = {}
        for name in PbrParams.MAPS:
            if f"m{i}_{name}" in data:
                pixels = data[f"m{i}_{name}"]
                if pixels.ndim != 3 or pixels.shape[2] != 4 or pixels.dtype != np.uint8:
                    raise ValueError("bad material map")
                maps[name] = pixels
        mesh.pbr = PbrParams.of_factors(factors, **maps)
    if f"m{i}_tangents" in data:
        tangents = data[f"m{i}_tangents"]
        if tangents.shape != (n, 4):
            raise ValueError("bad tangents")
        mesh.tangents = tangents
    if f"m{i}_uvs1" in data:
        uvs1 = data[f"m{i}_uvs1"]
        if uvs1.shape != (n, 2):
            raise ValueError("bad second uv set")
        mesh.uvs1 = uvs1
    if f"m{i}_colors" in data:
        colors = data[f"m{i}_colors"]
        if colors.shape != (n, 4):
            raise ValueError("bad vertex colours")
        mesh.colors = colors
    if f"m{i}_alpha_cutoff" in data:
        mesh.alpha_cutoff = float(data[f"m{i}_alpha_cutoff"])
    if f"m{i}_samplers" in data:
        samplers = json.loads(str(data[f"m{i}_samplers"]))
        if not isinstance(samplers, dict) or not all(isinstance(v, list) and len(v) == 3 for v in samplers.values()):
            raise ValueError("bad samplers")
        mesh.samplers = {k: tuple(str(x) for x in v) for k, v in samplers.items()}
    if f"m{i}_map_uvs" in data:
        map_uvs = json.loads(str(data[f"m{i}_map_uvs"]))
        if not isinstance(map_uvs, dict) or not all(isinstance(v, list) and len(v) == 7 for v in map_uvs.values()):
            raise ValueError("bad map coordinates")
        mesh.map_uvs = {k: tuple(float(x) for x in v) for k, v in map_uvs.items()}
    return mesh


def _store(entry: Path, meshes: list[MeshData]) -> None:
    """Write the entry atomically, then keep the folder under its bound; silently skipped
    when the folder cannot be made or written."""
    arrays: dict[str, np.ndarray] = {"version": np.array(FORMAT_VERSION), "count": np.array(len(meshes))}
    for i, m in enumerate(meshes):
        arrays.update({f"m{i}_positions": m.positions, f"m{i}_normals": m.normals, f"m{i}_uvs": m.uvs,
                       f"m{i}_faces": m.faces, f"m{i}_name": np.array(str(m.name))})
        if m.color is not None:
            arrays[f"m{i}_color"] = np.asarray(m.color, np.float64)
        if m.texture is not None:
            arrays[f"m{i}_texture"] = m.texture
        if m.double_sided:
            arrays[f"m{i}_double_sided"] = np.array(True)
        if m.unlit:
            arrays[f"m{i}_unlit"] = np.array(True)
        if m.samplers:
            arrays[f"m{i}_samplers"] = np.array(json.dumps(m.samplers))
        if m.map_uvs:
            arrays[f"m{i}_map_uvs"] = np.array(json.dumps(m.map_uvs))
        if m.tangents is not None:
            arrays[f"m{i}_tangents"] = np.asarray(m.tangents, np.float64)
        if m.colors is not None:
            arrays[f"m{i}_colors"] = np.asarray(m.colors, np.float64)
        if m.uvs1 is not None:
            arrays[f"m{i}_uvs1"] = np.asarray(m.uvs1, np.float64)
        if m.alpha_cutoff is not None:
            arrays[f"m{i}_alpha_cutoff"] = np.array(m.alpha_cutoff, np.float64)
        if m.pbr is not None:
            arrays[f"m{i}_pbr"] = m.pbr.factors
            for name in PbrParams.MAPS:
                if getattr(m.pbr, name) is not None:
                    arrays[f"m{i}_{name}"] = getattr(m.pbr, name)
    tmp = None
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(entry.parent)
        tmp = temp_path(entry)
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, entry)
    except Exception:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        return
    _evict(entry.parent, max_bytes())


def _evict(folder: Path, bound: int) -> None:
    """Delete the least recently used entries until the folder's entries total under ``bound``."""
    entries = []
    with contextlib.suppress(OSError):
        for item in os.scandir(folder):
            if _ENTRY.match(item.name):
                with contextlib.suppress(OSError):
                    stat = item.stat(follow_symlinks=False)
                    entries.append((stat.st_mtime_ns, stat.st_size, item.path))
    total = sum(size for _, size, _ in entries)
    for _, size, item_path in sorted(entries):
        if total <= bound:
            break
        with contextlib.suppress(OSError):
            os.unlink(item_path)
        total -= size
