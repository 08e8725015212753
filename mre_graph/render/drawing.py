"""Drawing a scene's objects into a render target, one instanced draw per object."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Mapping

if TYPE_CHECKING:
    from ..context import EvalContext
    from ..gl.gpu import Cull, Program
    from ..gl.targets import RenderTarget
    from .scene import Scene, SceneObject

VERTEX_LAYOUT = ("3f 3f 2f", "PosO", "NormO", "TexCdO")
INSTANCE_LAYOUT = ("4f 4f 4f 4f 3f 3f 3f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2")


def draw_scene(ctx: "EvalContext", target: "RenderTarget", scene: "Scene",
               program_for: Callable[["SceneObject"], "Program"],
               uniforms_for: Callable[["SceneObject"], Mapping[str, Any]],
               textures_for: Callable[["SceneObject"], Mapping[str, Any]] | None = None,
               cull: "Cull | None" = None) -> None:
    """Draw every object with its program; ``cull`` overrides the materials' culling (shadow
    maps draw every face). Vertex arrays are cached per (program, object)."""
    for obj in scene.objects:
        program = program_for(obj)
        vao = ctx.cached(("vao", program.serial, obj.serial), lambda: ctx.vertex_array(
            program, [(obj.mesh.vbo, *VERTEX_LAYOUT), (obj.instances, *INSTANCE_LAYOUT)], obj.mesh.ibo))
        ctx.draw(target, program, vao, uniforms_for(obj), textures_for(obj) if textures_for else None,
                 instances=obj.count, cull=cull or obj.material.cull)
