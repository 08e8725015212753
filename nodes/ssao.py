"""SSAO (hemisphere and horizon techniques) and CubemapIllumination."""
from __future__ import annotations

import math

from mre_graph import Input, Node, Output, Sample


class SSAO(Node):
    """Screen-space ambient occlusion from FillFront's position and normal buffers.

    ``hemisphere`` (the default): cosine-weighted directions in the normal's hemisphere,
    each marched in ``sample_steps`` steps out to ``radius`` (the seed's interleaved SSAO
    family; ``sample_steps: 1`` is the classic one point per direction, biased towards
    open because a point only finds occluders nearer than itself). A step counts as inside
    a solid between the depth buffer's surface and the solid's far side: link FillFront's
    ``back`` (the nearest back faces) for the far side, else it is guessed (``thickness``),
    which is wrong on thin handles and on big bodies alike (RMSE against ray-traced AO
    0.03 with back, 0.06 without, on the scenes of benchmarks/bench_ssao.py). A direction
    that passes behind a far side into space nothing on screen shows counts half.
    ``horizon``: horizon-based cosine-weighted visibility per screen slice (GTAO class;
    it reads no back faces). Both rotate their samples per pixel in a 4x4 interleave that
    the depth- and normal-aware blur removes. The defaults (hemisphere, 16 directions x 8
    steps, half resolution, blurred) meet RMSE <= 0.03 and an occluded-pixel bias under 0.02
    at radius 0.5 and 1.0 on four scenes, two of them scanned meshes, one held out of tuning.
    Output: AO in [0, 1] (1 = open), full resolution; 1 on the background and where
    the GI flag is 0. Hemisphere directions leaving the screen count half, like hidden space
    (an open pixel at the border stays 1); horizon's count as open.
    """

    category = "Lighting"
    position = Input("texture", doc="FillFront position (view space)")
    normal = Input("texture", doc="FillFront normal (view space, alpha = GI flag)")
    camera = Input("camera", doc="the camera FillFront used")
    back = Input("texture", None, doc="FillFront back (optional): the visible solids' far sides, so that "
                                      "hemisphere knows how thick occluders are instead of guessing (thickness)")
    technique = Input("enum", "hemisphere", choices=("horizon", "hemisphere"))
    radius = Input("float", 0.5, min=1e-9, doc="occlusion radius in world units")
    directions = Input("int", 2, min=1, max=64, doc="horizon: slices through the view vector")
    steps = Input("int", 8, min=1, max=64, doc="horizon: steps per side of a slice")
    samples = Input("int", 16, min=1, max=256, doc="hemisphere: sample directions")
    sample_steps = Input("int", 8, min=1, max=64,
                         doc="hemisphere: samples along each direction (1: the classic point-sampled SSAO, "
                             "cheaper and biased towards open)")
    bias = Input("float", 0.01, min=0.0, max=1.0,
                 doc="hemisphere: depth tolerance and origin lift, as a fraction of the radius")
    thickness = Input("float", 1.0, min=0.01, max=1000.0,
                      doc="hemisphere without back: how far behind the depth buffer's surface (in radii) a "
                          "sample still counts as inside, fading out from half of it: larger finds big "
                          "occluders, smaller keeps thin foreground objects from casting halos")
    falloff = Input("float", 1.0, min=0.0, max=1.0,
                    doc="horizon: fade from falloff * radius to radius (1: a hard cut at the radius)")
    intensity = Input("float", 1.0, min=0.0, max=4.0, doc="ao' = 1 - intensity * (1 - ao)")
    power = Input("float", 1.0, min=0.01, max=16.0, doc="ao' = ao' ^ power")
    resolution = Input("enum", "half", choices=("half", "full"), doc="resolution of the AO samples")
    blur = Input("bool", True, doc="depth- and normal-aware blur (removes the interleave pattern)")
    blur_radius = Input("int", 2, min=0, max=8, doc="blur window half-width in AO pixels")
    depth_tolerance = Input("float", 0.03, min=1e-6, max=10.0,
                            doc="blur: relative depth difference that halves a tap's weight")
    ao = Output("texture", doc="ambient occlusion, 1 = unoccluded")

    # How the technique passes' threads map to AO pixels (a diagnostic switch for benchmarks,
    # not a pin: both give the same AO). "deinterleaved": each 4x4 interleave phase is one
    # block of the raw texture, so neighbouring threads sample alike (cache-friendly).
    thread_layout = "deinterleaved"

    def declare(self, env, position, **pins):
        return {"ao": env.like(position, format="r16f", encoding="data")}

    def evaluate(self, ctx, position, normal, camera, back, technique, radius, directions, steps, samples, sample_steps,
                 bias, thickness, falloff, intensity, power, resolution, blur, blur_radius, depth_tolerance):
        w, h = position.size
        scale = 2 if resolution == "half" else 1
        aw, ah = (w + scale - 1) // scale, (h + scale - 1) // scale
        deinterleaved = self.thread_layout == "deinterleaved"
        defines = {"MRE_SSAO_DEINTERLEAVED": 1} if deinterleaved else {}
        # (ao, view z, octahedral normal): the blur reads one texel per tap
        size = (4 * -(-aw // 4), 4 * -(-ah // 4)) if deinterleaved else (aw, ah)
        raw = ctx.texture(size, "rgba32f", "data")
        inputs = {"positions": Sample(position, "nearest"), "normals": Sample(normal, "nearest")}
        common = {"tP": camera.projection(w / h), "scale": scale, "intensity": intensity, "power": power}
        out = ctx.texture((w, h), "r16f", "data")
        try:
            if technique == "horizon":
                own = {"directions": directions, "steps": steps, "falloff": falloff}
            else:
                own = {"directions": samples, "steps": sample_steps, "bias": bias, "thickness": thickness}
            extra = {}
            if back is not None and technique == "hemisphere":
                extra = {"backs": Sample(back, "nearest")}
            ctx.run_pass(f"ssao_{technique}.glsl", raw, inputs=dict(inputs, **extra),
                         uniforms=dict(common, radius=radius, **own),
                         defines=dict(defines, MRE_SSAO_BACK=1) if extra else defines)
            if blur and blur_radius > 0:
                ctx.run_pass("ssao_blur.glsl", out, inputs=dict(inputs, ao=Sample(raw, "nearest")),
                             uniforms=dict(common, radius=blur_radius, depthTolerance=depth_tolerance),
                             defines=defines)
            else:
                ctx.run_pass("ssao_finish.glsl", out, inputs=dict(inputs, ao=Sample(raw, "nearest")),
                             uniforms=common, defines=defines)
        finally:
            raw.release()
        return out


class CubemapIllumination(Node):
    """Ambient light from a cube map, by the world-space normal, scaled by AO.

    out = color * mix(1, ao, ao_strength)
          + ao * (diffuse * E(n) / pi + specular * L(reflect(-v, n)))
    E(n) is the cube map's irradiance (order-2 spherical harmonics, exact for
    constant and linear environments), L the radiance seen in the mirror direction
    (``roughness`` picks a blurrier mip level). The front pass stores lit colour, not
    albedo, so ``diffuse`` plays the albedo's part. Background and GI = 0 pixels keep
    their colour.

    With FillFront's ``ambient`` linked, pixels whose material kept its ambient light apart
    (PBR materials: their environment, or the light's uniform ambient, weighted by metallic,
    roughness and occlusion) take that light instead of the formula's, occluded by ao alone:
    out = color * mix(1, ao, ao_strength) + ao * ambient (GI = 0: color + ambient).
    """

    category = "Lighting"
    color = Input("texture", doc="FillFront color")
    position = Input("texture", doc="FillFront position")
    normal = Input("texture", doc="FillFront normal (alpha = GI flag)")
    cubemap = Input("cubemap", doc="the environment")
    camera = Input("camera", doc="the camera FillFront used (normals back to world space)")
    ao = Input("texture", None, doc="SSAO output (none: no occlusion)")
    ambient = Input("texture", None, doc="FillFront's ambient: the materials' own ambient light, to occlude")
    diffuse = Input("color", (0.5, 0.5, 0.5, 1.0), doc="irradiance multiplier (the albedo's part)")
    specular = Input("float", 0.0, min=0.0, doc="mirror reflection strength")
    roughness = Input("float", 0.0, min=0.0, max=1.0, doc="0 sharp .. 1 the coarsest mip level")
    ao_strength = Input("float", 1.0, min=0.0, max=1.0, doc="how much AO darkens the existing colour")
    output = Output("texture")

    def declare(self, env, color, **pins):
        return {"output": env.like(color)}

    def evaluate(self, ctx, color, position, normal, cubemap, camera, ao, ambient, diffuse, specular, roughness,
                 ao_strength):
        out = ctx.texture(color.size, color.format, color.encoding)
        lod = roughness * math.log2(max(cubemap.size, 1))
        inputs = {"colors": Sample(color, "nearest"), "positions": Sample(position, "nearest"),
                  "normals": Sample(normal, "nearest"), "environment": Sample(cubemap.texture, "mipmap"),
                  "shTable": Sample(cubemap.sh_texture, "nearest")}
        if ao is not None:
            inputs["aos"] = Sample(ao, "nearest")
        if ambient is not None:
            inputs["ambients"] = Sample(ambient, "nearest")
        uniforms = {"tVI": camera.world, "hasAO": int(ao is not None), "hasAmbient": int(ambient is not None),
                    "diffuse": tuple(diffuse[:3]), "specular": specular, "lod": lod, "aoStrength": ao_strength}
        ctx.run_pass("cubemap_illumination.glsl", out, inputs=inputs, uniforms=uniforms)
        return out
