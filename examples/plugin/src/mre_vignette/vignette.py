"""Vignette: pulls an image towards a colour near its edges, as a lens darkens its corners."""
from __future__ import annotations

from mre_graph import Input, Node, Output

MRE_API = "2"

# Resolved against this file's folder first (the package's own shaders/), then the shader path.
SHADER = "shaders/vignette.glsl"


class Vignette(Node):
    """Darkens (or tints) an image towards its edges by the distance from its centre.

    The distance r is 0 at the centre and 1 at the middle of the nearest edge of the frame
    (``roundness`` 1: a circle in pixels, measured in half the shorter side) or of each edge
    (``roundness`` 0: an ellipse with the frame's aspect). Each pixel moves towards ``color``
    by ``amount x smoothstep(radius, radius + softness, r)``; alpha is kept. One pass, one
    texel read per pixel: a non-finite pixel stays in its pixel.
    """

    category = "Filter"
    input = Input("texture", doc="image to vignette (any format; its encoding is kept)")
    amount = Input("float", 0.6, min=0.0, max=1.0, doc="how far the edges go towards color (0: the input)")
    radius = Input("float", 0.7, min=0.0, max=4.0, doc="distance r where the falloff starts (1: mid-edge)")
    softness = Input("float", 0.8, min=1e-3, max=8.0, doc="width of the falloff in r")
    roundness = Input("float", 1.0, min=0.0, max=1.0, doc="1: a circle in pixels; 0: the frame's ellipse")
    color = Input("color", (0.0, 0.0, 0.0), doc="the colour the edges go towards, in the image's encoding")
    output = Output("texture", doc="the vignetted image")

    def declare(self, env, input, **pins):
        return {"output": env.like(input)}  # the input's size and format

    def evaluate(self, ctx, input, amount, radius, softness, roundness, color):
        if amount == 0.0:  # nothing to do: hand on the input itself
            return input.retain()
        out = ctx.texture(input.size, input.format, input.encoding)
        out.meta = dict(input.meta)
        ctx.run_pass(SHADER, out, inputs={"src": input},
                     uniforms={"amount": amount, "radius": radius, "softness": softness, "roundness": roundness,
                               "tint": tuple(color[:3])})
        return out
