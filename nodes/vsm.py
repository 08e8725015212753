"""VSMShadowMap: depth moments of the scene seen from a light (variance shadow maps)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, Sample, ShaderError
from mre_graph.render import (CUBE_COLUMNS, batching, cube_face_rotation, draw_scene, fit_cube, fit_directional,
                              fit_point, frustum_holds, relative_view)

MAX_ATLAS = 16384  # texels: a cube atlas is 3 x 2 faces (and their guard bands)


class VSMShadowMap(Node):
    """Renders depth moments (E[d], E[d^2]) of the scene from a light: a variance shadow map.

    Directional lights get an orthographic frustum fitted to the scene's bounds. Point
    lights get, by default (``projection: auto``), a cube map (six 90-degree faces in a
    3 x 2 atlas, each with a ``guard`` band so that filtering and blurring near a face's
    edge stay correct) wherever one frustum cannot hold the whole scene — always when the
    light is inside it — and otherwise one perspective frustum of ``fov`` degrees looking
    at ``target`` (default: the scene's centre); with ``projection: frustum`` (spot-like
    use) points outside it count as lit. d is linear in [0, 1] over the depth range,
    fitted to the geometry in view so that no caster near the light is clipped. Blur the
    moments (Blur node) before FillFront reads them.
    """

    category = "Shadow"
    scene = Input("scene", doc="shadow casters")
    light = Input("light", doc="directional or point light")
    size = Input("int", 1024, min=16, max=8192, doc="shadow map width and height in texels (cube: per face)")
    format = Input("enum", "rg32f", choices=("rg32f", "rg16f"),
                   doc="moment precision: rg16f halves memory but fails on large depth ranges")
    bias = Input("float", 0.0, min=0.0, doc="depth bias in world units, pushed away from the light "
                                         "(VSM rarely needs one: sloped receivers are covered by the "
                                         "moments' derivative term)")
    projection = Input("enum", "auto", choices=("auto", "cube", "frustum"),
                       doc="point lights: cube (omnidirectional), frustum (one, spot-like), or auto: the "
                           "frustum where it holds the whole scene, else the cube")
    fov = Input("float", 90.0, min=1.0, max=170.0, doc="point lights: field of view of the frustum")
    target = Input("vec3", None, doc="point lights: where the frustum looks (default: the scene centre)")
    guard = Input("int", 8, min=1, max=256,
                  doc="cube maps: guard band in texels around each face; keep it above the blur radius")
    near = Input("float", 0.0, min=0.0, doc="depth range start (0 and 0: fitted to the geometry in view)")
    far = Input("float", 0.0, min=0.0, doc="depth range end; directional lights measure both from the "
                                           "frustum's start")
    moments = Output("texture", doc="RG: E[d], E[d^2]; meta['shadow'] holds the light-space transform")

    def evaluate(self, ctx, scene, light, size, format, bias, projection, fov, target, guard, near, far):
        if (near or far) and not far - near > 1e-6 * max(far, 1.0):
            raise ctx.error("far", f"far ({far:g}) must lie beyond near ({near:g}) by more than 1e-6 of it "
                                   "(a thinner depth range resolves nothing)")
        if light.kind == "directional":
            bounds = scene.bounds()
            space = fit_directional(np.zeros((2, 3)) if bounds is None else bounds, light.direction, (near, far))
            return self._render_single(ctx, scene, space, size, format, bias)
        if projection != "cube":
            frustum = fit_point(scene, light.position, target, fov, (near, far))
            if projection == "frustum" or frustum_holds(frustum, scene):
                return self._render_single(ctx, scene, frustum, size, format, bias)
        if CUBE_COLUMNS * (size + 2 * guard) > MAX_ATLAS:
            raise ctx.error("size", f"a cube map of {size} texels a face (+{guard} guard) needs an atlas wider "
                                    f"than {MAX_ATLAS} texels: use size <= {MAX_ATLAS // CUBE_COLUMNS - 2 * guard}")
        return self._render_cube(ctx, scene, fit_cube(scene, light.position, size, guard, (near, far)), format,
                                 bias)

    @staticmethod
    def _draw(ctx, scene, space, view, target, bias, slot="single", cull_to_view=True) -> None:
        """Draw the moments with a view matrix (absolute world -> light view), relative to the light."""
        target.clear((1.0, 1.0, 0.0, 0.0), depth=1.0)  # nothing in the way: d = 1, d^2 = 1
        uniforms = dict(space.uniforms(), tV=relative_view(view, space.origin), tP=space.projection,
                        depthBias=bias)
        draw_scene(ctx, target, scene, lambda key, batched: VSMShadowMap._moments(ctx, batched), uniforms,
                   cull="none", origin=space.origin, clip=space.projection @ uniforms["tV"] if cull_to_view else None,
                   slot=slot)

    @staticmethod
    def _moments(ctx, batched: bool, cube: bool = False):
        defines = ({"MRE_BATCHED": 1} if batched else {}) | ({"MRE_GEOMETRY_FOLLOWS": 1} if cube else {})
        return ctx.program(vertex="vsm_moments.glsl", fragment="vsm_moments.glsl",
                           geometry="vsm_cube_faces.glsl" if cube else None, defines=defines)

    def _render_single(self, ctx, scene, space, size, fmt, bias):
        out = ctx.texture((size, size), fmt, "data")
        out.meta["shadow"] = space
        depth = ctx.texture((size, size), "depth32f", "data")
        try:
            self._draw(ctx, scene, space, space.view, ctx.render_target([out], depth), bias)
        finally:
            depth.release()
        return out

    def _render_cube(self, ctx, scene, space, fmt, bias):
        out = ctx.texture(space.atlas_size, fmt, "data")
        out.meta["shadow"] = space
        out.meta["tiles"] = (space.tile, space.tile)  # Blur keeps its taps inside a face's tile
        if batching(ctx) and self._one_pass_cube(ctx):
            self._draw_cube_once(ctx, scene, space, out, bias)
            return out
        tile = space.tile
        depth = ctx.texture((tile, tile), "depth32f", "data")
        faces = []
        try:
            for k, view in enumerate(space.face_views()):
                faces.append(ctx.texture((tile, tile), fmt, "data"))
                self._draw(ctx, scene, space, view, ctx.render_target([faces[-1]], depth), bias, f"face{k}", False)
            ctx.run_pass("vsm_cube_pack.glsl", out, inputs={f"face{k}": Sample(f, "nearest") for k, f in enumerate(faces)},
                         uniforms={"tile": tile})
        finally:
            depth.release()
            for face in faces:
                face.release()
        return out

    @staticmethod
    def _one_pass_cube(ctx) -> bool:
        """Whether the one-pass cube program (a geometry stage) compiles here; else six passes."""
        try:
            VSMShadowMap._moments(ctx, True, cube=True)
            return True
        except ShaderError as exc:
            ctx.note("cube_fallback", exc.diagnostics[0].message)
            return False

    @staticmethod
    def _draw_cube_once(ctx, scene, space, out, bias) -> None:
        """All six faces in one pass straight into the atlas: a geometry stage sends each triangle
        to every face it may touch, mapped into that face's tile and clipped to it."""
        depth = ctx.texture(space.atlas_size, "depth32f", "data")
        try:
            target = ctx.render_target([out], depth)
            target.clear((1.0, 1.0, 0.0, 0.0), depth=1.0)
            uniforms = dict(space.uniforms(), tV=np.eye(4), tP=space.projection, depthBias=bias,
                            faceRotations=[tuple(cube_face_rotation(k).T.ravel()) for k in range(6)])
            draw_scene(ctx, target, scene, lambda key, batched: VSMShadowMap._moments(ctx, batched, cube=batched),
                       uniforms, cull="none", origin=space.origin, slot="cube", clip_planes=4)
        finally:
            depth.release()
