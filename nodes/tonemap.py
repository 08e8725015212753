"""ToneMap: exposure, a filmic tone curve, colour correction and a vignette in one pass."""
from __future__ import annotations

import math

from mre_graph import Input, Node, Output

CURVES = ("hable", "reinhard", "aces", "neutral", "none")
HABLE_DEFAULTS = {"a": 0.15, "b": 0.50, "c": 0.10, "d": 0.20, "e": 0.02, "f": 0.30}  # Hable's published constants
HABLE_WHITE = 11.2
HABLE_EXPOSURE_BIAS = 2.0
LUMINANCE_RANGE = (1e-10, 1e10)  # what auto exposure divides by (a black frame must not give 1/0)
LUMA_WEIGHTS = (0.2126, 0.7152, 0.0722)  # Rec. 709, applied to the sRGB-encoded values


def hable_terms(a: float, b: float, c: float, d: float, e: float, f: float) -> tuple[float, float, float, float, float]:
    """Hable's curve ((x(ax+cb)+de) / (x(ax+b)+df)) - e/f over one denominator, up to the factor 1/f:
    x (p x + q) / (x (a x + b) + d f); returns (p, q, a, b, d f)."""
    return a * (f - e), b * (c * f - e), a, b, d * f


def hable_unscaled(x: float, terms: tuple[float, float, float, float, float]) -> float:
    p, q, a, b, df = terms
    return x * (p * x + q) / (x * (a * x + b) + df)


def adapted_luminance(luminance: float, key: float) -> float:
    """The luminance auto exposure divides by: NaN means no information (exposure 2^ev), else clamped."""
    if math.isnan(luminance):
        return key
    return min(max(luminance, LUMINANCE_RANGE[0]), LUMINANCE_RANGE[1])


def srgb_encode(c: float) -> float:
    c = min(max(c, 0.0), 1.0)
    return 12.92 * c if c <= 0.0031308 else 1.055 * c ** (1.0 / 2.4) - 0.055


class ToneMap(Node):
    """Maps linear HDR colour to display-referred sRGB in one pass: exposure, tone curve,
    colour correction, vignette; alpha carries the input's coverage.

    Order of operations, per pixel:

    1. exposure: ``x = colour * 2^ev * key / luminance`` (auto exposure; the luminance is
       ``luminance_texture``'s texel when linked, else the ``luminance`` pin, whose default
       equals ``key``: exposure 1). NaN colour is black, negative values 0.
    2. tone curve ``hable`` (Uncharted 2: ``f(bias x) / f(white)``), ``reinhard``
       (extended, per channel, ``white`` maps to 1), ``aces`` (Hill's RRT + ODT fit),
       ``neutral`` (Khronos PBR Neutral) or ``none``; clamped to [0, 1].
    3. sRGB encoding.
    4. colour correction on the encoded colour, as an image editor's adjustments:
       HSV hue shift, saturation and value, then contrast around 0.5, then per-channel
       levels ``out_black + (out_white - out_black) * ((c - in_black) / (in_white - in_black))^(1/gamma)``;
       each step clamps to [0, 1].
    5. vignette: a mix towards ``vignette_color`` by ``amount * smoothstep`` of the distance
       from the centre (1 at the corners) between ``radius`` and ``radius + softness``.

    Output: RGBA16F, encoding ``display``, alpha = the input's alpha clamped to [0, 1] (NaN 0):
    the coverage FillFront writes (1 on geometry, the background's alpha elsewhere), so that
    a patch with a transparent background gives a display image with a matte.
    """

    category = "Filter"
    input = Input("texture", doc="linear HDR colour")
    luminance = Input("float", 0.18, min=0.0, max=1e10,
                      doc="adapted average luminance (the default equals key: exposure 1)")
    luminance_texture = Input("texture", None,
                              doc="1x1 texture with the adapted luminance in .r, read in the pass; wins over luminance")
    auto_exposure = Input("bool", True, doc="false: ignore luminance and luminance_texture (exposure 2^ev)")
    key = Input("float", 0.18, min=1e-6, max=100.0, doc="middle grey that the adapted luminance is mapped to")
    ev = Input("float", 0.0, min=-32.0, max=32.0, doc="manual exposure in stops, added to the automatic one")
    curve = Input("enum", "hable", choices=CURVES, doc="tone curve (none: clamp to [0, 1])")
    hable_a = Input("float", HABLE_DEFAULTS["a"], min=0.0, max=10.0, doc="hable: shoulder strength")
    hable_b = Input("float", HABLE_DEFAULTS["b"], min=0.0, max=10.0, doc="hable: linear strength")
    hable_c = Input("float", HABLE_DEFAULTS["c"], min=0.0, max=10.0, doc="hable: linear angle")
    hable_d = Input("float", HABLE_DEFAULTS["d"], min=1e-6, max=10.0, doc="hable: toe strength")
    hable_e = Input("float", HABLE_DEFAULTS["e"], min=0.0, max=10.0, doc="hable: toe numerator")
    hable_f = Input("float", HABLE_DEFAULTS["f"], min=1e-6, max=10.0, doc="hable: toe denominator")
    hable_white = Input("float", HABLE_WHITE, min=1e-3, max=1e4, doc="hable: linear white point (maps to 1)")
    hable_exposure_bias = Input("float", HABLE_EXPOSURE_BIAS, min=1e-3, max=1e3,
                                doc="hable: exposure multiplier before the curve")
    reinhard_white = Input("float", 4.0, min=1e-3, max=1e4, doc="reinhard: the value that maps to 1")
    hue_shift = Input("float", 0.0, min=-180.0, max=180.0, doc="HSV hue rotation in degrees")
    saturation = Input("float", 1.0, min=0.0, max=4.0, doc="HSV saturation multiplier")
    value = Input("float", 1.0, min=0.0, max=4.0, doc="HSV value (brightness) multiplier")
    contrast = Input("float", 1.0, min=0.0, max=4.0, doc="contrast around 0.5 (encoded)")
    levels_in_black = Input("vec3", (0.0, 0.0, 0.0), min=0.0, max=1.0, doc="levels: input black per channel")
    levels_in_white = Input("vec3", (1.0, 1.0, 1.0), min=0.0, max=1.0,
                            doc="levels: input white per channel (at or below input black: a step there)")
    levels_gamma = Input("vec3", (1.0, 1.0, 1.0), min=0.01, max=100.0,
                         doc="levels: midtone gamma per channel (> 1 brightens)")
    levels_out_black = Input("vec3", (0.0, 0.0, 0.0), min=0.0, max=1.0, doc="levels: output black per channel")
    levels_out_white = Input("vec3", (1.0, 1.0, 1.0), min=0.0, max=1.0, doc="levels: output white per channel")
    vignette_amount = Input("float", 0.0, min=0.0, max=1.0, doc="vignette strength (0: off)")
    vignette_radius = Input("float", 0.6, min=0.0, max=2.0,
                            doc="where the vignette starts, as a fraction of the centre-corner distance")
    vignette_softness = Input("float", 0.4, min=0.0, max=2.0, doc="width of the ramp to full strength")
    vignette_roundness = Input("float", 1.0, min=0.0, max=1.0,
                               doc="1: a circle, 0: an ellipse fitting the frame")
    vignette_color = Input("color", (0.0, 0.0, 0.0, 1.0), doc="what the corners fade to (linear, or '#rrggbb')")
    output = Output("texture", doc="display-encoded RGBA16F, alpha = the input's coverage", display=True)

    def declare(self, env, input, **pins):
        return {"output": env.like(input, format="rgba16f", encoding="display")}

    def evaluate(self, ctx, input, luminance, luminance_texture, auto_exposure, key, ev, curve, **pins):
        uniforms = {"exposureScale": (key if auto_exposure else 1.0) * 2.0 ** ev}
        inputs = {"src": input}
        use_texture = auto_exposure and luminance_texture is not None
        if use_texture:
            if luminance_texture.size != (1, 1):
                w, h = luminance_texture.size
                raise ctx.error("luminance_texture", f"expected a 1x1 texture (luminance in .r), got {w}x{h}")
            inputs["luminanceTexture"] = luminance_texture
            uniforms["key"] = key
        else:
            uniforms["luminance"] = adapted_luminance(luminance, key) if auto_exposure else 1.0
        uniforms.update(curve_uniforms(ctx, curve, pins))
        steps = color_correction_steps(pins)
        uniforms.update(color_correction_uniforms(pins, steps))
        vignetting = pins["vignette_amount"] > 0.0
        if vignetting:
            uniforms.update(vignette_uniforms(pins, input.size))
        defines = {"TONEMAP_CURVE": ToneMap.curve.index(curve), "TONEMAP_LUMINANCE_TEXTURE": use_texture,
                   "TONEMAP_VIGNETTE": vignetting, **{f"TONEMAP_{step.upper()}": on for step, on in steps.items()}}
        out = ctx.texture(input.size, "rgba16f", "display")
        ctx.run_pass("tonemap.glsl", out, inputs=inputs, uniforms=uniforms, defines=defines, last=True)
        return out


def curve_uniforms(ctx, curve: str, pins: dict) -> dict:
    """The uniforms of the chosen curve (the others are not compiled in)."""
    if curve == "hable":
        terms = hable_terms(*(pins[f"hable_{k}"] for k in "abcdef"))
        white = hable_unscaled(pins["hable_white"], terms)
        if not white > 1e-9:
            value = white / pins["hable_f"]
            raise ctx.error("hable_white", f"the curve at the white point must be positive, got {value:.3g}")
        return {"hableNumerator": terms[:2], "hableDenominator": terms[2:],
                "hableBias": pins["hable_exposure_bias"], "hableScale": 1.0 / white}
    if curve == "reinhard":
        return {"reinhardWhite2": pins["reinhard_white"] ** 2}
    return {}


def color_correction_steps(pins: dict) -> dict[str, bool]:
    """Which colour-correction steps are not neutral (the others are not compiled in)."""
    levels = {"levels_in_black": 0.0, "levels_in_white": 1.0, "levels_gamma": 1.0, "levels_out_black": 0.0,
              "levels_out_white": 1.0}
    return {"hsv": (pins["hue_shift"], pins["saturation"], pins["value"]) != (0.0, 1.0, 1.0),
            "contrast": pins["contrast"] != 1.0,
            "levels": any(tuple(pins[k]) != (v,) * 3 for k, v in levels.items())}


def color_correction_uniforms(pins: dict, steps: dict[str, bool]) -> dict:
    uniforms = {}
    if steps["hsv"]:
        uniforms.update(hueShift=pins["hue_shift"] / 360.0, saturation=pins["saturation"], value=pins["value"])
    if steps["contrast"]:
        uniforms["contrast"] = pins["contrast"]
    if steps["levels"]:
        black, white = pins["levels_in_black"], pins["levels_in_white"]
        uniforms.update(levelsInBlack=tuple(black),
                        levelsInRange=tuple(max(w - b, 1e-5) for b, w in zip(black, white)),
                        levelsInvGamma=tuple(1.0 / g for g in pins["levels_gamma"]),
                        levelsOutBlack=tuple(pins["levels_out_black"]),
                        levelsOutWhite=tuple(pins["levels_out_white"]))
    return uniforms


def vignette_uniforms(pins: dict, size: tuple[int, int]) -> dict:
    aspect = size[0] / size[1]
    return {"vignetteAmount": pins["vignette_amount"], "vignetteRadius": pins["vignette_radius"],
            "vignetteSoftness": max(pins["vignette_softness"], 1e-6),
            "vignetteStretch": 1.0 + (aspect - 1.0) * pins["vignette_roundness"],
            "vignetteColor": tuple(srgb_encode(c) for c in pins["vignette_color"][:3])}
