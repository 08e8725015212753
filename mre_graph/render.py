"""Drawing scene objects: VAOs per (program, object), per-object state, shadow-space values."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import moderngl
import numpy as np

from .gl.gpu import set_uniforms
from .scene import Scene, SceneObject

INSTANCE_LAYOUT = ("4f 4f 4f 4f 3f 3f 3f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2")


@dataclass(frozen=True)
class ShadowSpace:
    """How a shadow map was rendered: world -> light view -> clip, and the linear depth range.

    Stored depth is d = (z - near) / (far - near), with z the distance along the light's
    view axis (orthographic) or from the light (perspective).
    """

    view: np.ndarray
    projection: np.ndarray
    near: float
    far: float
    kind: str  # orthographic | perspective

    def uniforms(self) -> dict[str, Any]:
        return {"tLV": self.view, "tLP": self.projection, "lightKind": 0 if self.kind == "orthographic" else 1,
                "depthNear": float(self.near), "depthFar": float(self.far)}

    def depth(self, points_world: np.ndarray) -> np.ndarray:
        """The stored depth of world points (float64, for tests and tools)."""
        v = points_world @ self.view[:3, :3].T + self.view[:3, 3]
        z = -v[..., 2] if self.kind == "orthographic" else np.linalg.norm(v, axis=-1)
        return (z - self.near) / (self.far - self.near)


class SceneDrawer:
    """Draws a scene's objects, one instanced draw each; VAOs live while the scene does."""

    def __init__(self) -> None:
        self._vaos: dict[tuple[int, int], moderngl.VertexArray] = {}
        self._scene: Scene | None = None

    def draw(self, gl: moderngl.Context, scene: Scene, program_for: Callable[[SceneObject], Any],
             uniforms_for: Callable[[SceneObject], dict], bind_for: Callable[[SceneObject], None] | None = None,
             cull: str | None = None) -> None:
        """``cull`` overrides the materials' culling (shadow maps draw every face)."""
        if self._scene is not scene:
            self.release()
            self._scene = scene
        for obj in scene.objects:
            program = program_for(obj)
            set_uniforms(program, uniforms_for(obj))
            if bind_for is not None:
                bind_for(obj)
            mode = cull or obj.material.cull
            if mode == "none":
                gl.disable(moderngl.CULL_FACE)
            else:
                gl.enable(moderngl.CULL_FACE)
                gl.cull_face = mode
            self._vao(gl, program, obj).render(moderngl.TRIANGLES, instances=obj.count)
        gl.disable(moderngl.CULL_FACE)

    def _vao(self, gl: moderngl.Context, program, obj: SceneObject) -> moderngl.VertexArray:
        key = (program.glo, id(obj))
        vao = self._vaos.get(key)
        if vao is None:
            vao = gl.vertex_array(program, [(obj.mesh.vbo, "3f 3f 2f", "PosO", "NormO", "TexCdO"),
                                            (obj.instances, *INSTANCE_LAYOUT)],
                                  index_buffer=obj.mesh.ibo, index_element_size=4, skip_errors=True)
            self._vaos[key] = vao
        return vao

    def release(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
        self._scene = None
