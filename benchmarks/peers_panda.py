"""Panda3D worker for bench_peers.py: the scene file under CommonFilters, driven over stdin.

    DISPLAY=:N python benchmarks/peers_panda.py SCENE.npz WxH

Needs an X display (Xvfb): Panda3D's filters are Cg shaders, which its headless EGL
display cannot run; through GLX (`load-display pandagl`) they run. The window is an
offscreen buffer, or a window on the display where no buffer can be made.

The scene is drawn white and unlit (shader generator on, so that the AO filter gets its
normal bitplane), so the frame the AO filter leaves is the AO factor itself. MRE's y-up
world sits under a root node that turns it z-up; the camera gets the same turn on both
sides (C W C^-1), the same vertical field of view, aspect and near/far.

One JSON command a line on stdin, one JSON reply a line on stdout:
  {"cmd": "info"}                              -> renderer, version, window kind
  {"cmd": "coverage", "out": PATH}             -> no filter, black background: the drawn pixels
                                                  (uint8 0/1, top row first) saved to PATH (.npy)
  {"cmd": "ao", "settings": [{...}], "out": P} -> one frame per setAmbientOcclusion setting; the
                                                  8-bit red channels (n, h, w), top row first, to P
  {"cmd": "time", "filter": "none"|"ao"|"bloom", "params": {...}, "repeats": N, "warmup": K}
                                               -> {"wall": [ms], "gpu": [ms]}: each frame by wall
                                                  clock between glFinish calls, and by a
                                                  GL_TIME_ELAPSED query around it
  {"cmd": "quit"}
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from peers_scene import Y_UP_TO_Z_UP, PeerScene, horizontal_fov, load_scene


def open_base(width: int, height: int):
    from panda3d.core import loadPrcFileData

    loadPrcFileData("peers", f"load-display pandagl\nwin-size {width} {height}\naudio-library-name null\n"
                             "sync-video false\ntextures-power-2 none\nframebuffer-multisample false\n"
                             "notify-level warning\ndefault-directnotify-level warning\n")
    from direct.showbase.ShowBase import ShowBase

    base = ShowBase(windowType="none")
    for kind in ("offscreen", "onscreen"):
        if base.openDefaultWindow(type=kind, size=(width, height)):
            pipe = base.pipe.getType().getName()
            if pipe != "glxGraphicsPipe":  # no X display: Panda3D falls back to EGL, where Cg does not compile
                raise RuntimeError(f"Panda3D opened {pipe}, not GLX: its Cg filters need an X display")
            return base, kind
    raise RuntimeError("Panda3D could not open an offscreen buffer or a window on this display")


def panda_matrix(m: np.ndarray):
    """A Panda3D LMatrix4 (row vectors) of a column-vector 4x4 matrix."""
    from panda3d.core import LMatrix4

    return LMatrix4(*np.asarray(m, np.float64).T.ravel())


def geom_node(positions: np.ndarray, normals: np.ndarray, faces: np.ndarray):
    from panda3d.core import Geom, GeomEnums, GeomNode, GeomTriangles, GeomVertexData, GeomVertexFormat

    data = GeomVertexData("mesh", GeomVertexFormat.getV3n3(), Geom.UHStatic)
    data.uncleanSetNumRows(len(positions))
    interleaved = np.hstack([positions, normals]).astype(np.float32)
    memoryview(data.modifyArray(0)).cast("B")[:] = interleaved.tobytes()
    triangles = GeomTriangles(Geom.UHStatic)
    triangles.setIndexType(GeomEnums.NT_uint32)
    indices = triangles.modifyVertices()
    indices.uncleanSetNumRows(faces.size)
    memoryview(indices).cast("B")[:] = np.ascontiguousarray(faces, np.uint32).tobytes()
    geom = Geom(data)
    geom.addPrimitive(triangles)
    node = GeomNode("mesh")
    node.addGeom(geom)
    return node


def build(base, peer: PeerScene, width: int, height: int) -> None:
    from panda3d.core import NodePath

    world = base.render.attachNewNode("mre-world")
    world.setMat(panda_matrix(Y_UP_TO_Z_UP))
    for i, o in enumerate(peer.objects):
        mesh = NodePath(geom_node(o.positions, o.normals, o.faces))
        for k, transform in enumerate(o.transforms):
            instance = world.attachNewNode(f"object{i}-{k}")
            instance.setMat(panda_matrix(transform))
            mesh.instanceTo(instance)
    world.setLightOff(1)
    world.setColor(1, 1, 1, 1, 1)
    base.render.setShaderAuto()
    base.setBackgroundColor(0, 0, 0, 1)
    base.disableMouse()
    base.camera.setMat(panda_matrix(Y_UP_TO_Z_UP @ peer.camera_world @ np.linalg.inv(Y_UP_TO_Z_UP)))
    lens = base.camLens
    lens.setFov(horizontal_fov(peer.fov_y, width, height), peer.fov_y)
    lens.setNearFar(peer.near, peer.far)


class Worker:
    def __init__(self, scene_file: Path, width: int, height: int):
        from direct.filter.CommonFilters import CommonFilters

        self.width, self.height = width, height
        self.base, self.window_kind = open_base(width, height)
        build(self.base, load_scene(scene_file), width, height)
        self.filters = CommonFilters(self.base.win, self.base.cam)
        self.active = "none"
        self.frame()
        from OpenGL import GL  # the context Panda3D left current (single-threaded pipeline)

        self.gl = GL
        self.query = int(np.ravel(GL.glGenQueries(1))[0])

    def frame(self) -> None:
        self.base.graphicsEngine.renderFrame()

    def set_filter(self, name: str, params: dict) -> None:
        if name != self.active:
            if self.active == "ao":
                self.filters.delAmbientOcclusion()
            elif self.active == "bloom":
                self.filters.delBloom()
        if name == "ao":
            ok = self.filters.setAmbientOcclusion(**params)
        elif name == "bloom":
            ok = self.filters.setBloom(**params)
        else:
            ok = True
        if ok is False:
            raise RuntimeError(f"CommonFilters refused the {name} filter (no shader support?)")
        self.active = name

    def red(self) -> np.ndarray:
        """The window's 8-bit red channel, top row first."""
        tex = self.base.win.getScreenshot()
        rgba = np.frombuffer(bytes(tex.getRamImageAs("RGBA")), np.uint8).reshape(tex.getYSize(), tex.getXSize(), 4)
        return rgba[::-1, :, 0].copy()

    def info(self, _cmd) -> dict:
        gsg = self.base.win.getGsg()
        return {"renderer": gsg.getDriverRenderer(), "version": gsg.getDriverVersion(), "vendor": gsg.getDriverVendor(),
                "window": self.window_kind}

    def coverage(self, cmd) -> dict:
        self.set_filter("none", {})
        self.frame()
        np.save(cmd["out"], (self.red() > 0).astype(np.uint8))
        return {"out": cmd["out"]}

    def ao(self, cmd) -> dict:
        images = []
        for params in cmd["settings"]:
            self.set_filter("ao", params)
            self.frame()
            images.append(self.red())
        np.save(cmd["out"], np.stack(images))
        return {"out": cmd["out"], "count": len(images)}

    def time(self, cmd) -> dict:
        gl = self.gl
        self.set_filter(cmd["filter"], cmd.get("params", {}))
        wall, gpu = [], []
        for i in range(cmd.get("warmup", 2) + cmd["repeats"]):
            gl.glFinish()
            t0 = time.perf_counter()
            gl.glBeginQuery(gl.GL_TIME_ELAPSED, self.query)
            self.frame()
            gl.glEndQuery(gl.GL_TIME_ELAPSED)
            gl.glFinish()
            elapsed = (time.perf_counter() - t0) * 1e3
            if i >= cmd.get("warmup", 2):
                wall.append(elapsed)
                gpu.append(int(gl.glGetQueryObjectuiv(self.query, gl.GL_QUERY_RESULT)) / 1e6)  # ns; 32 bits hold 4 s
        return {"wall": wall, "gpu": gpu}


def main() -> None:
    scene_file, size = Path(sys.argv[1]), sys.argv[2]
    width, height = (int(v) for v in size.split("x"))
    reply = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # whatever Panda3D prints goes to stderr; stdout carries only the replies
    worker = Worker(scene_file, width, height)
    reply.write(json.dumps({"ready": True}) + "\n")
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd["cmd"] == "quit":
            break
        try:
            result = getattr(worker, cmd["cmd"])(cmd)
        except Exception as exc:  # reported to the driver, which notes it in the table
            result = {"error": f"{type(exc).__name__}: {exc}"}
        reply.write(json.dumps(result) + "\n")


if __name__ == "__main__":
    main()
