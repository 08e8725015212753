"""DoF: depth of field from the colour and position buffers (artist and thin-lens CoC)."""
from __future__ import annotations

import math

from mre_graph import Input, Node, Output, Sample

MODES = ("artist", "physical")
RESOLUTIONS = {"full": 1, "half": 2, "quarter": 4}
TILE = 8  # setup pixels per side of a near-field tile


def physical_coc_scale(focal_length: float, f_number: float, focus: float, sensor_height: float,
                       unit_mm: float, image_height: int) -> float:
    """The thin lens' CoC radius in pixels for an infinitely far point.

    Diameter on the sensor c = A f |z - F| / (z (F - f)), A = f / N; in pixels
    c / sensor_height * image_height; the radius at depth z is this value times |1 - F / z|.
    """
    aperture = focal_length / f_number
    return aperture * focal_length / (focus * unit_mm - focal_length) / sensor_height * image_height / 2.0


class DoF(Node):
    """Depth of field: a gather filter driven by the circle of confusion (CoC) of each pixel.

    The CoC comes from the view-space depth z of the position buffer. ``physical``: the
    thin lens, diameter A f |z - F| / (z (F - f)) on the sensor with A = f / f_number,
    scaled to pixels by sensor_height. ``artist``: max_radius * clamp((|z - F| -
    focus_range) / z, 0, 1), the same curve with a sharp band of +-focus_range around the
    focus and max_radius reached at infinity. Radii are capped at max_radius.
    The filter works at 1/``resolution`` and keeps the near and far fields apart: a
    blurred background does not bleed over an in-focus foreground, a blurred foreground
    spreads over what is behind it, and bright highlights become discs. In-focus pixels
    come out as they came in. Output ``coc``: the signed radius in pixels (negative in
    front of the focus plane).
    """

    category = "Filter"
    color = Input("texture", doc="FillFront color (linear HDR)")
    position = Input("texture", doc="FillFront position (view space, w = 1 on geometry)")
    mode = Input("enum", "artist", choices=MODES, doc="artist (focus range, max radius) or physical (thin lens)")
    focus_distance = Input("float", 10.0, min=1e-6, max=1e30,
                           doc="distance of the sharp plane along the view axis (scene units; 1e30: infinity)")
    focus_range = Input("float", 0.0, min=0.0, max=1e30, doc="artist: depth on each side of the focus that "
                                                              "stays sharp")
    focal_length = Input("float", 50.0, min=0.1, max=1e5, doc="physical: focal length f in mm")
    f_number = Input("float", 2.8, min=0.1, max=1e4, doc="physical: f-number N (aperture diameter f / N)")
    sensor_height = Input("float", 24.0, min=0.1, max=1e4, doc="physical: sensor height in mm (the image height)")
    unit_mm = Input("float", 1000.0, min=1e-9, max=1e12, doc="physical: millimetres per scene unit (1000: metres)")
    max_radius = Input("float", 16.0, min=0.0, max=256.0, doc="the largest CoC radius, in pixels (artist: the "
                                                              "radius at infinity); 0: no blur")
    samples = Input("int", 32, min=4, max=512, doc="gather taps per pixel")
    resolution = Input("enum", "half", choices=tuple(RESOLUTIONS), doc="resolution of the gather")
    output = Output("texture")
    coc = Output("texture", doc="signed CoC radius in pixels (r32f), negative in front of the focus")

    def declare(self, env, color, **pins):
        return {"output": env.like(color), "coc": env.like(color, format="r32f", encoding="data")}

    def evaluate(self, ctx, color, position, mode, focus_distance, focus_range, focal_length, f_number,
                 sensor_height, unit_mm, max_radius, samples, resolution):
        if position.size != color.size:
            raise ctx.error("position", f"position is {position.size[0]}x{position.size[1]}, colour "
                                        f"{color.size[0]}x{color.size[1]}: they must match")
        if mode == "physical" and focus_distance * unit_mm <= focal_length:
            raise ctx.error("focus_distance", f"a lens of {focal_length} mm cannot focus closer than its focal "
                                              f"length ({focal_length / unit_mm:g} scene units)")
        w, h = color.size
        if mode == "physical":
            scale_px = physical_coc_scale(focal_length, f_number, focus_distance, sensor_height, unit_mm, h)
        else:
            scale_px = max_radius
        common = {"focus": focus_distance, "cocScale": scale_px, "focusRange": focus_range, "maxRadius": max_radius}
        defines = {"DOF_MODE": DoF.mode.index(mode)}
        outputs = {}
        if ctx.wants("coc"):
            outputs["coc"] = ctx.texture((w, h), "r32f", "data")
            ctx.run_pass("dof_coc.glsl", outputs["coc"], inputs={"positions": Sample(position, "nearest")},
                         uniforms=common, defines=defines)
        if ctx.wants("output"):
            if max_radius <= 0.0:
                outputs["output"] = color.retain()
            else:
                outputs["output"] = self._filter(ctx, color, position, common, defines, samples,
                                                 RESOLUTIONS[resolution])
        return outputs

    @staticmethod
    def _filter(ctx, color, position, common, defines, samples, scale):
        w, h = color.size
        gw, gh = -(-w // scale), -(-h // scale)
        tw, th = -(-gw // TILE), -(-gh // TILE)
        max_radius_g = common["maxRadius"] / scale
        setup = ctx.texture((gw, gh), "rgba16f")
        tiles = ctx.texture((tw, th), "r16f", "data")
        near_max = ctx.texture((tw, th), "r16f", "data")
        background = ctx.texture((gw, gh), "rgba16f")
        near = ctx.texture((gw, gh), "rgba16f")
        out = ctx.texture((w, h), color.format, color.encoding)
        frame = {"colors": Sample(color, "nearest"), "positions": Sample(position, "nearest")}
        try:
            ctx.run_pass("dof_setup.glsl", setup, inputs=frame, uniforms=dict(common, scale=scale), defines=defines)
            ctx.run_pass("dof_tiles.glsl", tiles, inputs={"src": Sample(setup, "nearest")},
                         uniforms={"tile": TILE, "reach": 0}, defines={"DOF_DILATE": 0})
            reach = max(1, math.ceil(max_radius_g / TILE))
            ctx.run_pass("dof_tiles.glsl", near_max, inputs={"src": Sample(tiles, "nearest")},
                         uniforms={"tile": TILE, "reach": reach}, defines={"DOF_DILATE": 1})
            ctx.run_pass("dof_gather.glsl", [background, near],
                         inputs={"setup": Sample(setup, "nearest"), "tiles": Sample(near_max, "nearest")},
                         uniforms={"samples": samples, "tile": TILE, "maxRadiusG": max_radius_g})
            ctx.run_pass("dof_composite.glsl", out,
                         inputs=dict(frame, background=Sample(background, "nearest"),
                                     nearField=Sample(near, "linear")),
                         uniforms=dict(common, scale=scale), defines=defines)
        except BaseException:
            out.release()
            raise
        finally:
            for t in (setup, tiles, near_max, background, near):
                t.release()
        return out
