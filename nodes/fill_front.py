"""FillFront: the MRT front pass (colour, view-space position, normal + GI flag, depth)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, Sample, check_shader, unknown_shader_message
from mre_graph.render import VisibilityMaterial, draw_scene, front_uniforms, material_textures, material_uniforms, \
    raster_mode, rasterise_back, rasterise_scene


LIGHT_UNIFORMS = {"lDir": "directional", "lPos": "point"}


class FillFront(Node):
    """Draws the scene with the camera into three render targets at once (MRT).

    color: linear HDR RGBA16F, the background colour where nothing is drawn; alpha is the
    coverage: 1 on geometry, the background's alpha elsewhere (``background: [0, 0, 0, 0]``
    gives a matte to composite over a plate; a colour of three values is opaque).
    position: view-space xyz (RGBA32F, or RGBA16F when asked), w = 1 on geometry;
    (0, 0, 0, 0) on the background. normal: view-space unit normal (RGBA16F),
    alpha = the object's GI flag; (0, 0, 0, 0) on the background. depth: the
    depth buffer (DEPTH32F, window depth in [0, 1], 1 on the background).
    Objects use their material's shader, else ``shader``: any ``NAME.glsl`` on
    the shader path that follows the contract in ``shaders/front.glsl``. Objects whose
    material is metallic-roughness (glTF files' materials, or ``metallic``/``roughness`` set)
    use the PBR counterpart of a Phong ``shader`` instead (PhongDirectional_MRT_VSM ->
    PBRDirectional_MRT_VSM; see ``shaders/pbr.glsl``).
    ambient: the ambient light the materials that keep it apart (the PBR shaders) reflect, linear
    RGBA16F, alpha 1 where a material wrote it: bound only where some node reads it (link it into
    CubemapIllumination's ``ambient``, which occludes it by the AO), else that light is in ``color``.
    With an ``environment`` (a Cubemap), PBR materials reflect it as image-based light (diffuse from
    its irradiance, specular from the mip level their roughness picks, see ``shaders/pbr.glsl``)
    instead of the light's uniform ambient.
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
    environment = Input("cubemap", None, doc="image-based light for PBR materials (none: the light's uniform ambient)")
    shader = Input("string", "PhongDirectional_MRT", doc="MRT shader for objects whose material names none")
    background = Input("color", (0.0, 0.0, 0.0, 1.0), doc="colour where nothing is drawn; its alpha is the coverage there (0: transparent)")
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
    position = Output("texture", doc="view-space position, w = 1 on geometry", unbounded=True)
    normal = Output("texture", doc="view-space normal, alpha = GI flag")
    depth = Output("texture", doc="depth buffer")
    back = Output("texture", doc="view-space position of the nearest back face (w = 1 where there is one): with "
                                 "the position buffer it tells how thick the visible solid is (SSAO's thickness)",
                  unbounded=True)
    ambient = Output("texture", doc="the ambient light PBR materials reflect (alpha 1 where one did), "
                                    "apart from color: for CubemapIllumination to occlude")

    @classmethod
    def check(cls, values, env):
        """The default MRT shader named in ``shader`` exists."""
        return [f for i, name in enumerate(values.get("shader", ())) for f in check_shader("shader", name, env, (i,))]

    def needs(self, ctx, inputs):
        """The shadow map only when some object's shader samples it."""
        default = inputs["shader"][0]
        names = {_shader_name(ctx, kind, default) for scene in inputs["scene"] for kind in scene.material_shaders}
        defines = self._defines(ctx, inputs["position_format"][0], inputs["environment"][0])[1]
        return {"shadow"} if any("shadowMap" in self._program(ctx, n, defines) for n in names) else set()

    def declare(self, env, position_format, **pins):
        return {"color": env.render("rgba16f"), "position": env.render(position_format, "data"),
                "normal": env.render("rgba16f", "data"), "depth": env.render("depth32f", "data"),
                "back": env.render(position_format, "data"), "ambient": env.render("rgba16f")}

    @staticmethod
    def _defines(ctx, position_format: str, environment=None) -> tuple[dict, dict]:
        """The wanted colour targets {name: (format, encoding)} and the programs' defines (their
        locations; MRE_ENVIRONMENT with an environment)."""
        targets = {"color": ("rgba16f", "linear"), "position": (position_format, "data"),
                   "normal": ("rgba16f", "data"), "ambient": ("rgba16f", "linear")}
        wanted = {k: v for k, v in targets.items() if ctx.wants(k)}
        defines = {f"MRE_LOC_{name.upper()}": i for i, name in enumerate(wanted)}
        if environment is not None:
            defines["MRE_ENVIRONMENT"] = 1
        return wanted, defines

    def evaluate(self, ctx, scene, camera, light, shadow, environment, shader, background, position_format,
                 min_variance, bleed_reduction, shadow_strength, shadow_color, raster, visibility):
        w, h = ctx.size
        targets, defines = self._defines(ctx, position_format, environment)
        common = front_uniforms(ctx, camera, light, shadow, w / h)
        common.update(vsmMinVariance=min_variance, vsmBleed=bleed_reduction, shadowStrength=shadow_strength,
                      shadowColor=tuple(shadow_color[:3]))
        shadow_sample = {"shadowMap": Sample(shadow, "linear")} if shadow is not None else {}
        if environment is not None:
            common["envLod"] = float(np.log2(max(environment.size, 1)))
            shadow_sample.update(environment=Sample(environment.texture, "mipmap"),
                                 shTable=Sample(environment.sh_texture, "nearest"))

        def program_for(key, batched=False):  # key: (shader name, alpha-masked, vertex-coloured, normal-mapped, uvs1)
            name, masked, colored, mapped, second = key
            program = self._program(ctx, name, _variant(defines, batched, masked, colored, mapped, second))
            self._check_inputs(ctx, program, name, light, shadow)
            return program

        def uniforms_for(obj):
            return dict(common, **material_uniforms(obj.material))

        def textures_for(obj):
            return {**material_textures(ctx, obj.material), **shadow_sample}

        def shader_of(obj):
            m = obj.material
            return _shader_name(ctx, (m.shader, m.pbr, m.masked), shader)

        kinds = scene.material_shaders
        shaders = list(dict.fromkeys(_shader_name(ctx, kind, shader) for kind in kinds))
        resolve_defines = dict(defines, MRE_RESOLVE=1, MRE_FRAGMENT=1, MRE_POSITION_FORMAT=position_format)
        mode = raster_mode(ctx, raster, visibility, shaders, resolve_defines, objects=len(scene.objects),
                           cutouts=any(masked for _, _, masked in kinds),
                           vertex_colors=scene.vertex_colored, normal_maps=scene.normal_mapped,
                           second_uvs=scene.second_uvs)
        if mode is not None:
            for name in shaders:
                self._check_inputs(ctx, self._program(ctx, name, defines), name, light, shadow)
            outputs = rasterise_scene(ctx, scene, camera, targets, common["tV"], common["tP"], background, mode,
                                      lambda obj: VisibilityMaterial(f"{shader_of(obj)}.glsl",
                                                                     resolve_defines, uniforms_for(obj),
                                                                     textures_for(obj)))
            if ctx.wants("back"):  # by the same raster: a draw here would run on the few graphics units
                back_defines = {"MRE_RESOLVE": 1, "MRE_FRAGMENT": 1, "MRE_POSITION_FORMAT": position_format,
                                "MRE_LOC_POSITION": 0}
                outputs["back"] = rasterise_back(
                    ctx, scene, camera, common["tV"], common["tP"], mode, position_format,
                    lambda obj: VisibilityMaterial("Constant_MRT.glsl", back_defines, uniforms_for(obj), {}))
            return self._finish(ctx, outputs, scene, common, camera, position_format, textures_for)
        outputs = {name: ctx.texture((w, h), fmt, encoding) for name, (fmt, encoding) in targets.items()}
        depth = ctx.texture((w, h), "depth32f", "data")
        target = ctx.render_target(list(outputs.values()), depth)
        target.clear((0.0, 0.0, 0.0, 0.0), depth=1.0)  # position, normal: 0 where nothing is drawn
        if "color" in outputs:
            target.clear(background, only=outputs["color"])
        draw_scene(ctx, target, scene, program_for, common,
                   shader_of=lambda obj: (shader_of(obj), obj.material.masked, obj.mesh.cbo is not None,
                                          obj.normal_mapped, obj.second_uvs),
                   textures_for=textures_for, origin=camera.position, clip=common["tP"] @ common["tV"],
                   plan_key=(shader, tuple(defines)),
                   batchable=lambda obj: obj.mesh.cbo is None and not obj.normal_mapped and not obj.second_uvs
                   and not _own_parameters(obj))
        if ctx.wants("depth"):
            outputs["depth"] = depth
        else:
            depth.release()
        return self._finish(ctx, outputs, scene, common, camera, position_format, textures_for)

    def _finish(self, ctx, outputs: dict, scene, common: dict, camera, position_format: str, textures_for) -> dict:
        """Both rasters' outputs, with ``back`` where it is wanted, each carrying the camera
        (``meta['camera']``: view and projection matrices) and depth its projection, so that
        writers can say where the buffers were seen from and turn window depth into distance."""
        if ctx.wants("back") and "back" not in outputs:
            outputs = dict(outputs, back=self._back_faces(ctx, scene, common, camera, position_format, textures_for))
        view = {"view": np.asarray(camera.view, np.float64).tolist(),
                "projection": np.asarray(common["tP"], np.float64).tolist()}
        for texture in outputs.values():
            texture.meta["camera"] = view
        for name in ("position", "normal", "back"):  # 3D vectors (written as X, Y, Z where passes are named)
            if name in outputs:
                outputs[name].meta["vector"] = True
        if "normal" in outputs:
            outputs["normal"].meta["alpha"] = "gi"  # its fourth channel is the GI flag, not opacity
            outputs["normal"].meta["range"] = (-1.0, 1.0)  # unit vectors: 8-bit files map them to 0..1
        if "depth" in outputs:
            outputs["depth"].meta["projection"] = view["projection"]
        return outputs

    def _back_faces(self, ctx, scene, common: dict, camera, position_format: str, textures_for):
        """The nearest back face's view-space position per pixel: every object drawn with its front
        faces culled (a depth-tested position-only pass; the compute raster has its own,
        :func:`rasterise_back`)."""
        w, h = ctx.size
        back = ctx.texture((w, h), position_format, "data")
        depth = ctx.texture((w, h), "depth32f", "data")
        try:
            target = ctx.render_target([back], depth)
            target.clear((0.0, 0.0, 0.0, 0.0), depth=1.0)
            defines = {"MRE_LOC_POSITION": 0}
            draw_scene(ctx, target, scene, lambda masked, batched=False: self._program(
                ctx, "Constant_MRT", _variant(defines, batched, masked)), common,
                shader_of=lambda obj: obj.material.masked, textures_for=textures_for,
                cull="front", origin=camera.position, clip=common["tP"] @ common["tV"], plan_key=("back",),
                slot="back")
        finally:
            depth.release()
        return back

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


def _variant(defines: dict, batched: bool, masked: bool, colored: bool = False, mapped: bool = False,
             second: bool = False) -> dict:
    """A material program's defines for batched draws, alpha-masked materials, meshes with
    vertex colours, normal-mapped ones and ones whose maps read a second uv set."""
    flags = {"MRE_BATCHED": batched, "MRE_ALPHA_MASK": masked, "MRE_VERTEX_COLOR": colored, "MRE_NORMAL_MAP": mapped,
             "MRE_SECOND_UV": second}
    return dict(defines, **{name: 1 for name, on in flags.items() if on})


def _own_parameters(obj) -> bool:
    """Whether the object's material node sets its shader's own uniforms or textures (drawn one by one)."""
    return bool(obj.material.params or obj.material.param_textures)


def _shader_name(ctx, kind: tuple, default: str) -> str:
    """The shader of a material's (shader, pbr, masked): its own, else the default, where pbr the
    default's metallic-roughness counterpart (Phong... -> PBR...) when there is one."""
    name, pbr, _ = kind
    if name:
        return name
    if pbr and default.startswith("Phong") and ctx.has_shader(f"PBR{default[5:]}.glsl"):
        return f"PBR{default[5:]}"
    return default
