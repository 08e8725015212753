"""Pipet: read texture values back to the CPU at a spread of pixels (as vvvv's Pipet)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output


class Pipet(Node):
    """Reads the texels under a spread of pixel coordinates (x from the left, y from the top;
    coordinates outside the image clamp to its edge). One GPU gather, one small readback."""

    category = "Analysis"
    input = Input("texture", doc="texture to read")
    pixels = Input("vec2", (0.0, 0.0), spread=True, doc="pixel coordinates (spread)")
    color = Output("vec4", spread=True, doc="texel values, one per coordinate")

    def evaluate(self, ctx, input, pixels):
        if not pixels:
            return {"color": []}
        w, h = input.size
        xy = np.floor(np.asarray(pixels, np.float64))
        xy[:, 0] = np.clip(xy[:, 0], 0, w - 1)
        xy[:, 1] = np.clip(h - 1 - xy[:, 1], 0, h - 1)  # to OpenGL's bottom-up rows
        coords = ctx.upload(xy.reshape(1, -1, 2).astype(np.float32), "rg32f")
        out = ctx.texture((len(pixels), 1), "rgba32f")
        try:
            ctx.run_pass("pipet.glsl", out, inputs={"src": input, "coords": coords})
            values = out.read()[0]
        finally:
            coords.release()
            out.release()
        return {"color": [tuple(float(c) for c in v) for v in values]}
