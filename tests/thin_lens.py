"""Thin-lens ground truth for depth of field: the average of many front-pass renders.

Each render looks from a point of the lens aperture (a disc in the camera's image plane)
with the lens shift that keeps the focus plane fixed on screen (accumulation-buffer DoF):
a camera moved by (ax, ay) in its own plane gets shift = (P00 ax / F, P11 ay / F).
A point at depth z then moves on screen by a disc whose radius in pixels is
(H / 2) cot(fov / 2) (A / 2) |z - F| / (z F) for an aperture of diameter A, the thin lens'
CoC radius when A matches it (see :func:`aperture_for`).
"""
from __future__ import annotations

import math

import numpy as np

GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def aperture_points(count: int, diameter: float) -> np.ndarray:
    """``count`` points evenly spread over a disc of ``diameter`` (golden-angle spiral), (count, 2)."""
    i = np.arange(count)
    r = 0.5 * diameter * np.sqrt((i + 0.5) / count)
    return np.stack([r * np.cos(i * GOLDEN_ANGLE), r * np.sin(i * GOLDEN_ANGLE)], -1)


def aperture_for(coc_radius_at_infinity: float, focus: float, fov: float, image_height: int) -> float:
    """The aperture diameter (scene units) whose accumulated blur of an infinitely far point
    is a disc of ``coc_radius_at_infinity`` pixels, for a camera of vertical ``fov`` degrees."""
    return 2.0 * coc_radius_at_infinity * focus / (0.5 * image_height / math.tan(math.radians(fov) / 2.0))


def accumulate(session, output: str, camera_node: str, diameter: float, focus: float, count: int) -> np.ndarray:
    """The float64 mean of ``output`` over ``count`` aperture positions of ``camera_node``.

    The camera node must be a plain Camera (position/target/up, fov); the session's size
    gives the aspect. Afterwards the camera is the one it was (as a matrix).
    """
    session.render(output)
    base = session.value(f"{camera_node}.camera")[0]
    world = base.world
    w, h = session.size
    projection = base.projection(w / h)
    total = None
    try:
        for ax, ay in aperture_points(count, diameter):
            moved = world.copy()
            moved[:3, 3] += world[:3, 0] * ax + world[:3, 1] * ay
            session.set(f"{camera_node}.matrix", moved.tolist())
            session.set(f"{camera_node}.shift", [projection[0, 0] * ax / focus, projection[1, 1] * ay / focus])
            image = session.render(output).astype(np.float64)
            total = image if total is None else total + image
    finally:
        session.set(f"{camera_node}.matrix", world.tolist())  # the same camera as before
        session.set(f"{camera_node}.shift", list(base.shift))
    return total / count
