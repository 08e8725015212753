"""Independent ground truth by ray casting (Embree through embreex when installed, else NumPy)."""
from __future__ import annotations

import numpy as np

try:
    from embreex import rtcore_scene as _rtcs
    from embreex.mesh_construction import TriangleMesh as _TriangleMesh
except ImportError:  # the NumPy fallback is slow: keep scenes small
    _rtcs = None


class RayCaster:
    """Rays against triangles. ``origin`` (float64) is subtracted from the triangles and from
    every ray origin before Embree's float32 sees them: ground truth far from the world's
    origin stays as precise as near it."""

    def __init__(self, triangles: np.ndarray, origin=(0.0, 0.0, 0.0)):
        self.origin = np.asarray(origin, np.float64)
        self.triangles = np.asarray(triangles, np.float64) - self.origin
        if _rtcs is not None:
            self.scene = _rtcs.EmbreeScene()
            _TriangleMesh(self.scene, self.triangles.astype(np.float32))

    def intersect(self, origins: np.ndarray, directions: np.ndarray):
        """The first hit of each ray: (triangle index or -1, barycentric u, v, distance), with the
        hit point (1 - u - v) a + u b + v c of triangle (a, b, c)."""
        origins = np.asarray(origins, np.float64).reshape(-1, 3) - self.origin
        directions = np.asarray(directions, np.float64).reshape(-1, 3)
        directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        if _rtcs is not None:
            res = self.scene.run(origins.astype(np.float32), directions.astype(np.float32), output=1)
            return (np.asarray(res["primID"]), np.asarray(res["u"], np.float64), np.asarray(res["v"], np.float64),
                    np.asarray(res["tfar"], np.float64))
        return self._numpy_intersect(origins, directions)

    def occluded(self, origins: np.ndarray, directions: np.ndarray, max_dist=None) -> np.ndarray:
        """Whether each ray hits a triangle before ``max_dist`` (scalar or per ray; None: any distance)."""
        origins = np.asarray(origins, np.float64).reshape(-1, 3) - self.origin
        directions = np.asarray(directions, np.float64).reshape(-1, 3)
        directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        if max_dist is None:
            dist = np.full(len(origins), np.inf)
        else:
            dist = np.broadcast_to(np.asarray(max_dist, np.float64), (len(origins),)).copy()
        if _rtcs is not None:
            capped = np.minimum(dist, 1e30).astype(np.float32)
            hit = self.scene.run(origins.astype(np.float32), directions.astype(np.float32),
                                 query="OCCLUDED", dists=capped)
            return np.asarray(hit) != -1
        return self._numpy_occluded(origins, directions, dist)

    def _moller_trumbore(self, o, d, chunk=2048):
        """(u, v, t) of every ray against every triangle, t = inf where it misses, in chunks."""
        v0, v1, v2 = self.triangles[:, 0], self.triangles[:, 1], self.triangles[:, 2]
        e1, e2 = v1 - v0, v2 - v0
        for start in range(0, len(o), chunk):
            oo, dd = o[start:start + chunk, None], d[start:start + chunk, None]
            p = np.cross(dd, e2)
            det = np.sum(e1 * p, axis=-1)
            ok = np.abs(det) > 1e-12
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            t_vec = oo - v0
            u = np.sum(t_vec * p, axis=-1) * inv
            q = np.cross(t_vec, e1)
            v = np.sum(dd * q, axis=-1) * inv
            t = np.sum(e2 * q, axis=-1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
            yield start, u, v, np.where(hit, t, np.inf)

    def _numpy_occluded(self, o, d, dist) -> np.ndarray:
        out = np.zeros(len(o), bool)
        for start, _, _, t in self._moller_trumbore(o, d):
            out[start:start + len(t)] = (t < dist[start:start + len(t), None]).any(axis=1)
        return out

    def _numpy_intersect(self, o, d):
        prim, uu, vv, tt = (np.full(len(o), -1), np.zeros(len(o)), np.zeros(len(o)), np.full(len(o), np.inf))
        for start, u, v, t in self._moller_trumbore(o, d):
            k = np.argmin(t, axis=1)
            rows = np.arange(len(t))
            sl = slice(start, start + len(t))
            hit = np.isfinite(t[rows, k])
            prim[sl] = np.where(hit, k, -1)
            uu[sl], vv[sl], tt[sl] = u[rows, k], v[rows, k], t[rows, k]
        return prim, uu, vv, tt


def camera_rays(camera, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """World-space (origin, unit direction) of the ray through every pixel centre (h, w, 3),
    row 0 at the top, for a camera value rendering at ``size`` (lens shift included)."""
    w, h = size
    proj = camera.projection(w / h)
    x = (np.arange(w) + 0.5) / w * 2 - 1
    y = 1 - (np.arange(h) + 0.5) / h * 2
    gx, gy = np.meshgrid(x, y)
    view_dir = np.stack([(gx + proj[0, 2]) / proj[0, 0], (gy + proj[1, 2]) / proj[1, 1], -np.ones_like(gx)], -1)
    world = camera.world
    d = view_dir @ world[:3, :3].T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return np.broadcast_to(world[:3, 3], d.shape).copy(), d


def world_points(session, output_position: np.ndarray, camera_node: str = "cam") -> np.ndarray:
    """World-space points of a FillFront position buffer (float64)."""
    cam = session.value(f"{camera_node}.camera")[0]
    world = np.linalg.inv(cam.view)
    return output_position[..., :3].astype(np.float64) @ world[:3, :3].T + world[:3, 3]


def world_normals(session, output_normal: np.ndarray, camera_node: str = "cam") -> np.ndarray:
    cam = session.value(f"{camera_node}.camera")[0]
    world = np.linalg.inv(cam.view)
    n = output_normal[..., :3].astype(np.float64) @ world[:3, :3].T
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)


def cosine_directions(normals: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """``count`` cosine-weighted unit directions around each normal, stratified (n, count, 3)."""
    rng = np.random.default_rng(seed)
    n = len(normals)
    k = np.arange(count)
    u = (k[None, :] + rng.random((n, count))) / count  # stratified in the radial coordinate
    phi = 2.399963229728653 * k[None, :] + rng.random((n, 1)) * 2 * np.pi  # golden-angle spiral
    r = np.sqrt(u)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1 - u, 0))], -1)
    nz = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    helper = np.where(np.abs(nz[:, 2:3]) < 0.999, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t = np.cross(nz, helper)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(nz, t)
    return local[..., 0:1] * t[:, None] + local[..., 1:2] * b[:, None] + local[..., 2:3] * nz[:, None]


def ambient_occlusion(caster: RayCaster, points: np.ndarray, normals: np.ndarray, radius: float,
                      count: int = 256, offset: float = 1e-4, seed: int = 0) -> np.ndarray:
    """Ray-traced AO: 1 - the cosine-weighted fraction of directions blocked within ``radius``."""
    dirs = cosine_directions(normals, count, seed)
    origins = np.repeat(points + normals * offset, count, axis=0)
    blocked = caster.occluded(origins, dirs.reshape(-1, 3), radius - offset)
    return 1.0 - blocked.reshape(len(points), count).mean(axis=1)


def corner_normals(scene) -> np.ndarray:
    """The world-space vertex normals at the corners of every triangle, in the order of
    ``scene.world_triangles()``: shape (n, 3, 3) (inverse transpose per instance, unnormalised)."""
    parts = []
    for obj in scene.objects:
        corners = obj.mesh.data.normals[obj.mesh.data.faces]  # (m, 3, 3)
        inverse_transpose = np.linalg.inv(obj.transforms[:, :3, :3]).transpose(0, 2, 1)
        parts.append(np.einsum("nij,mkj->nmki", inverse_transpose, corners).reshape(-1, 3, 3))
    return np.concatenate(parts) if parts else np.zeros((0, 3, 3))


def gbuffer_reference(scene, camera, size, origin=None):
    """What FillFront should write, by ray casting through every pixel centre (float64 rays,
    Embree relative to ``origin``, default the camera): (hit mask, view-space position,
    view-space unit normal interpolated from the vertex normals), each (h, w, ...)."""
    eye = camera.position if origin is None else np.asarray(origin, np.float64)
    caster = RayCaster(scene.world_triangles(), eye)
    o, d = camera_rays(camera, size)
    prim, u, v, t = caster.intersect(o.reshape(-1, 3), d.reshape(-1, 3))
    hit = prim >= 0
    k = np.where(hit, prim, 0)
    normals = corner_normals(scene)[k]
    n = (1 - u - v)[:, None] * normals[:, 0] + u[:, None] * normals[:, 1] + v[:, None] * normals[:, 2]
    # positions relative to the eye first, then rotated: no large coordinates on the way
    rel = (o.reshape(-1, 3) - camera.position) + d.reshape(-1, 3) * np.where(hit, t, 0)[:, None]
    pos = rel @ camera.view[:3, :3].T
    n = n @ camera.view[:3, :3].T
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    h, w = size[1], size[0]
    return hit.reshape(h, w), pos.reshape(h, w, 3), n.reshape(h, w, 3)
