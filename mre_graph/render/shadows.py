"""Shadow spaces: how a shadow map was rendered, and the frusta fitted to a scene."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .transforms import look_at, orthographic, perspective

PADDING = 1.02  # frustum margin around the scene bounds


@dataclass(frozen=True)
class ShadowSpace:
    """How a shadow map was rendered: world -> light view -> clip, and the linear depth range.

    Stored depth is d = (z - near) / (far - near), with z the distance along the light's
    view axis (orthographic) or from the light (perspective).
    """

    view: np.ndarray
    projection: np.ndarray
    near: float
    far: float
    kind: str  # orthographic | perspective

    def uniforms(self) -> dict[str, Any]:
        return {"tLV": self.view, "tLP": self.projection, "lightKind": 0 if self.kind == "orthographic" else 1,
                "depthNear": float(self.near), "depthFar": float(self.far)}

    def depth(self, points_world: np.ndarray) -> np.ndarray:
        """The stored depth of world points (float64, for tests and tools)."""
        v = points_world @ self.view[:3, :3].T + self.view[:3, 3]
        z = -v[..., 2] if self.kind == "orthographic" else np.linalg.norm(v, axis=-1)
        return (z - self.near) / (self.far - self.near)


def _corners(bounds: np.ndarray) -> np.ndarray:
    lo, hi = bounds
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def fit_directional(bounds: np.ndarray, direction, near_far=(0.0, 0.0)) -> ShadowSpace:
    """An orthographic frustum along ``direction`` that holds the whole box ``bounds``
    (a given near/far, measured from the frustum's start, replaces the fitted depth range)."""
    lo, hi = bounds
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    d = np.asarray(direction, np.float64)
    view = look_at(centre - d * 2 * radius, centre)
    v = _corners(bounds) @ view[:3, :3].T + view[:3, 3]
    x0, y0 = v[:, :2].min(axis=0)
    x1, y1 = v[:, :2].max(axis=0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half = max(x1 - x0, y1 - y0, 1e-6) / 2 * PADDING
    depth = -v[:, 2]
    pad = (depth.max() - depth.min()) * (PADDING - 1) + 1e-6
    near, far = depth.min() - pad, depth.max() + pad
    if near_far[1] > near_far[0]:
        near, far = depth.min() - pad + near_far[0], depth.min() - pad + near_far[1]
    proj = orthographic(cx - half, cx + half, cy - half, cy + half, near, far)
    return ShadowSpace(view, proj, near, far, "orthographic")


def fit_point(bounds: np.ndarray, position, target, fov: float, near_far=(0.0, 0.0)) -> ShadowSpace:
    """A perspective frustum from ``position`` towards ``target`` (default: the bounds' centre)
    whose depth range holds the bounds (a light inside the bounds gets a near plane of far/10^4),
    unless ``near_far`` gives it."""
    lo, hi = bounds
    eye = np.asarray(position, np.float64)
    aim = (lo + hi) / 2 if target is None else np.asarray(target, np.float64)
    if np.linalg.norm(aim - eye) < 1e-9:
        aim = eye + np.array([0.0, -1.0, 0.0])
    view = look_at(eye, aim)
    dist = np.linalg.norm(_corners(bounds) - eye, axis=1)
    far = float(dist.max()) * PADDING + 1e-6
    inside = np.all(eye >= lo) and np.all(eye <= hi)
    near = far * 1e-4 if inside else max(float(dist.min()) / PADDING * 0.5, far * 1e-4)
    if near_far[1] > near_far[0]:
        near, far = near_far
    return ShadowSpace(view, perspective(fov, 1.0, near, far), near, far, "perspective")
