"""Blur: separable gaussian and box filters for any texture (colour, moments, masks)."""
from __future__ import annotations

import math

import numpy as np

from mre_graph import Input, Node, Output

MAX_RADIUS = 4096


def gaussian_weights(sigma: float, radius: int) -> np.ndarray:
    """Normalised float64 gaussian taps -radius..radius (sigma 0: the identity)."""
    if sigma <= 0.0 or radius == 0:
        w = np.zeros(2 * radius + 1)
        w[radius] = 1.0
        return w
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    return w / w.sum()


def box_weights(radius: float) -> tuple[np.ndarray, int]:
    """Normalised box taps for a (possibly fractional) half-width: whole taps within
    floor(radius), the two end taps weighted by the fraction left over."""
    whole = math.floor(radius)
    frac = radius - whole
    taps = whole + (1 if frac > 1e-9 else 0)
    w = np.ones(2 * taps + 1)
    if frac > 1e-9:
        w[0] = w[-1] = frac
    return w / w.sum(), taps


def blur_kernel(technique: str, radius: float, sigma: float) -> tuple[np.ndarray, int]:
    """The 1D kernel of a Blur node's pins: (weights, taps on each side)."""
    if technique == "box":
        return box_weights(radius)
    sigma = sigma if sigma > 0.0 else radius / 3.0  # radius is the 3-sigma support
    taps = min(MAX_RADIUS, math.ceil(3.0 * sigma - 1e-9)) if sigma > 0.0 else 0
    return gaussian_weights(sigma, taps), taps


class Blur(Node):
    """Separable blur with clamped (replicated) edges. ``gaussian``: sigma in pixels
    (0: radius / 3, so that radius is the 3-sigma support); ``box``: the mean over
    [-radius, radius], fractional radii weighting the end taps. Works on any format. A
    texture whose ``meta['tiles']`` gives a tile size (a cube shadow map's faces) is
    blurred tile by tile, clamped at each tile's edge."""

    category = "Filter"
    input = Input("texture", doc="texture to blur (any format, any size)")
    technique = Input("enum", "gaussian", choices=("gaussian", "box"))
    radius = Input("float", 3.0, min=0.0, max=float(MAX_RADIUS), doc="half-width in pixels")
    sigma = Input("float", 0.0, min=0.0, max=MAX_RADIUS / 3.0, doc="gaussian sigma in pixels (0: radius / 3)")
    output = Output("texture")

    def declare(self, env, input, **pins):
        return {"output": env.like(input)}

    def evaluate(self, ctx, input, technique, radius, sigma):
        weights, taps = blur_kernel(technique, radius, sigma)
        if taps == 0:  # the identity: hand on the input itself
            return input.retain()
        out = ctx.texture(input.size, input.format, input.encoding)
        out.meta = dict(input.meta)
        out.meta["filter_radius"] = float(input.meta.get("filter_radius", 0.0)) + taps  # shadow lookups bias by it
        # uploaded once while the weights stay the same (an upload into a texture the GPU may still
        # be reading stalls the pipeline)
        kernel = ctx.cached(("kernel", weights.tobytes()), lambda: ctx.keep(ctx.upload(weights.reshape(1, -1, 1),
                                                                                       "r32f")))
        tile = tuple(int(t) for t in input.meta.get("tiles", (0, 0)))
        middle = ctx.texture(input.size, input.format, input.encoding)
        try:
            for src, dst, step in ((input, middle, (1, 0)), (middle, out, (0, 1))):
                ctx.run_pass("blur.glsl", dst, inputs={"src": src, "weights": kernel},
                             uniforms={"stepdir": step, "radius": taps, "tile": tile})
        finally:
            middle.release()
        return out
