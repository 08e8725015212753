"""What a glTF file asks of its reader, from its JSON alone (no GL, no geometry decoded).

The engine reads glTF with its own reader (:mod:`mre_graph.render.gltf`): geometry with sparse
and quantized accessors, strips and fans, node transforms, base colour factors, base-colour
textures with their TEXCOORD set and KHR_texture_transform, doubleSided. :func:`inspect_gltf`
says what the rest means for one file before it is drawn: what stops it (an extension the
file requires that the engine does not draw, an image its materials use that is not there)
and what is ignored, as one short line for the whole file.
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

from .geometry import MeshFileError

GLTF_SUFFIXES = (".gltf", ".glb")
DRAWN_EXTENSIONS = ("KHR_texture_transform", "KHR_mesh_quantization", "KHR_materials_unlit",
                    "KHR_materials_emissive_strength")  # may be required


@dataclass
class GltfInfo:
    """Why the file cannot be drawn as it asks (``errors``) and what of it is ignored."""

    errors: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)

    def note(self, name: str) -> str | None:
        """One line for the file: what it uses that the engine ignores (None: nothing)."""
        return f"{name}: ignored: {', '.join(self.ignored)}" if self.ignored else None


def read_gltf_json(path: Path) -> dict:
    """The JSON of a .gltf file, or of a .glb's first chunk."""
    data = Path(path).read_bytes()
    if path.suffix.lower() == ".glb" or data[:4] == b"glTF":
        if len(data) < 20 or data[:4] != b"glTF":
            raise MeshFileError(f"{path.name}: not a binary glTF (no 'glTF' header)")
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != 0x4E4F534A or 20 + length > len(data):
            raise MeshFileError(f"{path.name}: binary glTF without a JSON chunk first")
        data = data[20:20 + length].rstrip(b"\0")  # some writers pad with zeros, not spaces (as the reader)
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise MeshFileError(f"{path.name}: the glTF JSON does not parse: {exc}") from None
    if not isinstance(doc, dict):
        raise MeshFileError(f"{path.name}: the glTF JSON is not an object")
    return doc


COMPRESSION_HINTS = {  # how to write a file without the extension
    "KHR_draco_mesh_compression": " (compressed geometry: export without Draco)",
    "EXT_meshopt_compression": " (compressed geometry: write it without meshopt compression, e.g. gltfpack without -c)",
}


def inspect_gltf(path: str | Path) -> GltfInfo:
    """What stops the file and what is ignored (see the module)."""
    path = Path(path)
    doc = read_gltf_json(path)
    info = GltfInfo()
    required = [e for e in _list(doc.get("extensionsRequired")) if isinstance(e, str)]
    for ext in (e for e in required if e not in DRAWN_EXTENSIONS):
        hint = COMPRESSION_HINTS.get(ext, "")
        info.errors.append(f"{path.name}: requires the glTF extension {ext}, which the engine does not read{hint}")
    info.errors += _missing_images(path, doc)
    info.ignored = _ignored(doc, required)
    return info


def check_gltf(path: str | Path) -> str | None:
    """Raise :class:`MeshFileError` for the first thing that stops the file; else return the
    file's one-line note of what is ignored (None: nothing)."""
    path = Path(path)
    info = inspect_gltf(path)
    if info.errors:
        raise MeshFileError(info.errors[0])
    return info.note(path.name)


def _list(value) -> list:
    return value if isinstance(value, list) else []


def _missing_images(path: Path, doc: dict) -> list[str]:
    images, textures = _list(doc.get("images")), _list(doc.get("textures"))
    errors = []
    for m, material in enumerate(_list(doc.get("materials"))):
        if not isinstance(material, dict):
            continue
        name = material.get("name") or f"#{m}"
        for ref in (slot.get("index") for slot in _texture_slots(material)):
            texture = textures[ref] if isinstance(ref, int) and 0 <= ref < len(textures) else None
            source = texture.get("source") if isinstance(texture, dict) else None
            image = images[source] if isinstance(source, int) and 0 <= source < len(images) else None
            uri = image.get("uri") if isinstance(image, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:") and not (path.parent / unquote(uri)).is_file():
                message = f"{path.name}: image '{uri}' of material '{name}' not found"
                if message not in errors:
                    errors.append(message)
    return errors


def _texture_slots(material: dict) -> list[dict]:
    """The texture references of a material ({"index": ..., "texCoord": ...}), every slot."""
    pbr = material.get("pbrMetallicRoughness") if isinstance(material.get("pbrMetallicRoughness"), dict) else {}
    slots = [pbr.get("baseColorTexture"), pbr.get("metallicRoughnessTexture"), material.get("normalTexture"),
             material.get("occlusionTexture"), material.get("emissiveTexture")]
    return [s for s in slots if isinstance(s, dict)]


def _own_coordinates(material: dict) -> bool:
    """Whether a material's textures read more than two TEXCOORD sets: the engine keeps two per
    mesh, its first texture's (base colour, metallic-roughness, occlusion, emissive, normal) and
    the first other one, and draws a third with the first (each texture's own
    KHR_texture_transform is drawn)."""
    pbr = material.get("pbrMetallicRoughness") if isinstance(material.get("pbrMetallicRoughness"), dict) else {}
    slots = [pbr.get("baseColorTexture"), pbr.get("metallicRoughnessTexture"), material.get("occlusionTexture"),
             material.get("emissiveTexture"), material.get("normalTexture")]

    def uv_set(slot: dict):
        ext = (slot.get("extensions") or {}).get("KHR_texture_transform")
        return ext.get("texCoord", slot.get("texCoord", 0)) if isinstance(ext, dict) else slot.get("texCoord", 0)
    return len({uv_set(slot) for slot in slots if isinstance(slot, dict)}) > 2


def _ignored(doc: dict, required: list[str]) -> list[str]:
    """Short names of what the file uses and the engine does not draw, in a fixed order."""
    materials = [m for m in _list(doc.get("materials")) if isinstance(m, dict)]
    found = []
    if any(m.get("alphaMode") == "BLEND" for m in materials):
        found.append("alphaMode BLEND (drawn as MASK at its alphaCutoff: no sorted transparency)")
    if any(_own_coordinates(m) for m in materials):
        found.append("textures on a third TEXCOORD set (drawn with the first texture's set)")
    primitives = [p for mesh in _list(doc.get("meshes")) if isinstance(mesh, dict)
                  for p in _list(mesh.get("primitives")) if isinstance(p, dict)]
    if any(p.get("mode", 4) in (0, 1, 2, 3) for p in primitives):
        found.append("points and lines primitives (not drawn)")
    if _list(doc.get("animations")):
        found.append("animations (drawn in the rest pose)")
    if _list(doc.get("skins")):
        found.append("skins (drawn in the rest pose)")
    used = [e for e in _list(doc.get("extensionsUsed")) if isinstance(e, str) and e not in required
            and e not in DRAWN_EXTENSIONS]
    found += [f"extension {e}" for e in used]
    return found
