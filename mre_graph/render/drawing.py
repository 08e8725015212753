"""Drawing a scene's objects into a render target, one instanced draw per object.

Draws are relative to an ``origin`` (float64 world position: the camera for the front
pass, the light for shadow maps): instance transforms are uploaded as world minus origin,
and the caller's view matrix must map that space (``view @ translate(origin)``), so the
GPU's float32 only ever holds coordinates near the viewer.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from .scene import INSTANCE_FLOATS
from .transforms import translate

if TYPE_CHECKING:
    from ..context import EvalContext
    from ..gl.gpu import Cull, Program
    from ..gl.targets import RenderTarget
    from .scene import Scene, SceneObject

VERTEX_LAYOUT = ("3f 3f 2f", "PosO", "NormO", "TexCdO")
INSTANCE_LAYOUT = ("4f 4f 4f 4f 3f 3f 3f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2")


class InstanceBuffer:
    """The per-instance attributes of the object at one place of a scene, relative to an origin:
    rewritten when another object (a re-run scene node's) takes the place, or the origin moves."""

    def __init__(self, buffer) -> None:
        self.buffer = buffer
        self.serial: int | None = None
        self.origin: np.ndarray | None = None

    def update(self, obj: "SceneObject", origin: np.ndarray) -> None:
        if self.serial != obj.serial or self.origin is None or not np.array_equal(self.origin, origin):
            self.buffer.write(obj.instance_rows(origin).tobytes())
            self.serial, self.origin = obj.serial, origin.copy()


def instance_buffer(ctx: "EvalContext", obj: "SceneObject", origin: np.ndarray, place: int) -> InstanceBuffer:
    """The instance buffer of the scene's ``place``-th object relative to ``origin``, cached by the
    drawing node by place and instance count: a scene node that runs again (new objects, the same
    meshes) reuses buffers and vertex arrays instead of making them anew."""
    instances = ctx.cached(("instances", place, obj.count),
                           lambda: InstanceBuffer(ctx.buffer(bytes(obj.count * 4 * INSTANCE_FLOATS))))
    instances.update(obj, origin)
    return instances


def relative_view(view: np.ndarray, origin) -> np.ndarray:
    """A world -> view matrix for coordinates given relative to ``origin`` (float64)."""
    return np.asarray(view, np.float64) @ translate(np.asarray(origin, np.float64))


def draw_scene(ctx: "EvalContext", target: "RenderTarget", scene: "Scene",
               program_for: Callable[["SceneObject"], "Program"],
               uniforms_for: Callable[["SceneObject"], Mapping[str, Any]],
               textures_for: Callable[["SceneObject"], Mapping[str, Any]] | None = None,
               cull: "Cull | None" = None, origin=(0.0, 0.0, 0.0)) -> None:
    """Draw every object with its program; ``cull`` overrides the materials' culling (shadow
    maps draw every face). Instance buffers (relative to ``origin``) and vertex arrays are
    cached by the drawing node per place in the scene (and mesh and program)."""
    origin = np.asarray(origin, np.float64)
    for place, obj in enumerate(scene.objects):
        program = program_for(obj)
        instances = instance_buffer(ctx, obj, origin, place)
        vao = ctx.cached(("vao", program.serial, obj.mesh.serial, place, obj.count), lambda: ctx.vertex_array(
            program, [(obj.mesh.vbo, *VERTEX_LAYOUT), (instances.buffer, *INSTANCE_LAYOUT)], obj.mesh.ibo))
        ctx.draw(target, program, vao, uniforms_for(obj), textures_for(obj) if textures_for else None,
                 instances=obj.count, cull=cull or obj.material.cull)
