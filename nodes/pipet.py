"""Pipet: read texture values back to the CPU at a spread of pixels (as vvvv's Pipet)."""
from __future__ import annotations

import hashlib

import numpy as np

from mre_graph import Input, Node, Output

MAX_POINTS = 1_000_000
ROW = 4096  # coordinates per row of the gather texture (any spread length fits the device's limits)


class Pipet(Node):
    """Reads the texels under a spread of pixel coordinates (x from the left, y from the top;
    coordinates outside the image clamp to its edge). One GPU gather, one small readback."""

    category = "Analysis"
    input = Input("texture", doc="texture to read")
    pixels = Input("vec2", (0.0, 0.0), spread=True, doc="pixel coordinates (spread, up to 1,000,000)")
    color = Output("vec4", spread=True, doc="texel values, one per coordinate")

    def evaluate(self, ctx, input, pixels):
        if not pixels:
            return {"color": []}
        if len(pixels) > MAX_POINTS:
            raise ctx.error("pixels", f"{len(pixels)} coordinates: at most {MAX_POINTS} are read at once")
        w, h = input.size
        xy = np.floor(np.asarray(pixels, np.float64))
        xy[:, 0] = np.clip(xy[:, 0], 0, w - 1)
        xy[:, 1] = np.clip(h - 1 - xy[:, 1], 0, h - 1)  # to OpenGL's bottom-up rows
        n = len(pixels)
        width = min(n, ROW)
        rows = -(-n // width)
        grid = np.zeros((rows * width, 2), np.float32)
        grid[:n] = xy
        key = ("coords", grid.shape, hashlib.sha1(grid.tobytes()).digest())  # uploaded once while they stay
        coords = ctx.cached(key, lambda: ctx.keep(ctx.upload(grid.reshape(rows, width, 2), "rg32f")))
        out = ctx.texture((width, rows), "rgba32f")
        try:
            ctx.run_pass("pipet.glsl", out, inputs={"src": input, "coords": coords})
            values = out.read().reshape(-1, 4)[:n]
        finally:
            out.release()
        return {"color": [tuple(float(c) for c in v) for v in values]}
