"""One scene for every peer renderer: MRE's scene and camera written to an .npz, read back
by the pyrender and Panda3D workers (benchmarks/peers_pyrender.py, peers_panda.py).

No GL and no MRE import on the reading side (the workers run in their own processes).
Every object keeps MRE's indexed object-space mesh (positions, normals, faces) and its
instance transforms (column-vector convention, object -> world, y up), so each peer draws
exactly the triangles and normals FillFront draws, instanced as FillFront instances them.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

# MRE is y-up, Panda3D z-up (both right-handed): (x, y, z) -> (x, -z, y), a rotation.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0, 0.0],
                         [0.0, 0.0, -1.0, 0.0],
                         [0.0, 1.0, 0.0, 0.0],
                         [0.0, 0.0, 0.0, 1.0]])


@dataclass
class PeerObject:
    positions: np.ndarray  # (n, 3) float32, object space
    normals: np.ndarray  # (n, 3) float32
    faces: np.ndarray  # (m, 3) uint32, counter-clockwise seen from outside
    transforms: np.ndarray  # (k, 4, 4) float64, object -> world (column vectors)
    color: np.ndarray  # (4,) linear RGBA


@dataclass
class PeerScene:
    objects: list[PeerObject]
    camera_world: np.ndarray  # (4, 4) camera -> world; the camera looks down its -z, y up
    fov_y: float  # degrees
    near: float
    far: float
    light_direction: np.ndarray  # (3,) the way the light travels (world)

    @property
    def triangles(self) -> int:
        return int(sum(len(o.faces) * len(o.transforms) for o in self.objects))


def export_scene(scene, camera, path: Path, light_direction=(-0.4, -1.0, -0.5)) -> PeerScene:
    """Write an MRE Scene value and Camera value to ``path`` (.npz); return what was written."""
    objects = [PeerObject(o.mesh.data.positions.astype(np.float32), o.mesh.data.normals.astype(np.float32),
                          o.mesh.data.faces.astype(np.uint32), np.asarray(o.transforms, np.float64),
                          np.asarray(o.material.color, np.float64)) for o in scene.objects]
    peer = PeerScene(objects, np.asarray(camera.world, np.float64), float(camera.fov), float(camera.near),
                     float(camera.far), np.asarray(light_direction, np.float64))
    arrays = {"camera_world": peer.camera_world, "lens": np.array([peer.fov_y, peer.near, peer.far]),
              "light_direction": peer.light_direction}
    for i, o in enumerate(objects):
        arrays.update({f"o{i}_positions": o.positions, f"o{i}_normals": o.normals, f"o{i}_faces": o.faces,
                       f"o{i}_transforms": o.transforms, f"o{i}_color": o.color})
    np.savez(path, count=len(objects), **arrays)
    return peer


def load_scene(path: Path) -> PeerScene:
    with np.load(path) as f:
        objects = [PeerObject(f[f"o{i}_positions"], f[f"o{i}_normals"], f[f"o{i}_faces"], f[f"o{i}_transforms"],
                              f[f"o{i}_color"]) for i in range(int(f["count"]))]
        fov, near, far = (float(v) for v in f["lens"])
        return PeerScene(objects, f["camera_world"], fov, near, far, f["light_direction"])


def horizontal_fov(fov_y: float, width: int, height: int) -> float:
    """The horizontal field of view (degrees) of a vertical one at an image's aspect."""
    return float(np.degrees(2 * np.arctan(np.tan(np.radians(fov_y) / 2) * width / height)))
