"""Which raster draws a front pass, and the compute raster run end to end.

A FillFront-like pass asks :func:`raster_mode` whether to rasterise in compute shaders (the
device policy under ``auto``, with fallbacks to the hardware draws noted in the stats) and,
if so, :func:`rasterise_scene` for its targets: visibility buffer, each material's resolve,
the depth texture. The pass itself stays a thin node: pins, shaders, uniforms.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

import numpy as np

from ..errors import Code, ShaderError
from ..gl.context import choose_raster
from ..gl.sample import Sample
from .drawing import instance_buffer
from .visbuffer import compile_raster, groups_for_grid, plan_draws, rasterise, resolve

if TYPE_CHECKING:
    from ..context import EvalContext
    from ..gl.textures import Texture


# ``raster: auto`` rasterises in compute only for scenes of at most this many objects, as measured
# when the compute raster still issued a setup and a resolve dispatch per object (now: one setup
# for every object, one resolve per material group; the limit waits for a GPU to measure it
# again). FillFront at 1080p on the H100 (commit d06e53b), compute (atomic64) over hardware:
# 1 mesh of 1M triangles 0.34x, the demo scene 0.77x, 8 boxes 0.87x, 32 boxes 1.19x, 128 boxes
# 2.6x (a linear fit crosses 1.0 near 20 objects).
COMPUTE_MAX_OBJECTS = 16


def raster_mode(ctx: "EvalContext", raster: str, visibility: str, shaders: Iterable[str],
                resolve_defines: dict, objects: int = 1, cutouts: bool = False,
                vertex_colors: bool = False, normal_maps: bool = False, second_uvs: bool = False) -> str | None:
    """The compute raster's visibility path (``atomic64`` or ``two_pass``) when the pass runs in
    compute shaders, None for the hardware draws; notes ``raster`` (and ``visibility`` or
    ``raster_fallback``) in the stats. Under ``raster: auto`` a scene of more than
    ``COMPUTE_MAX_OBJECTS`` objects, or a material or raster stage that does not compile, falls
    back to the draws; under ``raster: compute`` a compile failure is an error. Alpha-masked
    materials (``cutouts``) are cut out by the hardware raster only (a compute resolve cannot
    discard): ``auto`` draws them, ``compute`` is an error; so are meshes with vertex colours,
    normal-mapped ones and ones whose maps read a second uv set (``vertex_colors``,
    ``normal_maps``, ``second_uvs``: the resolve reads positions, normals and one uv set only)."""
    chosen = pick_raster(ctx, raster)
    for needed, error, note in (
            (cutouts, "cannot cut out alpha-masked materials (glTF alphaMode MASK or BLEND, alpha_cutoff)",
             "alpha-masked materials: the hardware draws cut them out"),
            (vertex_colors, "does not draw vertex colours (glTF COLOR_0)",
             "vertex colours: the hardware draws them"),
            (normal_maps, "does not draw normal maps", "normal maps: the hardware draws them"),
            (second_uvs, "does not draw a second uv set (glTF textures on another TEXCOORD_n)",
             "a second uv set: the hardware draws it")):
        if chosen == "compute" and needed:
            if raster == "compute":
                raise ctx.error("raster", f"the compute raster {error}: use raster: hardware or auto")
            ctx.note("raster_fallback", note)
            chosen = "hardware"
    if chosen == "compute" and raster == "auto" and objects > COMPUTE_MAX_OBJECTS:
        ctx.note("raster_fallback", f"{objects} objects: the hardware draws batch them (compute raster: at most "
                                    f"{COMPUTE_MAX_OBJECTS} under auto)")
        chosen = "hardware"
    if chosen == "compute":
        forced = raster == "compute"
        failure = resolve_failure(ctx, shaders, resolve_defines, forced)
        mode = pick_visibility(ctx, visibility)
        if failure is None:
            mode, failure = compile_stages(ctx, mode, auto_mode=visibility == "auto", forced=forced)
        if failure is None:
            ctx.note("raster", "compute")
            ctx.note("visibility", mode)
            return mode
        ctx.note("raster_fallback", failure)
    ctx.note("raster", "hardware")
    return None


def pick_raster(ctx: "EvalContext", raster: str) -> str:
    """The raster a FillFront-like pass uses: ``auto`` asks the device policy (compute where it was
    measured faster); ``compute`` needs compute shaders."""
    device = ctx.device
    if raster == "auto":
        return choose_raster(device.renderer, device.version_code)
    if raster == "compute" and not device.has_compute:
        raise ctx.error("raster", f"the compute raster needs OpenGL 4.3 compute shaders; this device has "
                                  f"{device.version_code // 100}.{device.version_code % 100 // 10}",
                        code=Code.DEVICE_LIMIT)
    return raster


def pick_visibility(ctx: "EvalContext", visibility: str) -> str:
    """The compute raster's visibility path: 64-bit atomics where the device has them."""
    has64 = ctx.device.has_int64_atomics
    if visibility == "atomic64" and not has64:
        raise ctx.error("visibility", "atomic64 needs 64-bit atomics (GL_NV_shader_atomic_int64), which this "
                                      "device lacks: use two_pass (or auto)", code=Code.DEVICE_LIMIT)
    if visibility == "auto":
        return "atomic64" if has64 else "two_pass"
    return visibility


def compile_stages(ctx: "EvalContext", mode: str, auto_mode: bool, forced: bool) -> tuple[str, str | None]:
    """Compile the raster stages for a visibility path: (the path, why none compiles or None).
    Under ``visibility: auto`` a 64-bit path that does not compile falls back to two passes;
    under ``raster: auto`` a raster that does not compile falls back to the draws."""
    try:
        compile_raster(ctx, mode)
        return mode, None
    except ShaderError as exc:
        if auto_mode and mode == "atomic64":
            ctx.note("visibility_fallback", f"atomic64: {exc.diagnostics[0].message}")
            return compile_stages(ctx, "two_pass", False, forced)
        if forced:
            raise
        return mode, f"{mode} raster: {exc.diagnostics[0].message}"


def resolve_failure(ctx: "EvalContext", shaders: Iterable[str], defines: dict, forced: bool) -> str | None:
    """Why some material shader cannot run in the compute resolve (None: all can). A forced
    compute raster raises the compile error itself."""
    for name in dict.fromkeys(shaders):
        try:
            ctx.compute_program(f"{name}.glsl", defines)
        except ShaderError as exc:
            if forced:
                raise
            return f"{name}: {exc.diagnostics[0].message}"
    return None


def rasterise_scene(ctx: "EvalContext", scene, camera, targets: dict, view, projection, background, mode: str,
                    material_for) -> dict:
    """The compute raster: visibility buffer, then each material's resolve; outputs as the draws'."""
    w, h = ctx.size
    origin = np.asarray(camera.position, np.float64)
    buffers = {obj.serial: instance_buffer(ctx, obj, origin, place).buffer
               for place, obj in enumerate(scene.objects)}
    try:
        draws = plan_draws(scene.objects, buffers)
    except ValueError as exc:
        raise ctx.error("scene", str(exc)) from None
    vis = rasterise(ctx, draws, (w, h), view, projection, mode)
    outputs = {name: ctx.texture((w, h), fmt, encoding) for name, (fmt, encoding) in targets.items()}
    if outputs:
        target = ctx.render_target(list(outputs.values()))
        target.clear((0.0, 0.0, 0.0, 0.0))
        if "color" in outputs:
            target.clear(background, only=outputs["color"])
        images = {i: tex for i, tex in enumerate(outputs.values())}  # the MRE_LOC_* bindings
        resolve(ctx, vis, images, material_for)
    if ctx.wants("depth"):
        outputs["depth"] = depth_texture(ctx, vis)
    return outputs


def rasterise_back(ctx: "EvalContext", scene, camera, view, projection, mode: str, position_format: str,
                   material_for) -> "Texture":
    """The nearest back face's view-space position per pixel (0 where there is none), by the
    compute raster: every object with its front faces culled, then a position-only resolve of
    ``material_for(obj)`` (FillFront's ``back``, as its hardware path draws it)."""
    w, h = ctx.size
    origin = np.asarray(camera.position, np.float64)
    buffers = {obj.serial: instance_buffer(ctx, obj, origin, place).buffer
               for place, obj in enumerate(scene.objects)}
    vis = rasterise(ctx, plan_draws(scene.objects, buffers, cull="front"), (w, h), view, projection, mode)
    back = ctx.texture((w, h), position_format, "data")
    ctx.render_target([back]).clear((0.0, 0.0, 0.0, 0.0))
    resolve(ctx, vis, {0: back}, material_for)
    return back


def depth_texture(ctx: "EvalContext", vis) -> "Texture":
    """The visibility buffer's depth as a DEPTH32F texture (one compute pass, one draw)."""
    w, h = vis.size
    image = ctx.texture((w, h), "r32f", "data")
    try:
        ctx.compute("visbuffer_depth.glsl", groups_for_grid((w, h), 8), buffers={0: vis.vis},
                    images={0: (image, "write")}, uniforms={"mre_size": (w, h)})
        depth = ctx.texture((w, h), "depth32f", "data")
        target = ctx.render_target([], depth)
        target.clear(depth=1.0)
        program = ctx.program(vertex="visbuffer_depth.glsl", fragment="visbuffer_depth.glsl")
        vao = ctx.cached(("depth-vao", program.serial), lambda: ctx.vertex_array(
            program, [], ctx.buffer(np.arange(3, dtype=np.uint32))))
        ctx.draw(target, program, vao, {}, {"depthImage": Sample(image, "nearest")}, cull="none")
    finally:
        image.release()
    return depth
