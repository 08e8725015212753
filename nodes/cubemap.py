"""Cubemap: an environment as a GL cube map (six images, one equirectangular HDR, or a sky)."""
from __future__ import annotations

import numpy as np

from mre_graph import Input, Node, Output, Sample
from mre_graph.render import Environment, ImageError, face_directions, read_image, sample_equirect, srgb_to_linear

HALF_MAX = 65504.0
SKY_EXPONENT = 0.6  # the gradient's horizon -> zenith shape: (up)^0.6
FACES = ("px", "nx", "py", "ny", "pz", "nz")


class Cubemap(Node):
    """An environment cube map for CubemapIllumination (and reflections).

    ``source: sky`` builds a procedural sky on the GPU: a horizon -> zenith gradient, a
    flat ground colour below the horizon and a sun disc. ``equirect`` resamples one
    latitude-longitude image (EXR/HDR/PNG; the centre column looks down -z, the top
    row straight up). ``faces`` reads six images px, nx, py, ny, pz, nz (OpenGL cube
    layout, each seen from inside with its top row up). Files resolve relative to the
    patch; 8-bit images are sRGB-decoded. The irradiance (order-2 spherical harmonics, for
    CubemapIllumination's diffuse term) is projected on the GPU too: nothing is read back.
    Radiance is stored as half floats (clamped to 65504).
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
            atlas = self._sky(ctx, size, zenith, horizon, ground, sun_direction, sun_color, sun_intensity, sun_size,
                              intensity)
        else:
            atlas = ctx.upload(_atlas_rows(self._file_faces(ctx, source, size, file, (px, nx, py, ny, pz, nz))
                                           * intensity), "rgba16f")
        try:
            cube = ctx.cube_texture_from(atlas)
            return Environment(cube, ctx.keep(irradiance(ctx, atlas)))
        finally:
            atlas.release()

    @staticmethod
    def _sky(ctx, size, zenith, horizon, ground, sun_direction, sun_color, sun_intensity, sun_size, intensity):
        """The procedural sky, evaluated on the GPU straight into the face atlas."""
        d = np.asarray(sun_direction, np.float64)
        length = float(np.linalg.norm(d))
        if not length > 1e-12:
            raise ctx.error("sun_direction", "the sun direction must not be zero")
        atlas = ctx.texture((size, 6 * size), "rgba16f")
        ctx.run_pass("sky.glsl", atlas, uniforms={
            "faceSize": size, "zenith": tuple(zenith[:3]), "horizon": tuple(horizon[:3]), "ground": tuple(ground[:3]),
            "toSun": tuple(-d / length), "sunRadiance": tuple(np.minimum(np.asarray(sun_color[:3]) * sun_intensity,
                                                                          HALF_MAX)),
            "sunRadius": max(sun_size / 2, 1e-6), "exponent": SKY_EXPONENT, "intensity": min(intensity, HALF_MAX)})
        return atlas

    @staticmethod
    def _file_faces(ctx, source, size, file, paths) -> np.ndarray:
        if source == "equirect":
            if not file:
                raise ctx.error("file", "source 'equirect' needs a file")
            return sample_equirect(_read(ctx, "file", file), face_directions(size))
        images = [_read(ctx, name, path) for name, path in zip(FACES, paths)]
        sizes = {im.shape[:2] for im in images}
        if len(sizes) != 1 or images[0].shape[0] != images[0].shape[1]:
            raise ctx.error("px", f"the six faces must be square and of one size, got {sorted(sizes)}")
        return np.stack(images)


def _atlas_rows(faces: np.ndarray) -> np.ndarray:
    """(6, n, n, 3) faces as the n x 6n atlas the GPU passes use (face f's row j at atlas row f*n+j,
    counted from the bottom as GL does; ``upload`` takes top row first, hence the flip). Radiance
    is stored as half floats: beyond 65504 it is clamped, NaN becomes 0."""
    n = faces.shape[1]
    rgb = np.clip(np.nan_to_num(faces, nan=0.0, posinf=HALF_MAX), 0.0, HALF_MAX).reshape(6 * n, n, 3)
    return np.concatenate([rgb, np.ones((6 * n, n, 1))], axis=-1)[::-1].astype(np.float32)


def irradiance(ctx, atlas):
    """E(n) / pi of the environment in the atlas as 9 spherical-harmonic coefficients (9 x 1
    RGBA32F), projected on the GPU in two passes (8 x 8 tiles, then their sum)."""
    n = atlas.size[0]
    tiles_x, tiles_y = -(-n // 8), -(-atlas.size[1] // 8)
    tiles = ctx.texture((9 * tiles_x, tiles_y), "rgba32f", "data")
    try:
        ctx.run_pass("sh_project.glsl", tiles, inputs={"atlas": Sample(atlas, "nearest")},
                     uniforms={"faceSize": n, "tilesX": tiles_x})
        sh = ctx.texture((9, 1), "rgba32f", "data")
        ctx.run_pass("sh_sum.glsl", sh, inputs={"tiles": Sample(tiles, "nearest")}, uniforms={"tilesX": tiles_x})
    finally:
        tiles.release()
    return sh


def _read(ctx, pin: str, path) -> np.ndarray:
    if not path:
        raise ctx.error(pin, "source 'faces' needs all six images px, nx, py, ny, pz, nz")
    try:
        pixels, encoding = read_image(ctx.path(path))
    except ImageError as exc:
        raise ctx.error(pin, str(exc)) from None
    rgb = pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    return srgb_to_linear(rgb) if encoding == "srgb" else rgb
