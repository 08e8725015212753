"""FillFront: the MRT front pass (colour, view-space position, normal + GI flag, depth)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, Sample
from mre_graph.render.drawing import draw_scene, relative_view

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
    color = Output("texture", doc="linear HDR colour")
    position = Output("texture", doc="view-space position, w = 1 on geometry")
    normal = Output("texture", doc="view-space normal, alpha = GI flag")
    depth = Output("texture", doc="depth buffer")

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
                 min_variance, bleed_reduction, shadow_strength, shadow_color):
        w, h = ctx.size
        targets, defines = self._defines(ctx, position_format)
        outputs = {name: ctx.texture((w, h), fmt, encoding) for name, (fmt, encoding) in targets.items()}
        depth = ctx.texture((w, h), "depth32f", "data")
        target = ctx.render_target(list(outputs.values()), depth)
        target.clear((0.0, 0.0, 0.0, 0.0), depth=1.0)  # position, normal: 0 where nothing is drawn
        if "color" in outputs:
            target.clear(background, only=outputs["color"])
        common = self._common_uniforms(ctx, camera, light, shadow, w / h)
        common.update(vsmMinVariance=min_variance, vsmBleed=bleed_reduction, shadowStrength=shadow_strength,
                      shadowColor=tuple(shadow_color[:3]))
        shadow_sample = {"shadowMap": Sample(shadow, "linear")} if shadow is not None else {}
        white = ctx.cached("white", lambda: ctx.image_texture(WHITE, srgb=False, mipmaps=False))

        def program_for(obj):
            name = obj.material.shader or shader
            program = self._program(ctx, name, defines)
            self._check_inputs(ctx, program, name, light, shadow)
            return program

        def uniforms_for(obj):
            m = obj.material
            return dict(common, tTex=m.tex_transform, cAmb=m.color, cSpc=m.specular, lPower=m.power,
                        GI=m.gi, doubleSided=int(m.double_sided))

        def textures_for(obj):
            texture = obj.material.texture
            tex0 = Sample(texture, "mipmap", "repeat") if texture is not None else Sample(white, "nearest", "repeat")
            return {"tex0": tex0, **shadow_sample}
        draw_scene(ctx, target, scene, program_for, uniforms_for, textures_for, origin=camera.position)
        if ctx.wants("depth"):
            outputs["depth"] = depth
        else:
            depth.release()
        return outputs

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
        return common

    @staticmethod
    def _program(ctx, name: str, defines: dict):
        file = f"{name}.glsl"
        if not ctx.has_shader(file):
            raise ctx.error("shader", f"no MRT shader '{name}': {file} is not on the shader path "
                                      f"({', '.join(str(p) for p in ctx.shader_path)})")
        return ctx.program(vertex=file, fragment=file, defines=defines)

    @staticmethod
    def _check_inputs(ctx, program, name: str, light, shadow) -> None:
        for uniform, kind in LIGHT_UNIFORMS.items():
            if uniform in program and (light is None or light.kind != kind):
                got = "no light" if light is None else f"a {light.kind} light"
                raise ctx.error("light", f"shader {name} needs a {kind} light, got {got}")
        if "shadowMap" in program and shadow is None:
            raise ctx.error("shadow", f"shader {name} samples a shadow map: link one into 'shadow'")
