"""Write patches/material_study.glb, the PBR example model that patches/pbr.yaml renders.

The file is exported by trimesh's glTF writer (not by MRE), so the example also checks that a
file from another exporter comes out as authored: two rows of spheres sweeping roughness
(gold metal, red plastic), a floor whose metallic-roughness map alternates polished and matte
tiles, a glowing sphere (emissive, bloomed by Glare), and a double-sided panel whose
base-colour alpha cuts holes in it (alphaMode MASK), casting a cut-out shadow. The exporter
writes emissive factors up to 1; the glow's KHR_materials_emissive_strength is added after it.

    python examples/material_study.py [OUT.glb]
"""
from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image
from trimesh.visual import TextureVisuals
from trimesh.visual.material import PBRMaterial

OUT = Path(__file__).resolve().parents[1] / "patches" / "material_study.glb"


def _sphere(radius: float, material: PBRMaterial, at) -> trimesh.Trimesh:
    mesh = trimesh.creation.uv_sphere(radius=radius, count=[32, 24])
    uv = np.c_[np.arctan2(mesh.vertices[:, 2], mesh.vertices[:, 0]) / (2 * np.pi) + 0.5,
               np.arccos(np.clip(mesh.vertices[:, 1] / radius, -1, 1)) / np.pi]
    mesh.visual = TextureVisuals(uv=uv, material=material)
    mesh.apply_translation(at)
    return mesh


def _quad(width: float, height: float, material: PBRMaterial, repeat: float = 1.0) -> trimesh.Trimesh:
    """A quad in the xz plane facing +y, uv 0..repeat."""
    w, h = width / 2, height / 2
    vertices = np.array([[-w, 0, -h], [w, 0, -h], [w, 0, h], [-w, 0, h]], float)
    faces = np.array([[0, 2, 1], [0, 3, 2]])
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.visual = TextureVisuals(uv=np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * repeat, material=material)
    return mesh


def floor_maps(tiles: int = 8, texels: int = 4) -> tuple[Image.Image, Image.Image]:
    """A warm/cool checker (base colour) and its metallic-roughness map: polished (roughness 0.15)
    on one colour, matte (0.85) on the other; no metal."""
    ij = np.indices((tiles * texels, tiles * texels)) // texels
    checker = (ij[0] + ij[1]) % 2 == 0
    base = np.where(checker[..., None], [200, 190, 170], [90, 100, 115]).astype(np.uint8)
    mr = np.zeros(checker.shape + (3,), np.uint8)
    mr[..., 1] = np.where(checker, 38, 217)  # G: roughness
    return Image.fromarray(base), Image.fromarray(mr)


def panel_texture(size: int = 64) -> Image.Image:
    """Leaf-green with round holes (alpha 0) on a grid: what alphaMode MASK cuts out."""
    y, x = (np.indices((size, size)) + 0.5) / size * 4
    holes = (x % 1 - 0.5) ** 2 + (y % 1 - 0.5) ** 2 < 0.3 ** 2
    rgba = np.zeros((size, size, 4), np.uint8)
    rgba[..., :3] = (60, 150, 70)
    rgba[..., 3] = np.where(holes, 0, 255)
    return Image.fromarray(rgba, "RGBA")


def build() -> trimesh.Scene:
    scene = trimesh.Scene()
    base, mr = floor_maps()
    scene.add_geometry(_quad(10, 10, PBRMaterial(baseColorTexture=base, metallicRoughnessTexture=mr,
                                                 metallicFactor=1.0, roughnessFactor=1.0), repeat=1.0),
                       node_name="floor")
    for k, roughness in enumerate(np.linspace(0.08, 0.9, 5)):
        x = -2.4 + 1.2 * k
        gold = PBRMaterial(baseColorFactor=[1.0, 0.78, 0.34, 1.0], metallicFactor=1.0, roughnessFactor=float(roughness))
        plastic = PBRMaterial(baseColorFactor=[0.75, 0.08, 0.06, 1.0], metallicFactor=0.0,
                              roughnessFactor=float(roughness))
        scene.add_geometry(_sphere(0.45, gold, [x, 0.45, -0.8]), node_name=f"gold_{k}")
        scene.add_geometry(_sphere(0.45, plastic, [x, 0.45, 0.6]), node_name=f"plastic_{k}")
    glow = PBRMaterial(baseColorFactor=[0.1, 0.1, 0.1, 1.0], metallicFactor=0.0, roughnessFactor=0.5,
                       emissiveFactor=[1.0, 0.55, 0.2])
    scene.add_geometry(_sphere(0.3, glow, [3.3, 0.3, 0.0]), node_name="glow")
    panel = _quad(2.4, 1.6, PBRMaterial(baseColorTexture=panel_texture(), metallicFactor=0.0, roughnessFactor=0.7,
                                        alphaMode="MASK", alphaCutoff=0.5, doubleSided=True))
    panel.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # stand it up
    panel.apply_translation([-1.0, 0.8, -2.3])
    scene.add_geometry(panel, node_name="panel")
    return scene


def with_emissive_strength(glb: bytes, strength: float) -> bytes:
    """The GLB with KHR_materials_emissive_strength on its emissive materials (JSON chunk rewritten)."""
    json_length = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + json_length])
    for material in doc.get("materials", []):
        if any(material.get("emissiveFactor", [0, 0, 0])):
            material.setdefault("extensions", {})["KHR_materials_emissive_strength"] = {"emissiveStrength": strength}
    doc.setdefault("extensionsUsed", []).append("KHR_materials_emissive_strength")
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    rest = glb[20 + json_length:]
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + rest
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else OUT
    out.write_bytes(with_emissive_strength(trimesh.exchange.gltf.export_glb(build()), 6.0))
    print(f"wrote {out} ({out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
