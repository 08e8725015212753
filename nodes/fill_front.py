"""FillFront: the MRT front pass (colour, view-space position, normal + GI flag, depth)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, Sample
from mre_graph.checks import check_shader, unknown_shader_message
from mre_graph.errors import ShaderError
from mre_graph.gl.context import choose_raster
from mre_graph.render import visbuffer
from mre_graph.render.drawing import draw_scene, instance_buffer, material_uniforms, relative_view

WHITE = np.full((1, 1, 4), 255, np.uint8)

LIGHT_UNIFORMS = {"lDir": "directional", "lPos": "point"}


class FillFront(Node):
    """Draws the scene with the camera into three render targets at once (MRT).

    color: linear HDR RGBA16F, the background colour where nothing is drawn.
    position: view-space xyz (RGBA32F, or RGBA16F when asked), w = 1 on geometry;
    (0, 0, 0, 0) on the background. normal: view-space unit normal (RGBA16F),
    alpha = the object's GI flag; (0, 0, 0, 0) on the background. depth: the
    depth buffer (DEPTH32F, window depth in [0, 1], 1 on the background).
    Objects use their material's shader, else ``shader``: any ``NAME.glsl`` on
    the shader path that follows the contract in ``shaders/front.glsl``.
    ``*_MRT_VSM`` shaders read the ``shadow`` map (a blurred VSMShadowMap); when
    no object's shader does, the shadow map is not rendered at all. Draws are
    camera-relative (model-view composed in float64): material shaders see world space
    translated so that the camera sits at the origin (``worldOrigin`` holds where it is).

    ``raster: compute`` rasterises in compute shaders into a visibility buffer (depth and
    triangle id per pixel) and runs each material's fragment code in a compute resolve over
    the pixels its object shows: the same coverage rule and outputs as the hardware draw, and
    faster where the graphics pipeline is the bottleneck (data-centre GPUs; ``auto`` picks it
    where a benchmark measured it faster: the H100). A material using fragment-only features is drawn by the hardware raster under
    ``auto`` (``--stats`` notes which raster ran and why).
    """

    category = "Render"
    scene = Input("scene", doc="what to draw")
    camera = Input("camera", doc="the view; projection aspect = render size")
    light = Input("light", None, doc="the light Phong shaders use")
    shadow = Input("texture", None, lazy=True, doc="VSM moments (a VSMShadowMap, blurred) for *_VSM shaders")
    shader = Input("string", "PhongDirectional_MRT", doc="MRT shader for objects whose material names none")
    background = Input("color", (0.0, 0.0, 0.0, 1.0), doc="colour where nothing is drawn")
    position_format = Input("enum", "rgba32f", choices=("rgba32f", "rgba16f"),
                            doc="precision of the position buffer")
    min_variance = Input("float", 1e-9, min=0.0, max=1.0,
                         doc="VSM: variance floor in normalised depth squared (a floor for the storage "
                             "precision is added)")
    bleed_reduction = Input("float", 0.3, min=0.0, max=0.99,
                            doc="VSM: visibility below this is cut to 0 (light-bleeding reduction)")
    shadow_strength = Input("float", 1.0, min=0.0, max=1.0, doc="VSM: 0 ignores the shadow")
    shadow_color = Input("color", (0.0, 0.0, 0.0, 1.0), doc="VSM: what direct light turns into in shadow")
    raster = Input("enum", "auto", choices=("auto", "hardware", "compute"),
                   doc="hardware: draws; compute: a visibility buffer rasterised in compute shaders; "
                       "auto: compute where it was measured faster (H100), hardware elsewhere")
    visibility = Input("enum", "auto", choices=("auto", "atomic64", "two_pass"),
                       doc="compute raster: one 64-bit atomic per pixel (needs GL_NV_shader_atomic_int64) "
                           "or two passes of 32-bit atomics; auto: 64-bit where the device has it")
    color = Output("texture", doc="linear HDR colour")
    position = Output("texture", doc="view-space position, w = 1 on geometry")
    normal = Output("texture", doc="view-space normal, alpha = GI flag")
    depth = Output("texture", doc="depth buffer")
    back = Output("texture", doc="view-space position of the nearest back face (w = 1 where there is one): with "
                                 "the position buffer it tells how thick the visible solid is (SSAO's thickness)")

    @classmethod
    def check(cls, values, env):
        """The default MRT shader named in ``shader`` exists."""
        return [f for i, name in enumerate(values.get("shader", ())) for f in check_shader("shader", name, env, (i,))]

    def needs(self, ctx, inputs):
        """The shadow map only when some object's shader samples it."""
        default = inputs["shader"][0]
        names = {o.material.shader or default for scene in inputs["scene"] for o in scene.objects}
        defines = self._defines(ctx, inputs["position_format"][0])[1]
        return {"shadow"} if any("shadowMap" in self._program(ctx, n, defines) for n in names) else set()

    @staticmethod
    def _defines(ctx, position_format: str) -> tuple[dict, dict]:
        """The wanted colour targets {name: (format, encoding)} and their location defines."""
        targets = {"color": ("rgba16f", "linear"), "position": (position_format, "data"),
                   "normal": ("rgba16f", "data")}
        wanted = {k: v for k, v in targets.items() if ctx.wants(k)}
        return wanted, {f"MRE_LOC_{name.upper()}": i for i, name in enumerate(wanted)}

    def evaluate(self, ctx, scene, camera, light, shadow, shader, background, position_format,
                 min_variance, bleed_reduction, shadow_strength, shadow_color, raster, visibility):
        w, h = ctx.size
        targets, defines = self._defines(ctx, position_format)
        common = self._common_uniforms(ctx, camera, light, shadow, w / h)
        common.update(vsmMinVariance=min_variance, vsmBleed=bleed_reduction, shadowStrength=shadow_strength,
                      shadowColor=tuple(shadow_color[:3]))
        shadow_sample = {"shadowMap": Sample(shadow, "linear")} if shadow is not None else {}
        white = ctx.cached("white", lambda: ctx.image_texture(WHITE, srgb=False, mipmaps=False))

        def program_for(name, batched=False):
            program = self._program(ctx, name, dict(defines, MRE_BATCHED=1) if batched else defines)
            self._check_inputs(ctx, program, name, light, shadow)
            return program

        def uniforms_for(obj):
            return dict(common, **material_uniforms(obj.material))

        def textures_for(obj):
            texture = obj.material.texture
            tex0 = Sample(texture, "mipmap", "repeat") if texture is not None else Sample(white, "nearest", "repeat")
            return {"tex0": tex0, **shadow_sample}

        chosen = self._raster(ctx, raster)
        if chosen == "compute":
            resolve_defines = dict(defines, MRE_RESOLVE=1, MRE_FRAGMENT=1, MRE_POSITION_FORMAT=position_format)
            forced = raster == "compute"
            failure = self._resolve_failure(ctx, scene, shader, resolve_defines, forced)
            mode = self._visibility(ctx, visibility)
            if failure is None:
                mode, failure = self._raster_programs(ctx, mode, auto_mode=visibility == "auto", forced=forced)
            if failure is None:
                for name in dict.fromkeys(o.material.shader or shader for o in scene.objects):
                    self._check_inputs(ctx, self._program(ctx, name, defines), name, light, shadow)
                ctx.note("raster", "compute")
                ctx.note("visibility", mode)
                outputs = self._compute(ctx, scene, camera, targets, common["tV"], common["tP"], background, mode,
                                        lambda obj: visbuffer.Material(f"{obj.material.shader or shader}.glsl",
                                                                       resolve_defines, uniforms_for(obj),
                                                                       textures_for(obj)))
                return self._finish(ctx, outputs, scene, common, camera, position_format)
            ctx.note("raster_fallback", failure)
            chosen = "hardware"
        ctx.note("raster", chosen)
        outputs = {name: ctx.texture((w, h), fmt, encoding) for name, (fmt, encoding) in targets.items()}
        depth = ctx.texture((w, h), "depth32f", "data")
        target = ctx.render_target(list(outputs.values()), depth)
        target.clear((0.0, 0.0, 0.0, 0.0), depth=1.0)  # position, normal: 0 where nothing is drawn
        if "color" in outputs:
            target.clear(background, only=outputs["color"])
        draw_scene(ctx, target, scene, program_for, common, shader_of=lambda obj: obj.material.shader or shader,
                   textures_for=textures_for, origin=camera.position, clip=common["tP"] @ common["tV"],
                   plan_key=(shader, tuple(defines)))
        if ctx.wants("depth"):
            outputs["depth"] = depth
        else:
            depth.release()
        return self._finish(ctx, outputs, scene, common, camera, position_format)

    def _finish(self, ctx, outputs: dict, scene, common: dict, camera, position_format: str) -> dict:
        """Both rasters' outputs, with ``back`` where it is wanted, each carrying the camera
        (``meta['camera']``: view and projection matrices) and depth its projection, so that
        writers can say where the buffers were seen from and turn window depth into distance."""
        if ctx.wants("back"):
            outputs = dict(outputs, back=self._back_faces(ctx, scene, common, camera, position_format))
        view = {"view": np.asarray(camera.view, np.float64).tolist(),
                "projection": np.asarray(common["tP"], np.float64).tolist()}
        for texture in outputs.values():
            texture.meta["camera"] = view
        if "depth" in outputs:
            outputs["depth"].meta["projection"] = view["projection"]
        return outputs

    def _back_faces(self, ctx, scene, common: dict, camera, position_format: str):
        """The nearest back face's view-space position per pixel: every object drawn with its front
        faces culled (a depth-tested position-only pass, by the hardware raster whichever raster
        drew the front)."""
        w, h = ctx.size
        back = ctx.texture((w, h), position_format, "data")
        depth = ctx.texture((w, h), "depth32f", "data")
        try:
            target = ctx.render_target([back], depth)
            target.clear((0.0, 0.0, 0.0, 0.0), depth=1.0)
            defines = {"MRE_LOC_POSITION": 0}
            draw_scene(ctx, target, scene, lambda name, batched=False: self._program(
                ctx, "Constant_MRT", dict(defines, MRE_BATCHED=1) if batched else defines), common,
                cull="front", origin=camera.position, clip=common["tP"] @ common["tV"], plan_key=("back",),
                slot="back")
        finally:
            depth.release()
        return back

    @staticmethod
    def _raster(ctx, raster: str) -> str:
        device = ctx.device
        if raster == "auto":
            return choose_raster(device.renderer, device.version_code)
        if raster == "compute" and not device.has_compute:
            raise ctx.error("raster", f"the compute raster needs OpenGL 4.3 compute shaders; this device has "
                                      f"{device.version_code // 100}.{device.version_code % 100 // 10}",
                            code="device-limit")
        return raster

    @staticmethod
    def _visibility(ctx, visibility: str) -> str:
        has64 = ctx.device.has_int64_atomics
        if visibility == "atomic64" and not has64:
            raise ctx.error("visibility", "atomic64 needs 64-bit atomics (GL_NV_shader_atomic_int64), which this "
                                          "device lacks: use two_pass (or auto)", code="device-limit")
        if visibility == "auto":
            return "atomic64" if has64 else "two_pass"
        return visibility

    @staticmethod
    def _raster_programs(ctx, mode: str, auto_mode: bool, forced: bool) -> tuple[str, str | None]:
        """Compile the raster stages for a visibility path: (the path, why none compiles or None).
        Under ``visibility: auto`` a 64-bit path that does not compile falls back to two passes;
        under ``raster: auto`` a raster that does not compile falls back to the draws."""
        try:
            visbuffer.compile_raster(ctx, mode)
            return mode, None
        except ShaderError as exc:
            if auto_mode and mode == "atomic64":
                ctx.note("visibility_fallback", f"atomic64: {exc.diagnostics[0].message}")
                return FillFront._raster_programs(ctx, "two_pass", False, forced)
            if forced:
                raise
            return mode, f"{mode} raster: {exc.diagnostics[0].message}"

    @staticmethod
    def _resolve_failure(ctx, scene, default: str, defines: dict, forced: bool) -> str | None:
        """Why some object's material cannot run in the compute resolve (None: all can). A
        forced compute raster raises the compile error itself."""
        for name in dict.fromkeys(o.material.shader or default for o in scene.objects):
            try:
                ctx.compute_program(f"{name}.glsl", defines)
            except ShaderError as exc:
                if forced:
                    raise
                return f"{name}: {exc.diagnostics[0].message}"
        return None

    @staticmethod
    def _compute(ctx, scene, camera, targets: dict, view, projection, background, mode: str, material_for):
        """The compute raster: visibility buffer, then each material's resolve; outputs as the draws'."""
        w, h = ctx.size
        origin = np.asarray(camera.position, np.float64)
        buffers = {obj.serial: instance_buffer(ctx, obj, origin, place).buffer
                   for place, obj in enumerate(scene.objects)}
        try:
            draws = visbuffer.plan_draws(scene.objects, buffers)
        except ValueError as exc:
            raise ctx.error("scene", str(exc)) from None
        vis = visbuffer.rasterise(ctx, draws, (w, h), view, projection, mode)
        outputs = {name: ctx.texture((w, h), fmt, encoding) for name, (fmt, encoding) in targets.items()}
        if outputs:
            target = ctx.render_target(list(outputs.values()))
            target.clear((0.0, 0.0, 0.0, 0.0))
            if "color" in outputs:
                target.clear(background, only=outputs["color"])
            images = {i: tex for i, tex in enumerate(outputs.values())}  # the MRE_LOC_* bindings
            visbuffer.resolve(ctx, vis, images, material_for)
        if ctx.wants("depth"):
            outputs["depth"] = FillFront._depth(ctx, vis)
        return outputs

    @staticmethod
    def _depth(ctx, vis):
        """The visibility buffer's depth as a DEPTH32F texture (one compute pass, one draw)."""
        w, h = vis.size
        image = ctx.texture((w, h), "r32f", "data")
        try:
            ctx.compute("visbuffer_depth.glsl", visbuffer.groups_for_grid((w, h), 8), buffers={0: vis.vis},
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

    @staticmethod
    def _common_uniforms(ctx, camera, light, shadow, aspect) -> dict:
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

    @staticmethod
    def _program(ctx, name: str, defines: dict):
        file = f"{name}.glsl"
        if not ctx.has_shader(file):
            raise ctx.error("shader", unknown_shader_message(name, ctx.shader_path))
        return ctx.program(vertex=file, fragment=file, defines=defines)

    @staticmethod
    def _check_inputs(ctx, program, name: str, light, shadow) -> None:
        for uniform, kind in LIGHT_UNIFORMS.items():
            if uniform in program and (light is None or light.kind != kind):
                got = "no light" if light is None else f"a {light.kind} light"
                raise ctx.error("light", f"shader {name} needs a {kind} light, got {got}")
        if "shadowMap" in program and shadow is None:
            raise ctx.error("shadow", f"shader {name} samples a shadow map: link one into 'shadow'")
