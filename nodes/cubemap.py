"""Cubemap: an environment as a GL cube map (six images, one equirectangular HDR, or a sky)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output
from mre_graph.imageio import ImageError, read_image, srgb_to_linear
from mre_graph.render.environment import Environment, face_directions, procedural_sky, sample_equirect

HALF_MAX = 65504.0
FACES = ("px", "nx", "py", "ny", "pz", "nz")


class Cubemap(Node):
    """An environment cube map for CubemapIllumination (and reflections).

    ``source: sky`` builds a procedural sky: a horizon -> zenith gradient, a flat
    ground colour below the horizon and a sun disc. ``equirect`` resamples one
    latitude-longitude image (EXR/HDR/PNG; the centre column looks down -z, the top
    row straight up). ``faces`` reads six images px, nx, py, ny, pz, nz (OpenGL cube
    layout, each seen from inside with its top row up). Files resolve relative to the
    patch; 8-bit images are sRGB-decoded.
    """

    category = "Source"
    source = Input("enum", "sky", choices=("sky", "equirect", "faces"))
    size = Input("int", 128, min=1, max=4096, doc="face resolution for sky and equirect")
    file = Input("path", None, doc="equirect: the latitude-longitude image")
    px = Input("path", None, doc="faces: the +x image")
    nx = Input("path", None, doc="faces: the -x image")
    py = Input("path", None, doc="faces: the +y image")
    ny = Input("path", None, doc="faces: the -y image")
    pz = Input("path", None, doc="faces: the +z image")
    nz = Input("path", None, doc="faces: the -z image")
    zenith = Input("color", (0.25, 0.45, 0.9, 1.0), doc="sky: colour straight up")
    horizon = Input("color", (0.8, 0.85, 0.9, 1.0), doc="sky: colour at the horizon")
    ground = Input("color", (0.3, 0.27, 0.24, 1.0), doc="sky: colour below the horizon")
    sun_direction = Input("vec3", (-0.45, -1.0, -0.35), doc="sky: the way sunlight travels")
    sun_color = Input("color", (1.0, 0.95, 0.85, 1.0))
    sun_intensity = Input("float", 50.0, min=0.0, doc="sky: sun disc radiance multiplier (0: no sun)")
    sun_size = Input("float", 2.0, min=0.01, max=90.0, doc="sky: sun disc diameter in degrees")
    intensity = Input("float", 1.0, min=0.0, doc="multiplies the whole environment")
    cubemap = Output("cubemap")

    def evaluate(self, ctx, source, size, file, px, nx, py, ny, pz, nz, zenith, horizon, ground,
                 sun_direction, sun_color, sun_intensity, sun_size, intensity):
        if source == "sky":
            if np.linalg.norm(sun_direction) < 1e-12:
                raise ctx.error("sun_direction", "the sun direction must not be zero")
            faces = procedural_sky(face_directions(size), zenith[:3], horizon[:3], ground[:3], sun_direction,
                                   sun_color[:3], sun_intensity, sun_size)
        elif source == "equirect":
            if not file:
                raise ctx.error("file", "source 'equirect' needs a file")
            faces = sample_equirect(_read(ctx, "file", file), face_directions(size))
        else:
            images = [_read(ctx, name, path) for name, path in zip(FACES, (px, nx, py, ny, pz, nz))]
            sizes = {im.shape[:2] for im in images}
            if len(sizes) != 1 or images[0].shape[0] != images[0].shape[1]:
                raise ctx.error("px", f"the six faces must be square and of one size, got {sorted(sizes)}")
            faces = np.stack(images)
        # stored as half floats: radiance beyond 65504 is clamped (and counted so in the irradiance)
        faces = np.clip(np.nan_to_num(faces * intensity, nan=0.0), 0.0, HALF_MAX).astype(np.float32)
        rgba = np.concatenate([faces, np.ones(faces.shape[:3] + (1,), np.float32)], axis=-1)
        return Environment(ctx.cube_texture(rgba), faces)


def _read(ctx, pin: str, path) -> np.ndarray:
    if not path:
        raise ctx.error(pin, "source 'faces' needs all six images px, nx, py, ny, pz, nz")
    try:
        pixels, encoding = read_image(ctx.path(path))
    except ImageError as exc:
        raise ctx.error(pin, str(exc)) from None
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    return srgb_to_linear(rgb) if encoding == "srgb" else rgb
