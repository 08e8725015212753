"""pyrender worker for bench_peers.py: times OffscreenRenderer on a scene file, prints JSON.

    PYOPENGL_PLATFORM=egl python benchmarks/peers_pyrender.py SCENE.npz WxH REPEATS WARMUP

Runs in its own process (pyrender makes and owns its EGL context). Every render() call is
timed by wall clock; it always includes the read-back: colour renders into a 4x MSAA
framebuffer, resolves it and reads colour and depth back; DEPTH_ONLY reads depth back.
Prints one JSON line: {"color": [ms...], "depth": [ms...], "renderer": "..."}.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from peers_scene import PeerScene, load_scene

np.infty = np.inf  # pyrender 0.1.45 still uses the NumPy 1 name
import pyrender  # noqa: E402


def light_pose(direction: np.ndarray) -> np.ndarray:
    """A pose whose -z axis points along ``direction`` (pyrender lights shine down -z)."""
    z = -np.asarray(direction, np.float64) / np.linalg.norm(direction)
    x = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, np.cross(z, x), z
    return pose


def build(peer: PeerScene, width: int, height: int) -> pyrender.Scene:
    scene = pyrender.Scene(ambient_light=[0.1, 0.1, 0.1], bg_color=[0.45, 0.6, 0.95, 1.0])
    for o in peer.objects:
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=o.color, metallicFactor=0.0, roughnessFactor=0.8)
        primitive = pyrender.Primitive(positions=o.positions, normals=o.normals, indices=o.faces, material=material,
                                       poses=o.transforms)
        scene.add(pyrender.Mesh([primitive]))
    camera = pyrender.PerspectiveCamera(yfov=np.radians(peer.fov_y), znear=peer.near, zfar=peer.far,
                                        aspectRatio=width / height)
    scene.add(camera, pose=peer.camera_world)
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=light_pose(peer.light_direction))
    return scene


def time_renders(renderer, scene, flags, repeats: int, warmup: int) -> list[float]:
    times = []
    for i in range(warmup + repeats):
        t0 = time.perf_counter()
        renderer.render(scene, flags=flags)
        if i >= warmup:
            times.append((time.perf_counter() - t0) * 1e3)
    return times


def main() -> None:
    scene_file, size, repeats, warmup = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    width, height = (int(v) for v in size.split("x"))
    scene = build(load_scene(scene_file), width, height)
    renderer = pyrender.OffscreenRenderer(width, height)
    out = {"color": time_renders(renderer, scene, pyrender.RenderFlags.NONE, repeats, warmup),
           "depth": time_renders(renderer, scene, pyrender.RenderFlags.DEPTH_ONLY, repeats, warmup)}
    from OpenGL import GL
    out["renderer"] = GL.glGetString(GL.GL_RENDERER).decode()
    renderer.delete()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
