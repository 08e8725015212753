"""Shadow spaces: how a shadow map was rendered, and the frusta fitted to a scene.

Three kinds: an orthographic frustum along a directional light, one perspective frustum
from a point light (spot-like), and a cube of six 90-degree faces around a point light
(omnidirectional), stored as a 3 x 2 atlas of faces, each with a guard band of
``guard`` texels rendered by a slightly wider frustum, so that filtering and blurring
near a face's edge read real neighbours instead of another face.

Depth ranges are fitted to the casters actually in view: the near plane lies below the
nearest geometry (by distance from the light, per instance box, or per triangle where
the light is inside a box), so that no caster between the light and a receiver is
clipped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .transforms import look_at, orthographic, perspective, translate

if TYPE_CHECKING:
    from .scene import Scene

PADDING = 1.02  # frustum margin around the scene bounds
KINDS = ("orthographic", "perspective", "cube")
MIN_NEAR = 1e-6  # the near plane never comes closer than this fraction of the far plane

# cube faces +X, -X, +Y, -Y, +Z, -Z: the axis each looks along and its up direction
CUBE_FACES = (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)), ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
              ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)), ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
              ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)))
CUBE_COLUMNS = 3  # atlas layout: face k at tile (k % 3, k // 3)


def cube_face_rotation(face: int) -> np.ndarray:
    """The 3x3 rotation world -> view of cube face ``face`` (rows: right, up, -forward)."""
    return _FACE_ROTATIONS[face].copy()


def _face_rotation(face: int) -> np.ndarray:
    forward, up = CUBE_FACES[face]
    return look_at((0.0, 0.0, 0.0), forward, up)[:3, :3]


_FACE_ROTATIONS = tuple(_face_rotation(k) for k in range(6))
# the lookup's uniform: GLSL mat3 m with m * v = (right . v, up . v, forward . v), column-major
_CUBE_FACES_UNIFORM = [tuple((np.diag([1.0, 1.0, -1.0]) @ r).T.ravel()) for r in _FACE_ROTATIONS]


@dataclass(frozen=True)
class ShadowSpace:
    """How a shadow map was rendered: world -> light view -> clip, and the linear depth range.

    Stored depth is d = (z - near) / (far - near), with z the distance along the light's
    view axis (orthographic) or from the light (perspective, cube). ``origin`` is the world
    point the map was drawn relative to (the light, or the orthographic frustum's eye).
    A cube map's ``view`` only translates (world -> light-relative); its faces rotate.
    """

    view: np.ndarray
    projection: np.ndarray
    near: float
    far: float
    kind: str  # orthographic | perspective | cube
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    face_size: int = 0  # cube: texels per face edge, without the guard band
    guard: int = 0  # cube: guard band texels around each face

    @property
    def tile(self) -> int:
        """Cube: texels per atlas tile edge (a face and its guard band)."""
        return self.face_size + 2 * self.guard

    @property
    def atlas_size(self) -> tuple[int, int]:
        return (CUBE_COLUMNS * self.tile, (6 // CUBE_COLUMNS) * self.tile)

    def face_views(self) -> list[np.ndarray]:
        """Cube: world -> view of each face (absolute world coordinates)."""
        out = []
        for face in range(6):
            rotation = np.eye(4)
            rotation[:3, :3] = cube_face_rotation(face)
            out.append(rotation @ self.view)
        return out

    def uniforms(self, origin=(0.0, 0.0, 0.0)) -> dict[str, Any]:
        """The lookup's uniforms for a pass whose world coordinates are relative to ``origin``
        (the front pass: the camera); tLV is composed in float64."""
        origin = np.asarray(origin, np.float64)
        out = {"tLV": self.view @ translate(origin), "tLP": self.projection, "lightKind": KINDS.index(self.kind),
               "depthNear": float(self.near), "depthFar": float(self.far)}
        if self.kind == "cube":
            out.update(cubeFaces=_CUBE_FACES_UNIFORM, cubeFaceSize=float(self.face_size),
                       cubeGuard=float(self.guard))
        return out

    def depth(self, points_world: np.ndarray) -> np.ndarray:
        """The stored depth of world points (float64, for tests and tools)."""
        v = points_world @ self.view[:3, :3].T + self.view[:3, 3]
        z = -v[..., 2] if self.kind == "orthographic" else np.linalg.norm(v, axis=-1)
        return (z - self.near) / (self.far - self.near)


def _corners(bounds: np.ndarray) -> np.ndarray:
    lo, hi = bounds
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _box_corners(boxes: np.ndarray) -> np.ndarray:
    """(n, 2, 3) boxes -> (n, 8, 3) corners."""
    pick = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    return np.stack([boxes[:, pick[:, k], k] for k in range(3)], axis=-1)


def fit_directional(bounds: np.ndarray, direction, near_far=(0.0, 0.0)) -> ShadowSpace:
    """An orthographic frustum along ``direction`` that holds the whole box ``bounds``
    (a given near/far, measured from the frustum's start, replaces the fitted depth range)."""
    lo, hi = bounds
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    d = np.asarray(direction, np.float64)
    eye = centre - d * 2 * radius
    view = look_at(eye, centre)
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
    return ShadowSpace(view, proj, near, far, "orthographic", eye)


# -- point lights -----------------------------------------------------------------------------------
def point_triangle_distances(point: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Euclidean distance from ``point`` to each triangle (m, 3, 3), float64."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    n = np.cross(b - a, c - a)
    area = np.linalg.norm(n, axis=1)
    inside = area > 1e-300
    for p0, p1 in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(p1 - p0, point - p0), n) >= 0
    plane = np.abs(np.einsum("ij,ij->i", point - a, n)) / np.maximum(area, 1e-300)
    edges = []
    for p0, p1 in ((a, b), (b, c), (c, a)):
        e = p1 - p0
        t = np.clip(np.einsum("ij,ij->i", point - p0, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300), 0, 1)
        edges.append(np.linalg.norm(point - (p0 + t[:, None] * e), axis=1))
    return np.where(inside, plane, np.min(edges, axis=0))




def nearest_caster(scene: "Scene", point: np.ndarray, keep=None) -> float:
    """The distance from ``point`` to the nearest geometry: per instance box, and per
    triangle for instances whose box holds the point. ``keep(boxes)`` may select the
    instances to consider (a boolean per instance box). inf without geometry."""
    arrays = scene.arrays
    if not len(arrays):
        return math.inf
    boxes = arrays.boxes
    chosen = np.ones(len(boxes), bool) if keep is None else keep(boxes)
    gap = np.maximum(np.maximum(boxes[:, 0] - point, point - boxes[:, 1]), 0.0)
    dist = np.linalg.norm(gap, axis=1)
    around = chosen & (dist == 0.0)
    best = float(dist[chosen & ~around].min()) if (chosen & ~around).any() else math.inf
    owners = arrays.object_of
    for index in np.unique(owners[around]):  # the light is inside these instances' boxes: their triangles
        obj = scene.objects[index]
        local = np.flatnonzero(around & (owners == index)) - arrays.first[index]
        tri = obj.mesh.data.triangles()
        homo = np.concatenate([tri, np.ones(tri.shape[:2] + (1,))], axis=2)
        world = np.einsum("nij,mkj->nmki", obj.transforms[local], homo)[..., :3].reshape(-1, 3, 3)
        best = min(best, float(point_triangle_distances(point, world).min()))
    return best


def _far_corner(scene: "Scene", point: np.ndarray, keep=None) -> float:
    boxes = scene.arrays.boxes
    chosen = np.ones(len(boxes), bool) if keep is None else keep(boxes)
    if not chosen.any():
        return 0.0
    return float(np.linalg.norm(_box_corners(boxes[chosen]) - point, axis=-1).max())


def _depth_range(near_dist: float, far_dist: float, cos_edge: float, near_far) -> tuple[float, float]:
    """near/far of a perspective frustum from the nearest and farthest geometry distances:
    a point at distance r lies at view depth >= r cos(edge angle)."""
    if near_far[1] > near_far[0]:
        return float(near_far[0]), float(near_far[1])
    far = max(far_dist, 1e-6) * PADDING + 1e-6
    near = near_dist * cos_edge / PADDING if math.isfinite(near_dist) else far * 1e-4
    return max(near, far * MIN_NEAR), far


def fit_point(scene: "Scene", position, target, fov: float, near_far=(0.0, 0.0)) -> ShadowSpace:
    """A perspective frustum from ``position`` towards ``target`` (default: the scene's
    centre) whose depth range holds the geometry inside it, unless ``near_far`` gives it."""
    bounds = scene.bounds() if scene.objects else np.zeros((2, 3))
    eye = np.asarray(position, np.float64)
    aim = (bounds[0] + bounds[1]) / 2 if target is None else np.asarray(target, np.float64)
    if np.linalg.norm(aim - eye) < 1e-9:
        aim = eye + np.array([0.0, -1.0, 0.0])
    view = look_at(eye, aim)
    t = math.tan(math.radians(fov) / 2)

    def in_frustum(boxes):
        v = _box_corners(boxes) @ view[:3, :3].T + view[:3, 3]
        depth = -v[..., 2]
        outside = np.all(depth <= 0, axis=1)
        for axis in (0, 1):
            outside |= np.all(v[..., axis] > t * depth, axis=1) | np.all(-v[..., axis] > t * depth, axis=1)
        return ~outside

    near_dist = nearest_caster(scene, eye, in_frustum)
    far_dist = _far_corner(scene, eye, in_frustum)
    near, far = _depth_range(near_dist, far_dist, 1.0 / math.sqrt(1.0 + 2.0 * t * t), near_far)
    return ShadowSpace(view, perspective(fov, 1.0, near, far), near, far, "perspective", eye)


def frustum_holds(space: ShadowSpace, scene: "Scene") -> bool:
    """Whether every instance box of the scene lies inside a perspective space's frustum."""
    v = _box_corners(scene.arrays.boxes).reshape(-1, 3) @ space.view[:3, :3].T + space.view[:3, 3]
    clip = np.c_[v, np.ones(len(v))] @ space.projection.T
    return not (np.any(clip[:, 3] <= 0) or np.any(np.abs(clip[:, :2]) > clip[:, 3:4]))


def fit_cube(scene: "Scene", position, face_size: int, guard: int, near_far=(0.0, 0.0)) -> ShadowSpace:
    """Six 90-degree faces around ``position`` (each widened by the guard band); the depth
    range holds all the geometry, unless ``near_far`` gives it."""
    eye = np.asarray(position, np.float64)
    near, far = _depth_range(nearest_caster(scene, eye), _far_corner(scene, eye), 1.0 / math.sqrt(3.0), near_far)
    widened = 2.0 * math.degrees(math.atan((face_size + 2.0 * guard) / face_size))
    return ShadowSpace(translate(-eye), perspective(widened, 1.0, near, far), near, far, "cube", eye,
                       int(face_size), int(guard))
