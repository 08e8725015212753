"""FillFront: the MRT front pass (colour, view-space position, normal + GI flag, depth)."""
from __future__ import annotations

import moderngl
import numpy as np

from mre_graph import Input, Node, Output
from mre_graph.gl.gpu import set_uniforms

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
    """

    category = "Render"
    scene = Input("scene", doc="what to draw")
    camera = Input("camera", doc="the view; projection aspect = render size")
    light = Input("light", None, doc="the light Phong shaders use")
    shader = Input("string", "PhongDirectional_MRT", doc="MRT shader for objects whose material names none")
    background = Input("color", (0.0, 0.0, 0.0, 1.0), doc="colour where nothing is drawn")
    position_format = Input("enum", "rgba32f", choices=("rgba32f", "rgba16f"),
                            doc="precision of the position buffer")
    color = Output("texture", doc="linear HDR colour")
    position = Output("texture", doc="view-space position, w = 1 on geometry")
    normal = Output("texture", doc="view-space normal, alpha = GI flag")
    depth = Output("texture", doc="depth buffer")

    def __init__(self, node_id: str = ""):
        super().__init__(node_id)
        self._white: moderngl.Texture | None = None
        self._vaos: dict = {}
        self._vao_scene = None

    def evaluate(self, ctx, scene, camera, light, shader, background, position_format):
        gl = ctx.gl
        w, h = ctx.size
        targets = {"color": ("rgba16f", "linear"), "position": (position_format, "data"),
                   "normal": ("rgba16f", "data")}
        outputs, defines = {}, {}
        for name, (fmt, encoding) in targets.items():
            if ctx.wants(name):
                defines[f"MRE_LOC_{name.upper()}"] = len(outputs)
                outputs[name] = ctx.texture((w, h), fmt, encoding)
        depth = ctx.texture((w, h), "depth32f", "data")
        fbo = gl.framebuffer(color_attachments=[t.gl for t in outputs.values()], depth_attachment=depth.gl)
        try:
            fbo.use()
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            if "color" in outputs:
                outputs["color"].framebuffer().clear(*background)
                fbo.use()
            self._draw(ctx, scene, camera, light, shader, defines, w / h)
        finally:
            gl.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            fbo.release()
        if ctx.wants("depth"):
            outputs["depth"] = depth
        else:
            depth.release()
        return outputs

    def _draw(self, ctx, scene, camera, light, default_shader, defines, aspect):
        gl = ctx.gl
        gl.enable(moderngl.DEPTH_TEST)
        gl.depth_func = "<"
        if self._vao_scene is not scene:
            self._release_vaos()
            self._vao_scene = scene
        view = camera.view
        common = {"tV": view, "tP": camera.projection(aspect), "tVI": np.linalg.inv(view),
                  "camPos": tuple(camera.position)}
        if light is not None:
            common.update({"lDir": tuple(light.direction), "lPos": tuple(light.position),
                           "lAtt": tuple(light.attenuation), "lCol": tuple(light.color),
                           "lAmb": tuple(light.ambient)})
        for obj in scene.objects:
            name = obj.material.shader or default_shader
            program = self._program(ctx, name, defines)
            self._check_light(ctx, program, name, light)
            material = obj.material
            uniforms = dict(common, tTex=material.tex_transform, cAmb=material.color, cSpc=material.specular,
                            lPower=material.power, GI=material.gi, doubleSided=int(material.double_sided), tex0=0)
            set_uniforms(program, uniforms)
            if material.texture is not None:
                material.texture.use(location=0)
                ctx.gpu.sampler("mipmap", "repeat").use(location=0)
            else:
                self._white_texture(gl).use(location=0)
                ctx.gpu.sampler("nearest", "repeat").use(location=0)
            if material.cull == "none":
                gl.disable(moderngl.CULL_FACE)
            else:
                gl.enable(moderngl.CULL_FACE)
                gl.cull_face = material.cull
            self._vao(gl, program, obj).render(moderngl.TRIANGLES, instances=obj.count)

    def _program(self, ctx, name: str, defines: dict):
        file = f"{name}.glsl"
        if not ctx.gpu.shaders.exists(file):
            raise ctx.error("shader", f"no MRT shader '{name}': {file} is not on the shader path "
                                 f"({', '.join(str(p) for p in ctx.gpu.shaders.search_path)})")
        return ctx.gpu.program(vertex=file, fragment=file, defines=defines)

    @staticmethod
    def _check_light(ctx, program, name: str, light) -> None:
        for uniform, kind in LIGHT_UNIFORMS.items():
            if uniform in program and (light is None or light.kind != kind):
                got = "no light" if light is None else f"a {light.kind} light"
                raise ctx.error("light", f"shader {name} needs a {kind} light, got {got}")

    def _vao(self, gl, program, obj):
        key = (program.glo, id(obj))
        vao = self._vaos.get(key)
        if vao is None:
            vao = gl.vertex_array(program, [
                (obj.mesh.vbo, "3f 3f 2f", "PosO", "NormO", "TexCdO"),
                (obj.instances, "4f 4f 4f 4f 3f 3f 3f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2"),
            ], index_buffer=obj.mesh.ibo, index_element_size=4, skip_errors=True)
            self._vaos[key] = vao
        return vao

    def _white_texture(self, gl) -> moderngl.Texture:
        if self._white is None:
            self._white = gl.texture((1, 1), 4, bytes([255, 255, 255, 255]))
        return self._white

    def _release_vaos(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()

    def release(self):
        self._release_vaos()
        if self._white is not None:
            self._white.release()
            self._white = None

