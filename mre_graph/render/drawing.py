"""Drawing a scene's objects into a render target: in batches (:mod:`.batches`), or one instanced
draw per object.

Draws are relative to an ``origin`` (float64 world position: the camera for the front
pass, the light for shadow maps): instance transforms are uploaded as world minus origin,
and the caller's view matrix must map that space (``view @ translate(origin)``), so the
GPU's float32 only ever holds coordinates near the viewer.
"""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, Callable, Hashable, Mapping

import numpy as np

from ..gl.sample import Sample
from .batches import VERTEX_LAYOUT, ProgramFor, draw_batched, make_plan
from .scene import INSTANCE_FLOATS, MAP_SAMPLERS
from .transforms import translate

if TYPE_CHECKING:
    from ..context import EvalContext
    from ..gl.gpu import Cull, Program
    from ..gl.targets import RenderTarget
    from .scene import Material, Scene, SceneObject

INSTANCE_LAYOUT = ("4f 4f 4f 4f 3f 3f 3f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2")
WHITE = np.full((1, 1, 4), 255, np.uint8)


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


def material_uniforms(m: "Material") -> dict[str, Any]:
    """A material as the uniforms of the front-pass contract (``shaders/front.glsl``), and its
    material node's values of the shader's own uniforms."""
    return dict(tTex=m.tex_transform, cAmb=m.color, cSpc=m.specular, lPower=m.power, GI=m.gi,
                doubleSided=int(m.double_sided), cPbr=(m.metallic, m.roughness, m.occlusion, 0.0), cEmi=m.emissive,
                alphaCutoff=-1.0 if m.alpha_cutoff is None else m.alpha_cutoff, normalScale=m.normal_scale,
                **m.map_uniforms, **m.params)


def material_textures(ctx: "EvalContext", m: "Material", names: tuple[str, ...] | None = None) -> dict[str, Sample]:
    """A material's textures by uniform (``names``, default all: its maps and its material node's),
    sampled as its file says (else mip-mapped and repeating); a white texel where it has none (the
    drawing node keeps one)."""
    white = ctx.cached("white", lambda: ctx.image_texture(WHITE, srgb=False, mipmaps=False))
    out = {}
    for name in names or ("tex0", *MAP_SAMPLERS, *m.param_textures):
        texture = m.texture if name == "tex0" else m.param_textures.get(name, m.maps.get(name))
        if texture is None:
            out[name] = Sample(white, "nearest", "repeat")
            continue
        filter, wrap_s, wrap_t = m.samplers.get(name, ("mipmap", "repeat", "repeat"))
        out[name] = Sample(texture, filter, (wrap_s, wrap_t) if wrap_s != wrap_t else wrap_s)
    return out


def batching(ctx: "EvalContext") -> bool:
    """Whether scenes are drawn in batches: where the device has indirect multi-draws (OpenGL 4.3),
    unless ``MRE_BATCHING=0`` asks for one draw per object (to compare, or around a driver bug)."""
    return ctx.gpu.has_multi_draw and os.environ.get("MRE_BATCHING", "1").strip().lower() not in ("0", "off", "no")


def draw_scene(ctx: "EvalContext", target: "RenderTarget", scene: "Scene", program_for: "ProgramFor",
               uniforms: Mapping[str, Any], *, shader_of: Callable[["SceneObject"], Hashable] = lambda obj: None,
               textures_for: Callable[["SceneObject"], Mapping[str, Any]] | None = None,
               cull: "Cull | None" = None, origin=(0.0, 0.0, 0.0), clip: np.ndarray | None = None,
               plan_key: Hashable = None, slot: Hashable = "scene", clip_planes: int = 0,
               batchable: Callable[["SceneObject"], bool] | None = None) -> None:
    """Draw every object of ``scene`` into ``target``.

    ``program_for(key, batched)`` gives the program for the objects whose ``shader_of`` is ``key``
    (compiled with ``MRE_BATCHED`` when ``batched``); ``uniforms`` are the pass's, each object's
    material is added to them. ``cull`` overrides the materials' face culling (shadow maps draw
    every face); ``clip`` (world minus ``origin`` -> clip space) culls instances outside its
    frustum. ``plan_key`` names what else decides the programs (the batches are planned again
    when it or the scene changes); ``slot`` keeps the instance data of several passes of one node
    apart. Draws are batched where :func:`batching` holds, else one instanced draw per object;
    objects ``batchable`` refuses (meshes with vertex colours in the front pass) are drawn one by one."""
    origin = np.asarray(origin, np.float64)
    loose = scene.objects
    if batching(ctx):
        plan = ctx.cached(("batch-plan", scene.serial, cull, textures_for is not None, plan_key),
                          lambda: make_plan(ctx, scene, program_for, shader_of, textures_for is not None, cull,
                                            batchable))
        draw_batched(ctx, target, scene, plan, program_for, uniforms, textures_for, origin, clip, slot, clip_planes)
        loose = plan.loose
        ctx.note("draws", "batched" if not loose else f"batched, {len(loose)} object(s) one by one")
    else:
        ctx.note("draws", "per object")
    if loose is not scene.objects and loose:
        place = {id(obj): k for k, obj in enumerate(scene.objects)}
        places = [place[id(obj)] for obj in loose]
    else:
        places = None
    draw_objects(ctx, target, loose, lambda obj: program_for(shader_of(obj), False), uniforms, textures_for, cull,
                 origin, places)


def draw_objects(ctx: "EvalContext", target: "RenderTarget", objects, program_for: Callable[["SceneObject"], "Program"],
                 uniforms: Mapping[str, Any], textures_for, cull, origin: np.ndarray, places=None) -> None:
    """One instanced draw per object; instance buffers (relative to ``origin``) and vertex arrays are
    cached by the drawing node per place in the scene (and mesh and program)."""
    for k, obj in enumerate(objects):
        place = places[k] if places is not None else k
        program = program_for(obj)
        instances = instance_buffer(ctx, obj, origin, place)
        extra = [(buffer, layout, name) for buffer, layout, name in ((obj.mesh.cbo, "4f", "ColO"), (obj.mesh.tbo, "4f", "TanO"),
                                                                   (obj.mesh.ubo, "2f", "TexCd1O"))
                 if buffer is not None and name in program]  # vertex colours, tangents, uvs1: where the program reads them
        vao = ctx.cached(("vao", program.serial, obj.mesh.serial, place, obj.count), lambda: ctx.vertex_array(
            program, [(obj.mesh.vbo, *VERTEX_LAYOUT), (instances.buffer, *INSTANCE_LAYOUT), *extra], obj.mesh.ibo))
        ctx.draw(target, program, vao, dict(uniforms, **material_uniforms(obj.material)),
                 textures_for(obj) if textures_for else None, instances=obj.count, cull=cull or obj.material.cull)


def front_uniforms(ctx: "EvalContext", camera, light, shadow, aspect: float) -> dict:
    """Uniforms in camera-relative world space: the world translated so that the camera
    sits at the origin (composed in float64; ``worldOrigin`` is the camera position)."""
    origin = np.asarray(camera.position, np.float64)
    view = relative_view(camera.view, origin)
    common = {"tV": view, "tP": camera.projection(aspect), "tVI": np.linalg.inv(view),
              "camPos": (0.0, 0.0, 0.0), "worldOrigin": tuple(origin)}
    if light is not None:
        common.update({"lDir": tuple(light.direction), "lPos": tuple(np.asarray(light.position) - origin),
                       "lAtt": tuple(light.attenuation), "lCol": tuple(light.color),
                       "lAmb": tuple(light.ambient)})
    if shadow is not None:
        space = shadow.meta.get("shadow")
        if space is None:
            raise ctx.error("shadow", "this texture is not a shadow map: link a VSMShadowMap's moments "
                                      "(blurred or not)")
        common.update(space.uniforms(origin))
        common["vsmPrecision"] = 2.0 ** -10 if shadow.format.dtype == "f2" else 2.0 ** -23
        texels = space.face_size if space.kind == "cube" else shadow.size[0]
        common["vsmTexel"] = 2.0 / (texels * (1.0 if space.kind == "cube" else float(space.projection[0][0])))
        common["vsmFilterRadius"] = float(shadow.meta.get("filter_radius", 0.0))
    return common
