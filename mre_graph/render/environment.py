"""Environment maps on the CPU (float64): cube-map texel directions, procedural skies,
equirectangular sampling and irradiance as order-2 spherical harmonics.

Cube faces follow OpenGL: +X, -X, +Y, -Y, +Z, -Z; texel (i, j) of a face (row j of
the uploaded data) has face coordinates sc = 2 (i + 0.5) / N - 1, tc = 2 (j + 0.5) / N - 1.
"""
from __future__ import annotations

import math

import numpy as np

# Ramamoorthi & Hanrahan: irradiance E(n) = sum_l A_l sum_m c_lm Y_lm(n), A = (pi, 2pi/3, pi/4)
BAND = np.array([math.pi] + [2 * math.pi / 3] * 3 + [math.pi / 4] * 5)


def face_directions(n: int) -> np.ndarray:
    """Unit directions of every texel centre, shape (6, n, n, 3)."""
    c = (np.arange(n) + 0.5) / n * 2 - 1
    sc, tc = np.meshgrid(c, c)  # [row j, column i]
    one = np.ones_like(sc)
    faces = [np.stack(f, -1) for f in (
        (one, -tc, -sc), (-one, -tc, sc), (sc, one, tc), (sc, -one, -tc), (sc, -tc, one), (-sc, -tc, -one))]
    d = np.stack(faces)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def texel_solid_angles(n: int) -> np.ndarray:
    """The exact solid angle of every texel, shape (6, n, n); they sum to 4 pi."""
    edges = np.arange(n + 1) / n * 2 - 1

    def area(x, y):
        return np.arctan2(x * y, np.sqrt(x * x + y * y + 1))
    x0, y0 = np.meshgrid(edges[:-1], edges[:-1])
    x1, y1 = np.meshgrid(edges[1:], edges[1:])
    w = area(x0, y0) - area(x0, y1) - area(x1, y0) + area(x1, y1)
    return np.broadcast_to(w, (6, n, n))


def sh9(d: np.ndarray) -> np.ndarray:
    """The first nine real spherical harmonics at unit directions ``d`` (..., 3) -> (..., 9)."""
    d = np.asarray(d, np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.full_like(x, 0.282095), 0.488603 * y, 0.488603 * z, 0.488603 * x,
                     1.092548 * x * y, 1.092548 * y * z, 0.315392 * (3 * z * z - 1), 1.092548 * x * z,
                     0.546274 * (x * x - y * y)], axis=-1)


def irradiance_sh(faces: np.ndarray) -> np.ndarray:
    """Coefficients (9, 3) such that sum_k c_k Y_k(n) = E(n) / pi: the diffuse radiance of a
    white Lambertian surface with normal n lit by the environment ``faces`` (6, n, n, 3)."""
    n = faces.shape[1]
    basis = sh9(face_directions(n)) * texel_solid_angles(n)[..., None]
    coeffs = np.einsum("fijk,fijc->kc", basis, faces[..., :3].astype(np.float64))
    return coeffs * (BAND / math.pi)[:, None]


def eval_sh(coeffs: np.ndarray, d: np.ndarray) -> np.ndarray:
    return sh9(d) @ coeffs


def sample_equirect(image: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Bilinear lookup in a latitude-longitude image (row 0 = straight up, column 0 = -x
    ... the centre column looks down -z), wrapping in longitude."""
    h, w = image.shape[:2]
    u = (np.arctan2(d[..., 0], -d[..., 2]) / (2 * math.pi) + 0.5) * w - 0.5
    v = np.arccos(np.clip(d[..., 1], -1, 1)) / math.pi * h - 0.5
    x0, y0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fx, fy = (u - x0)[..., None], (v - y0)[..., None]
    img = image.astype(np.float64)

    def at(x, y):
        return img[np.clip(y, 0, h - 1), np.mod(x, w)]
    return ((at(x0, y0) * (1 - fx) + at(x0 + 1, y0) * fx) * (1 - fy)
            + (at(x0, y0 + 1) * (1 - fx) + at(x0 + 1, y0 + 1) * fx) * fy)


class Environment:
    """A cube map on the GPU with its irradiance (order-2 spherical harmonics of E(n) / pi in a
    9 x 1 RGBA32F texture); both computed on the GPU, read back on request."""

    def __init__(self, texture, sh_texture):
        self.texture = texture  # OwnedTexture over a moderngl.TextureCube, RGBA16F, mip-mapped
        self.sh_texture = sh_texture  # pooled Texture, 9 x 1: coefficient k in texel k

    @property
    def size(self) -> int:
        return self.texture.size[0]

    @property
    def faces(self) -> np.ndarray:
        """(6, n, n, 3) float32 radiance read back from the GPU (tests and tools)."""
        n = self.size
        return np.stack([np.frombuffer(self.texture.gl.read(f, alignment=1), np.float16).reshape(n, n, 4)[..., :3]
                         for f in range(6)]).astype(np.float32)

    @property
    def sh(self) -> np.ndarray:
        """(9, 3) float64 coefficients such that sum_k c_k Y_k(n) = E(n) / pi."""
        return self.sh_texture.read()[0, :, :3].astype(np.float64)
