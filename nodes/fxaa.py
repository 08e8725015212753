"""FXAA: fast approximate anti-aliasing on display-referred colour, the last pass of a frame."""
from __future__ import annotations

from dataclasses import dataclass

from mre_graph import Input, Node, Output, Sample, TextureSpec

@dataclass(frozen=True)
class SearchSchedule:
    """Step lengths (texels) of the search along an edge: ``ones`` steps of 1, one of 1.5, ``twos``
    of 2, one of 4 and ``final``, which is also the guess taken when the search finds no end.
    More steps find the ends of longer, flatter edges."""

    ones: int
    twos: int
    final: float

    @property
    def steps(self) -> tuple[float, ...]:
        return (1.0,) * self.ones + (1.5,) + (2.0,) * self.twos + (4.0, self.final)

    def defines(self) -> dict[str, object]:
        return {"FXAA_ONES": self.ones, "FXAA_TWOS": self.twos, "FXAA_FINAL": float(self.final)}


PRESETS: dict[str, SearchSchedule] = {
    "low": SearchSchedule(0, 0, 12.0),     # 1.5 4 12
    "medium": SearchSchedule(1, 1, 12.0),  # 1 1.5 2 4 12
    "high": SearchSchedule(1, 4, 8.0),     # 1 1.5 2 2 2 2 4 8
    "ultra": SearchSchedule(5, 4, 8.0),    # 1 1 1 1 1 1.5 2 2 2 2 4 8
}


def search_reach(preset: str) -> float:
    """How far (texels) the edge search of a preset can look from a pixel."""
    return sum(PRESETS[preset].steps)


class FXAA(Node):
    """Anti-aliases a display-referred image in one pass (FXAA 3.11 class).

    Per pixel: the luma contrast of the 4 neighbours against ``edge_threshold`` (relative
    to the brightest) and ``edge_threshold_min`` (absolute) decides whether there is an edge;
    the 3x3 second differences give its direction; a search along it (``preset``: the step
    lengths) finds its ends, and the pixel blends with its neighbour across the edge by how
    near the nearer end is (up to half a pixel). A pixel standing out of its neighbourhood
    (sub-pixel aliasing) blends by up to ``subpix`` instead, whichever is more.
    Luma is Rec. 709 weights on the encoded rgb, or the input's alpha where the input says
    it holds luma (``meta["alpha"] == "luma"``: a node of one's own may store it there). Values are
    treated as display-referred and clamped to [0, 1]; flat areas pass unchanged.
    Output: encoding ``display``; alpha = the input's coverage, blended along edges as the
    colour is (1 where the input's alpha held luma).
    """

    category = "Filter"
    input = Input("texture", doc="display-referred colour (ToneMap's output)")
    preset = Input("enum", "high", choices=tuple(PRESETS), doc="edge search quality: more steps, longer edges")
    edge_threshold = Input("float", 0.063, min=0.0, max=1.0,
                           doc="local luma contrast, relative to the brightest, below which a pixel is left alone")
    edge_threshold_min = Input("float", 0.0312, min=0.0, max=1.0,
                               doc="absolute local luma contrast below which a pixel is left alone")
    subpix = Input("float", 0.5, min=0.0, max=1.0,
                   doc="sub-pixel blend: fixes near-45-degree edges and thin detail (0: off; 1: softest)")
    output = Output("texture", doc="anti-aliased display colour, alpha = coverage", display=True)

    def declare(self, env, input, **pins):
        return {"output": env.like(input, format=_output_format(input), encoding="display")}

    def evaluate(self, ctx, input, preset, edge_threshold, edge_threshold_min, subpix):
        out = ctx.texture(input.size, _output_format(input), "display")
        schedule = PRESETS[preset]
        defines = {"FXAA_LUMA_IN_ALPHA": input.meta.get("alpha") == "luma", **schedule.defines()}
        ctx.run_pass("fxaa.glsl", out, inputs={"src": Sample(input, "linear", "clamp")},
                     uniforms={"edgeThreshold": edge_threshold, "edgeThresholdMin": edge_threshold_min,
                               "subpix": subpix, "searchSteps": len(schedule.steps)}, defines=defines, last=True)
        out.meta = {k: v for k, v in input.meta.items() if k != "alpha"}
        return out


def _output_format(input) -> str:
    """The input's format where it has four channels (alpha is coverage), else RGBA16F."""
    spec = TextureSpec.of(input)
    return spec.format if spec.components == 4 else "rgba16f"
