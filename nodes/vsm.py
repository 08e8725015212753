"""VSMShadowMap: depth moments of the scene seen from a light (variance shadow maps)."""
from __future__ import annotations

import moderngl
import numpy as np

from mre_graph import Input, Node, Output
from mre_graph.render import SceneDrawer, ShadowSpace
from mre_graph.scene import look_at, orthographic, perspective

PADDING = 1.02  # frustum margin around the scene bounds


def fit_directional(bounds: np.ndarray, direction, near_far=(0.0, 0.0)) -> ShadowSpace:
    """An orthographic frustum along ``direction`` that holds the whole box ``bounds``
    (a given near/far, measured from the frustum's start, replaces the fitted depth range)."""
    lo, hi = bounds
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    d = np.asarray(direction, np.float64)
    view = look_at(centre - d * 2 * radius, centre)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    v = corners @ view[:3, :3].T + view[:3, 3]
    x0, y0 = v[:, :2].min(axis=0)
    x1, y1 = v[:, :2].max(axis=0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half = max(x1 - x0, y1 - y0, 1e-6) / 2 * PADDING
    depth = -v[:, 2]
    pad = (depth.max() - depth.min()) * (PADDING - 1) + 1e-6
    near, far = depth.min() - pad, depth.max() + pad
    if near_far[1] > near_far[0]:
        near, far = depth.min() - pad + near_far[0], depth.min() - pad + near_far[1]
    proj = orthographic(cx - half, cx + half, cy - half, cy + half, near, far)
    return ShadowSpace(view, proj, near, far, "orthographic")


def fit_point(bounds: np.ndarray, position, target, fov: float, near_far=(0.0, 0.0)) -> ShadowSpace:
    """A perspective frustum from ``position`` towards ``target`` (default: the bounds' centre)
    whose depth range holds the bounds (a light inside the bounds gets a near plane of far/10^4),
    unless ``near_far`` gives it."""
    lo, hi = bounds
    eye = np.asarray(position, np.float64)
    aim = (lo + hi) / 2 if target is None else np.asarray(target, np.float64)
    if np.linalg.norm(aim - eye) < 1e-9:
        aim = eye + np.array([0.0, -1.0, 0.0])
    view = look_at(eye, aim)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    dist = np.linalg.norm(corners - eye, axis=1)
    far = float(dist.max()) * PADDING + 1e-6
    inside = np.all(eye >= lo) and np.all(eye <= hi)
    near = far * 1e-4 if inside else max(float(dist.min()) / PADDING * 0.5, far * 1e-4)
    if near_far[1] > near_far[0]:
        near, far = near_far
    return ShadowSpace(view, perspective(fov, 1.0, near, far), near, far, "perspective")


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

    def __init__(self, node_id: str = ""):
        super().__init__(node_id)
        self.drawer = SceneDrawer()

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
        gl = ctx.gl
        fbo = gl.framebuffer(color_attachments=[out.gl], depth_attachment=depth.gl)
        try:
            fbo.use()
            fbo.clear(1.0, 1.0, 0.0, 0.0, depth=1.0)  # nothing in the way: d = 1, d^2 = 1
            gl.enable(moderngl.DEPTH_TEST)
            gl.depth_func = "<"
            program = ctx.gpu.program(vertex="vsm_moments.glsl", fragment="vsm_moments.glsl")
            uniforms = dict(space.uniforms(), tV=space.view, tP=space.projection, depthBias=bias)
            uniforms["tTex"] = np.eye(3)
            self.drawer.draw(gl, scene, lambda obj: program, lambda obj: uniforms, cull="none")
        finally:
            gl.disable(moderngl.DEPTH_TEST)
            fbo.release()
            depth.release()
        return out

    def release(self):
        self.drawer.release()
