"""VSMShadowMap: depth moments of the scene seen from a light (variance shadow maps)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output
from mre_graph.render.drawing import draw_scene
from mre_graph.render.shadows import fit_directional, fit_point


class VSMShadowMap(Node):
    """Renders depth moments (E[d], E[d^2]) of the scene from a light: a variance shadow map.

    Directional lights get an orthographic frustum fitted to the scene's bounds; point
    lights one perspective frustum of ``fov`` degrees looking at ``target`` (default: the
    scene's centre) — points outside it count as lit. d is linear in [0, 1] over the
    frustum's depth range. Blur the moments (Blur node) before FillFront reads them.
    """

    category = "Shadow"
    scene = Input("scene", doc="shadow casters")
    light = Input("light", doc="directional or point light")
    size = Input("int", 1024, min=16, max=8192, doc="shadow map width and height in texels")
    format = Input("enum", "rg32f", choices=("rg32f", "rg16f"),
                   doc="moment precision: rg16f halves memory but fails on large depth ranges")
    bias = Input("float", 0.0, min=0.0, doc="depth bias in world units, pushed away from the light "
                                         "(VSM rarely needs one: sloped receivers are covered by the "
                                         "moments' derivative term)")
    fov = Input("float", 90.0, min=1.0, max=170.0, doc="point lights: field of view of the frustum")
    target = Input("vec3", None, doc="point lights: where the frustum looks (default: the scene centre)")
    near = Input("float", 0.0, min=0.0, doc="depth range start (0 and 0: fitted to the scene's bounds)")
    far = Input("float", 0.0, min=0.0, doc="depth range end; directional lights measure both from the "
                                           "frustum's start")
    moments = Output("texture", doc="RG: E[d], E[d^2]; meta['shadow'] holds the light-space transform")

    def evaluate(self, ctx, scene, light, size, format, bias, fov, target, near, far):
        bounds = scene.bounds()
        if bounds is None:
            bounds = np.zeros((2, 3))
        if (near or far) and far <= near:
            raise ctx.error("far", f"far ({far}) must be greater than near ({near})")
        if light.kind == "directional":
            space = fit_directional(bounds, light.direction, (near, far))
        else:
            space = fit_point(bounds, light.position, target, fov, (near, far))
        out = ctx.texture((size, size), format, "data")
        out.meta["shadow"] = space
        depth = ctx.texture((size, size), "depth32f", "data")
        try:
            target = ctx.render_target([out], depth)
            target.clear((1.0, 1.0, 0.0, 0.0), depth=1.0)  # nothing in the way: d = 1, d^2 = 1
            program = ctx.program(vertex="vsm_moments.glsl", fragment="vsm_moments.glsl")
            uniforms = dict(space.uniforms(), tV=space.view, tP=space.projection, depthBias=bias, tTex=np.eye(3))
            draw_scene(ctx, target, scene, lambda obj: program, lambda obj: uniforms, cull="none")
        finally:
            depth.release()
        return out
