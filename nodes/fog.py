"""Fog: exponential distance fog (plain, height-limited, sun-lit) over the front pass."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, Sample

TECHNIQUES = ("exp", "exp_height", "exp_sun")


class Fog(Node):
    """Exponential fog by the distance to the viewer, from FillFront's position buffer.

    opacity = min(1 - exp(-tau), max_opacity), colour' = mix(colour, fog, opacity), where
    tau is the optical depth of the ray from ``start`` to the pixel's distance d:
    ``exp``: tau = density * max(d - start, 0); ``exp_height``: the density falls off
    as exp(-height_falloff * (y - height_base)) with the world height y along the ray,
    integrated in closed form; ``exp_sun``: as exp, and the fog colour gains
    sun_color * sun_strength * max(cos(angle to the sun), 0) ^ sun_power.
    The background (position w = 0) is infinitely far: with ``fog_background`` it
    takes max_opacity (exp_height looking up: the finite integral to infinity), else
    it is untouched. Alpha (coverage) is composited as the fog laid over the pixel:
    alpha' = mix(alpha, 1, opacity), so a fogged transparent background becomes as
    opaque as its fog. density 0 returns the input bit for bit.
    """

    category = "Lighting"
    color = Input("texture", doc="FillFront color (linear HDR)")
    position = Input("texture", doc="FillFront position (view space, w = 1 on geometry)")
    camera = Input("camera", None, doc="the camera FillFront used (exp_height and exp_sun need it)")
    sun = Input("light", None, doc="exp_sun: a directional light; when linked, its direction and its colour "
                                   "times its intensity replace sun_direction and sun_color")
    technique = Input("enum", "exp", choices=TECHNIQUES, doc="exp, exp_height (height falloff) or exp_sun")
    density = Input("float", 0.05, min=0.0, max=1e6, doc="extinction per world unit (exp_height: at "
                                                         "height_base); 0: no fog")
    fog_color = Input("color", (0.5, 0.6, 0.7, 1.0), doc="the fog's colour (linear)")
    start = Input("float", 0.0, min=0.0, max=1e30, doc="fog-free distance in front of the camera")
    height_falloff = Input("float", 0.5, min=0.0, max=1e4,
                           doc="exp_height: density falls by a factor e per 1 / falloff units of height")
    height_base = Input("float", 0.0, min=-1e9, max=1e9, doc="exp_height: world height where the density is "
                                                             "`density`")
    sun_color = Input("color", (1.0, 0.85, 0.6, 1.0), doc="exp_sun: colour of the light scattered towards "
                                                          "the viewer")
    sun_power = Input("float", 8.0, min=0.0, max=1e4, doc="exp_sun: how tightly the glow hugs the sun")
    sun_strength = Input("float", 1.0, min=0.0, max=1e4, doc="exp_sun: multiplies sun_color")
    sun_direction = Input("vec3", (-0.45, -1.0, -0.35), min=-1e6, max=1e6,
                          doc="exp_sun: the way sunlight travels (world space, as DirectionalLight)")
    max_opacity = Input("float", 1.0, min=0.0, max=1.0, doc="the most the fog may cover")
    fog_background = Input("bool", True, doc="fog the background too (as infinitely far)")
    output = Output("texture")

    def declare(self, env, color, **pins):
        return {"output": env.like(color)}

    def evaluate(self, ctx, color, position, camera, sun, technique, density, fog_color, start, height_falloff,
                 height_base, sun_color, sun_power, sun_strength, sun_direction, max_opacity, fog_background):
        if density == 0.0 or max_opacity == 0.0:
            return color.retain()  # no fog: the input itself
        if camera is None and technique != "exp":
            raise ctx.error("camera", f"{technique} fog needs the camera: link the one FillFront used")
        if position.size != color.size:
            raise ctx.error("position", f"position is {position.size[0]}x{position.size[1]}, colour "
                                        f"{color.size[0]}x{color.size[1]}: they must match")
        w, h = color.size
        uniforms = {"density": density, "fogColor": tuple(fog_color[:3]), "start": start,
                    "maxOpacity": max_opacity, "fogBackground": int(fog_background), "falloff": height_falloff,
                    "sunPower": sun_power}
        uniforms.update(_camera_uniforms(camera, w / h, height_base))
        if technique == "exp_sun":
            uniforms.update(_sun_uniforms(ctx, camera, sun, sun_direction, sun_color, sun_strength))
        else:
            uniforms.update(sunView=(0.0, 0.0, -1.0), sunColor=(0.0, 0.0, 0.0))
        out = ctx.texture(color.size, color.format, color.encoding)
        ctx.run_pass("fog.glsl", out, inputs={"colors": Sample(color, "nearest"),
                                              "positions": Sample(position, "nearest")},
                     uniforms=uniforms, defines={"FOG_TECHNIQUE": Fog.technique.index(technique)})
        return out


def _camera_uniforms(camera, aspect: float, height_base: float) -> dict:
    if camera is None:
        return {"tP": np.eye(4), "upView": (0.0, 1.0, 0.0), "eyeHeight": 0.0}
    world = camera.world
    return {"tP": camera.projection(aspect), "upView": tuple(world[1, :3]),
            "eyeHeight": float(world[1, 3] - height_base)}


def _sun_uniforms(ctx, camera, sun, direction, color, strength) -> dict:
    """The direction towards the sun in view space and the glow's colour x strength (a linked
    light's colour includes its intensity, as it does for the front pass's shading)."""
    if sun is not None:
        if sun.kind != "directional":
            raise ctx.error("sun", f"the sun must be a directional light, got a {sun.kind} light")
        direction, color = sun.direction, sun.color
    d = np.asarray(direction, np.float64)
    if np.linalg.norm(d) < 1e-12:
        raise ctx.error("sun_direction", "the sun direction must not be zero")
    towards = camera.view[:3, :3] @ (-d / np.linalg.norm(d))
    return {"sunView": tuple(towards), "sunColor": tuple(float(c) * strength for c in color[:3])}
