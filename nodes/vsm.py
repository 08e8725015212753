"""VSMShadowMap: depth moments of the scene seen from a light (variance shadow maps)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, PinError, TextureSpec
from mre_graph.render import (CUBE_COLUMNS, draw_scene, material_textures, fit_cube, fit_directional,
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
    _fitted = None  # (scene, light, pins, (space, cube)) of the last fit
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

    def declare(self, env, scene, light, size, format, projection, fov, target, guard, near, far, **pins):
        _check(light, size, projection, guard, near, far)
        space, cube = self._space(scene, light, size, projection, fov, target, guard, near, far)
        return {"moments": TextureSpec(space.atlas_size if cube else (size, size), format, "data")}

    def evaluate(self, ctx, scene, light, size, format, bias, projection, fov, target, guard, near, far):
        _check(light, size, projection, guard, near, far)
        space, cube = self._space(scene, light, size, projection, fov, target, guard, near, far)
        if cube:
            return self._render_cube(ctx, scene, space, format, bias)
        return self._render_single(ctx, scene, space, size, format, bias)

    def _space(self, scene, light, size, projection, fov, target, guard, near, far):
        """(the light space, whether it is a cube): fitted once for declare and evaluate alike."""
        key = (size, projection, fov, target, guard, near, far)
        if self._fitted is not None:
            fitted_scene, fitted_light, fitted_key, found = self._fitted
            if fitted_scene is scene and fitted_light is light and fitted_key == key:
                return found
        if light.kind == "directional":
            bounds = scene.bounds()
            found = fit_directional(np.zeros((2, 3)) if bounds is None else bounds, light.direction, (near, far)), False
        else:
            found = None
            if projection != "cube":
                frustum = fit_point(scene, light.position, target, fov, (near, far))
                if projection == "frustum" or frustum_holds(frustum, scene):
                    found = frustum, False
            found = found or (fit_cube(scene, light.position, size, guard, (near, far)), True)
        self._fitted = (scene, light, key, found)  # the objects themselves: an id could be reused
        return found

    @staticmethod
    def _draw(ctx, scene, space, view, target, bias, slot="single") -> None:
        """Draw the moments with a view matrix (absolute world -> light view), relative to the light,
        culling what lies outside the view's frustum."""
        uniforms = dict(space.uniforms(), tV=relative_view(view, space.origin), tP=space.projection,
                        depthBias=bias)
        cutouts = any(masked for _, _, masked in scene.material_shaders)
        draw_scene(ctx, target, scene, lambda masked, batched: VSMShadowMap._moments(ctx, batched, masked), uniforms,
                   shader_of=lambda obj: obj.material.masked, cull="none",
                   textures_for=(lambda obj: material_textures(ctx, obj.material, ("tex0",))) if cutouts else None,
                   origin=space.origin, clip=space.projection @ uniforms["tV"], slot=slot)

    @staticmethod
    def _moments(ctx, batched: bool, masked: bool):
        return ctx.program(vertex="vsm_moments.glsl", fragment="vsm_moments.glsl",
                           defines={**({"MRE_BATCHED": 1} if batched else {}), **({"MRE_ALPHA_MASK": 1} if masked else {})})

    def _render_single(self, ctx, scene, space, size, fmt, bias):
        out = ctx.texture((size, size), fmt, "data")
        out.meta["shadow"] = space
        depth = ctx.texture((size, size), "depth32f", "data")
        try:
            target = ctx.render_target([out], depth)
            target.clear((1.0, 1.0, 0.0, 0.0), depth=1.0)  # nothing in the way: d = 1, d^2 = 1
            self._draw(ctx, scene, space, space.view, target, bias)
        finally:
            depth.release()
        return out

    def _render_cube(self, ctx, scene, space, fmt, bias):
        """The six faces straight into their tiles of the atlas, one draw of the scene each with
        the tile as its viewport, every face culling the objects outside its own frustum: an
        object is drawn into the faces it reaches (mostly one), not six times."""
        out = ctx.texture(space.atlas_size, fmt, "data")
        out.meta["shadow"] = space
        out.meta["tiles"] = (space.tile, space.tile)  # Blur keeps its taps inside a face's tile
        depth = ctx.texture(space.atlas_size, "depth32f", "data")
        try:
            target = ctx.render_target([out], depth)
            target.clear((1.0, 1.0, 0.0, 0.0), depth=1.0)  # nothing in the way: d = 1
            tile = space.tile
            for k, view in enumerate(space.face_views()):
                target.viewport = ((k % CUBE_COLUMNS) * tile, (k // CUBE_COLUMNS) * tile, tile, tile)  # row 0 at the bottom
                self._draw(ctx, scene, space, view, target, bias, f"face{k}")
        finally:
            depth.release()
        return out


def _check(light, size: int, projection: str, guard: int, near: float, far: float) -> None:
    """The pins that no light space can be fitted with (declare meets them first, before evaluate)."""
    if (near or far) and not far - near > 1e-6 * max(far, 1.0):
        raise PinError("far", f"far ({far:g}) must lie beyond near ({near:g}) by more than 1e-6 of it "
                              "(a thinner depth range resolves nothing)")
    if light.kind != "directional" and projection != "frustum" and CUBE_COLUMNS * (size + 2 * guard) > MAX_ATLAS:
        raise PinError("size", f"a cube map of {size} texels a face (+{guard} guard) needs an atlas wider "
                               f"than {MAX_ATLAS} texels: use size <= {MAX_ATLAS // CUBE_COLUMNS - 2 * guard}")
