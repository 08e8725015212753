"""Image sources and simple filters: LoadImage, Pattern, Exposure, Blend."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, TextureSpec
from mre_graph.render import ImageError, read_image, srgb_to_linear

FLOAT_FORMATS = ("rgba16f", "rgba32f")


class LoadImage(Node):
    """Loads a PNG, JPEG, EXR or Radiance HDR file into a linear RGBA texture.

    8-bit files are sRGB-decoded (``colorspace: auto``) unless told ``linear``;
    EXR and HDR files are linear already. Re-loads when the file changes.
    """

    category = "Source"
    path = Input("path", doc="image file, relative to the patch")
    colorspace = Input("enum", "auto", choices=("auto", "srgb", "linear"),
                       doc="how 8/16-bit values are encoded (auto: sRGB)")
    format = Input("enum", "rgba16f", choices=FLOAT_FORMATS, doc="texture format")
    output = Output("texture")
    size = Output("vec2", doc="width, height in pixels")

    def declare(self, env, format, **pins):
        return {"output": TextureSpec(None, format)}  # the file's size: known once it is read

    def evaluate(self, ctx, path, colorspace, format):
        file = ctx.path(path)
        try:
            pixels, encoding = read_image(file)
        except ImageError as exc:
            raise ctx.error("path", str(exc)) from None
        if encoding == "srgb" and colorspace != "linear":
            colour = min(3, pixels.shape[2]) if pixels.shape[2] != 2 else 1
            pixels = pixels.copy()
            pixels[..., :colour] = srgb_to_linear(pixels[..., :colour])
        rgba = _to_rgba(pixels)
        tex = ctx.upload(rgba, format)
        return {"output": tex, "size": (float(tex.width), float(tex.height))}


def _to_rgba(pixels: np.ndarray) -> np.ndarray:
    h, w, c = pixels.shape
    out = np.ones((h, w, 4), np.float32)
    if c in (1, 2):  # grey (+ alpha)
        out[..., :3] = pixels[..., :1]
        if c == 2:
            out[..., 3] = pixels[..., 1]
    else:
        out[..., :min(c, 4)] = pixels[..., :4]
    return out


class Pattern(Node):
    """A procedural test image: checker, gradient, uv, noise or solid colour."""

    category = "Source"
    kind = Input("enum", "checker", choices=("checker", "gradient", "uv", "noise", "solid"))
    color_a = Input("color", (0.05, 0.05, 0.05, 1.0), doc="first colour")
    color_b = Input("color", (0.9, 0.9, 0.9, 1.0), doc="second colour")
    cells = Input("float", 8.0, min=1e-3, doc="checker cells across the width")
    seed = Input("int", 0, doc="noise seed")
    width = Input("int", 0, min=0, max=16384, doc="pixels (0: the render width)")
    height = Input("int", 0, min=0, max=16384, doc="pixels (0: the render height)")
    format = Input("enum", "rgba16f", choices=FLOAT_FORMATS)
    output = Output("texture")

    def declare(self, env, width, height, format, **pins):
        return {"output": TextureSpec((width or env.size[0], height or env.size[1]), format)}

    def evaluate(self, ctx, kind, color_a, color_b, cells, seed, width, height, format):
        size = (width or ctx.size[0], height or ctx.size[1])
        out = ctx.texture(size, format)
        ctx.run_pass("pattern.glsl", out, uniforms={"kind": Pattern.kind.index(kind), "color_a": color_a,
                                                   "color_b": color_b,
                                                   "cells": cells, "seed": seed})
        return out


class Exposure(Node):
    """Scales an HDR image by 2^stops (alpha untouched)."""

    category = "Filter"
    input = Input("texture", doc="linear HDR image")
    stops = Input("float", 0.0, min=-64.0, max=64.0, doc="exposure change in stops")
    output = Output("texture")

    def declare(self, env, input, **pins):
        return {"output": env.like(input)}

    def evaluate(self, ctx, input, stops):
        out = ctx.texture(input.size, input.format, input.encoding)
        ctx.run_pass("exposure.glsl", out, inputs={"src": input}, uniforms={"stops": stops})
        return out


class Blend(Node):
    """Combines two images: mix (a..b by amount), add, multiply or max. ``b`` is sampled
    by texture coordinate, so it may have another size (a 1x1 texture acts as a constant)."""

    category = "Filter"
    a = Input("texture")
    b = Input("texture")
    mode = Input("enum", "mix", choices=("mix", "add", "multiply", "max"))
    amount = Input("float", 0.5, min=0.0, max=1.0, doc="mix: weight of b; add: scale of b")
    output = Output("texture")

    def declare(self, env, a, **pins):
        return {"output": env.like(a)}

    def evaluate(self, ctx, a, b, mode, amount):
        out = ctx.texture(a.size, a.format, a.encoding)
        ctx.run_pass("blend.glsl", out, inputs={"tex_a": a, "tex_b": b},
                     uniforms={"mode": Blend.mode.index(mode), "amount": amount})
        return out
