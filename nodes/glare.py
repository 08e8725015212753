"""Glare: bright pass, multi-scale bloom over a downsample/upsample chain, and light streaks.

The node's passes are planned first (:func:`plan_glare`, a pure function of the image size
and the pins), then run; the NumPy reference in the tests and the plain-moderngl runner in
the benchmark execute the same plan.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mre_graph import Input, Node, Output, Sample

RESOLUTIONS = {"half": 2, "quarter": 4}
MAX_STREAKS = 8
INPUT, OUTPUT, GLARE = "input", "output", "glare"


@dataclass(frozen=True)
class GlarePass:
    """One pass of the plan: a shader writing ``targets`` (texture names) of one size."""

    shader: str
    targets: tuple[str, ...]
    size: tuple[int, int]
    inputs: dict[str, str]  # sampler -> texture name
    uniforms: dict[str, Any] = field(default_factory=dict)
    defines: dict[str, Any] = field(default_factory=dict)


def level_sizes(size: tuple[int, int], factor: int, levels: int) -> list[tuple[int, int]]:
    """Bloom level sizes: the first ``1/factor`` of ``size``, each next one half (rounded up);
    at most ``levels``, and no level after the first 1x1 one."""
    w, h = -(-size[0] // factor), -(-size[1] // factor)
    sizes = [(w, h)]
    while len(sizes) < levels and (w, h) != (1, 1):
        w, h = -(-w // 2), -(-h // 2)
        sizes.append((w, h))
    return sizes


def streak_level(length_px: float, factor: int, samples: int) -> int:
    """The finest level whose texels are no smaller than the streak's tap spacing."""
    spacing = length_px / (factor * samples * samples)
    return math.ceil(math.log2(spacing)) if spacing > 1.0 else 0


def streak_directions(count: int, angle: float) -> list[tuple[float, float]]:
    """Unit vectors of the rays, evenly spread from ``angle`` degrees (counter-clockwise from +x)."""
    return [(math.cos(math.radians(angle) + 2 * math.pi * k / count),
             math.sin(math.radians(angle) + 2 * math.pi * k / count)) for k in range(count)]


def plan_glare(size: tuple[int, int], *, threshold: float, knee: float, clamp: float, resolution: str,
               levels: int, radius: float, intensity: float, tint, streaks: int, streak_angle: float,
               streak_length: float, streak_attenuation: float, streak_intensity: float, streak_samples: int,
               glare_output: bool = False) -> list[GlarePass]:
    """The passes of a Glare node on an image of ``size``, in order. Textures are named:
    ``input``, ``level{i}`` (bright part at 1/(factor 2^i)), ``up{i}`` (bloom up to level i),
    ``rays`` and ``streaks``, ``output`` and ``glare``.

    Levels count from half resolution whatever ``resolution`` says: ``quarter`` skips the
    half-resolution level and gives its share to the next, so both resolutions show the
    same spread and differ only in the finest detail."""
    factor = RESOLUTIONS[resolution]
    skipped = int(math.log2(factor)) - 1  # half-resolution levels not computed
    sizes = level_sizes(size, factor, max(levels - skipped, 1))
    plan = [GlarePass("glare_bright.glsl", ("level0",), sizes[0], {"src": INPUT},
                      {"threshold": threshold, "knee": knee * threshold, "ceiling": clamp}, {"FACTOR": factor})]
    for i in range(1, len(sizes)):
        plan.append(GlarePass("glare_down.glsl", (f"level{i}",), sizes[i], {"src": f"level{i - 1}"}))
    coarse = f"level{len(sizes) - 1}"
    for i in range(len(sizes) - 2, -1, -1):
        # the finest level also carries the skipped levels' shares: (1 - r) (1 + r + ...) = 1 - r^(skipped + 1)
        mix = radius ** (skipped + 1) if i == 0 else radius
        plan.append(GlarePass("glare_up.glsl", (f"up{i}",), sizes[i], {"fine": f"level{i}", "coarse": coarse},
                              {"radius": mix}))
        coarse = f"up{i}"
    gain = tuple(c * intensity for c in tint[:3])
    composite = {"bloomGain": gain, "bloomScale": float(factor), "streakGain": (0.0, 0.0, 0.0),
                 "streakScale": float(factor)}
    inputs = {"src": INPUT, "bloom": coarse}
    has_streaks = streaks > 0 and streak_intensity > 0.0
    if has_streaks:
        length_px = streak_length * size[1]
        level = min(streak_level(length_px, factor, streak_samples), len(sizes) - 1)
        scale = factor * 2 ** level
        w, h = sizes[level]
        n = streak_samples * streak_samples
        common = {"directions": streak_directions(streaks, streak_angle), "spacing": length_px / scale / n}
        defines = {"SAMPLES": streak_samples, "COUNT": streaks}
        plan.append(GlarePass("glare_streak.glsl", ("rays",), (w, h * streaks), {"src": f"level{level}"},
                              dict(common, decay=streak_attenuation ** (1.0 / n)), dict(defines, STAGE=1)))
        plan.append(GlarePass("glare_streak.glsl", ("streaks",), (w, h), {"src": "rays"},
                              dict(common, decay=streak_attenuation ** (streak_samples / n)), dict(defines, STAGE=2)))
        composite.update(streakGain=tuple(c * streak_intensity for c in tint[:3]), streakScale=float(scale))
        inputs["streaks"] = "streaks"
    targets = (OUTPUT, GLARE) if glare_output else (OUTPUT,)
    plan.append(GlarePass("glare_composite.glsl", targets, size, inputs, composite,
                          {"HAS_STREAKS": has_streaks, "GLARE_OUTPUT": glare_output}))
    return plan


class Glare(Node):
    """Bloom and light streaks added to an HDR image (the seed's glare by unc).

    The bright part (max channel above ``threshold``, a soft ``knee`` around it, scaled
    down to at most ``clamp``; NaN and infinite pixels add nothing) is blurred over
    ``levels`` levels from half resolution down, each half the size of the one before;
    going back up, each level keeps (1 - ``radius``) of itself and ``radius`` of the wider
    result. ``resolution: quarter`` skips the half-resolution level (its share goes to the
    next): the same spread, less fine detail, about half the cost. ``streaks`` > 0 adds
    that many rays from each bright spot (``streak_angle``, ``streak_length`` as a
    fraction of the image height, ``streak_attenuation`` the weight at a ray's end
    relative to its start), two passes of ``streak_samples`` taps each.
    output = input + tint * (intensity * bloom + streak_intensity * streaks).

    Every filter is a normalised non-negative kernel, so the added light is bounded:
    per pixel, glare <= (intensity + streak_intensity) * max(tint) * clamp, and its mean
    is (intensity + streak_intensity) * tint * the bright part's mean, up to edge effects.
    """

    category = "Filter"
    input = Input("texture", doc="linear HDR image")
    threshold = Input("float", 1.0, min=0.0, max=65504.0, doc="brightness (max channel) where glare starts")
    knee = Input("float", 0.5, min=0.0, max=1.0, doc="soft knee half-width, a fraction of the threshold (0: hard)")
    clamp = Input("float", 1000.0, min=1e-3, max=65504.0,
                  doc="brightest value (max channel) entering the glare: bounds fireflies")
    resolution = Input("enum", "quarter", choices=tuple(RESOLUTIONS),
                       doc="size of the first level computed (quarter: the half-size level is skipped)")
    levels = Input("int", 6, min=1, max=16,
                   doc="bloom levels from half size down, each half the size of the one before")
    radius = Input("float", 0.7, min=0.0, max=1.0,
                   doc="spread: the share of the wider levels at each level (0: only the first level)")
    intensity = Input("float", 0.05, min=0.0, max=100.0, doc="bloom strength")
    tint = Input("color", (1.0, 1.0, 1.0, 1.0), doc="colour of the added light (bloom and streaks)")
    streaks = Input("int", 4, min=0, max=MAX_STREAKS, doc="rays from each bright spot (0: none)")
    streak_angle = Input("float", 45.0, min=-360.0, max=360.0, doc="direction of the first ray, degrees from +x")
    streak_length = Input("float", 0.3, min=0.0, max=4.0, doc="ray length, a fraction of the image height")
    streak_attenuation = Input("float", 0.01, min=1e-6, max=1.0,
                               doc="weight at a ray's end relative to its start (1: even)")
    streak_intensity = Input("float", 0.05, min=0.0, max=100.0, doc="streak strength")
    streak_samples = Input("int", 8, min=2, max=32, doc="taps per streak pass (a ray has samples^2 taps)")
    output = Output("texture", doc="input + glare")
    glare = Output("texture", doc="the added light alone")

    def declare(self, env, input, **pins):
        sizes = {name: p.size for p in plan_glare(input.size, glare_output=True, **pins) for name in p.targets}
        return {"output": env.like(input, size=sizes[OUTPUT]), "glare": env.like(input, size=sizes.get(GLARE))}

    def evaluate(self, ctx, input, **pins):
        plan = plan_glare(input.size, glare_output=ctx.wants("glare"), **pins)
        textures = {INPUT: input}
        try:
            for p in plan:
                for name in p.targets:
                    fmt = input.format if name in (OUTPUT, GLARE) else "rgba16f"
                    textures[name] = ctx.texture(p.size, fmt, input.encoding)
                inputs = {sampler: Sample(textures[name], "linear") for sampler, name in p.inputs.items()}
                ctx.run_pass(p.shader, [textures[name] for name in p.targets], inputs=inputs, uniforms=p.uniforms,
                             defines=p.defines)
        finally:
            for name, tex in textures.items():
                if name not in (INPUT, OUTPUT, GLARE):
                    tex.release()
        return {name: textures[name] for name in (OUTPUT, GLARE) if name in textures}
