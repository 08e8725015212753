"""Transforms: float64 4x4 NumPy matrices, column-vector convention (``p_world = W @ p_object``).

Right-handed world, y up; cameras look down their -z axis (OpenGL).
"""
from __future__ import annotations

import math

import numpy as np


def translate(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


def scale(s) -> np.ndarray:
    return np.diag([*np.broadcast_to(np.asarray(s, np.float64), (3,)), 1.0])


def rotate_euler(degrees) -> np.ndarray:
    """Rotation by x, then y, then z degrees (applied in that order to the object)."""
    rx, ry, rz = np.radians(np.asarray(degrees, np.float64))
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    x = np.array([[1, 0, 0, 0], [0, cx, -sx, 0], [0, sx, cx, 0], [0, 0, 0, 1]])
    y = np.array([[cy, 0, sy, 0], [0, 1, 0, 0], [-sy, 0, cy, 0], [0, 0, 0, 1]])
    z = np.array([[cz, -sz, 0, 0], [sz, cz, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    return z @ y @ x


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """The view matrix (world -> camera) of a camera at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    forward = target - eye
    if np.linalg.norm(forward) < 1e-12:
        raise ValueError("camera position and target coincide")
    forward /= np.linalg.norm(forward)
    side = np.cross(forward, up)
    if np.linalg.norm(side) < 1e-9:  # looking along up: pick another up
        side = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    true_up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fov_y_degrees: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL projection (clip z in [-w, w])."""
    f = 1.0 / math.tan(math.radians(fov_y_degrees) / 2.0)
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1] = f / aspect, f
    p[2, 2] = (far + near) / (near - far)
    p[2, 3] = 2.0 * far * near / (near - far)
    p[3, 2] = -1.0
    return p


def orthographic(left, right, bottom, top, near, far) -> np.ndarray:
    p = np.eye(4)
    p[0, 0], p[1, 1], p[2, 2] = 2 / (right - left), 2 / (top - bottom), -2 / (far - near)
    p[:3, 3] = -(right + left) / (right - left), -(top + bottom) / (top - bottom), -(far + near) / (far - near)
    return p


def normal_matrix(m: np.ndarray) -> np.ndarray:
    """Inverse transpose of the upper 3x3: transforms normals correctly under non-uniform scale."""
    return np.linalg.inv(m[:3, :3]).T


def rotations_euler(degrees: np.ndarray) -> np.ndarray:
    """:func:`rotate_euler`'s 3x3 part for (n, 3) angles at once: (n, 3, 3)."""
    r = np.radians(np.asarray(degrees, np.float64).reshape(-1, 3))
    (cx, cy, cz), (sx, sy, sz) = np.cos(r).T, np.sin(r).T
    return np.stack([cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx,
                     sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx,
                     -sy, cy * sx, cy * cx], axis=1).reshape(-1, 3, 3)  # Rz @ Ry @ Rx written out


def repeat_to(values: np.ndarray, count: int) -> np.ndarray:
    """A spread of k values repeated to ``count`` (vvvv slicing: value i is ``values[i % k]``); one
    value is a broadcast view, not ``count`` copies."""
    if len(values) == count:
        return values
    if len(values) == 1:
        return np.broadcast_to(values, (count,) + values.shape[1:])
    return values[np.arange(count) % len(values)]


def trs_many(translations: np.ndarray, rotations: np.ndarray, scales: np.ndarray, count: int | None = None
             ) -> np.ndarray:
    """:func:`trs` of ``count`` instances at once, (count, 4, 4) float64 (to within rounding). Each
    input is (k, 3); shorter ones repeat (vvvv slicing), and each rotation is computed once
    however often it repeats."""
    t, r, s = (np.asarray(a, np.float64).reshape(-1, 3) for a in (translations, rotations, scales))
    count = max(len(t), len(r), len(s)) if count is None else count
    linear = rotations_euler(r)
    out = np.zeros((count, 4, 4))
    if len(r) == 1 and len(s) == 1:
        out[:, :3, :3] = linear[0] * s[0]
    else:
        out[:, :3, :3] = repeat_to(linear, count) * repeat_to(s, count)[:, None, :]
    out[:, :3, 3] = repeat_to(t, count)
    out[:, 3, 3] = 1.0
    return out


def normal_matrices(m: np.ndarray) -> np.ndarray:
    """:func:`normal_matrix` of (n, 4, 4) matrices at once: (n, 3, 3), the cofactor matrix over the
    determinant (the inverse transpose written out, several times faster than a batched inverse
    of small matrices)."""
    a = np.asarray(m, np.float64)[:, :3, :3]
    c0, c1, c2 = a[:, :, 0], a[:, :, 1], a[:, :, 2]
    cof = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=2)  # columns: cofactors
    det = np.einsum("ni,ni->n", c0, cof[:, :, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        return cof / det[:, None, None]
