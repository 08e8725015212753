"""Scan-like test meshes: dense, irregular, slightly noisy triangle soups from implicit shapes.

Real scans are not primitives: thousands of small uneven triangles, bumps at several scales,
thin parts (ears, a handle), concave joins where parts meet. These two are built from signed
distance functions (a bunny-like animal and a teapot-like vessel), roughened with seeded noise
and polygonised by surface nets, then written as PLY without normals (the engine computes them,
as it must for most scans). Deterministic: the same call writes the same file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _smooth_union(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _ellipsoid(p: np.ndarray, centre, radii) -> np.ndarray:
    q = (p - np.asarray(centre)) / np.asarray(radii)
    return (np.linalg.norm(q, axis=-1) - 1.0) * min(radii)


def _capsule(p: np.ndarray, a, b, r: float) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r


def _torus_xy(p: np.ndarray, centre, major: float, minor: float) -> np.ndarray:
    q = p - np.asarray(centre)
    return np.hypot(np.hypot(q[..., 0], q[..., 1]) - major, q[..., 2]) - minor


def _noise(p: np.ndarray, rng: np.random.Generator, scales: list[tuple[float, float]]) -> np.ndarray:
    """A sum of random plane waves: (frequency, amplitude) per octave, 8 waves each."""
    out = np.zeros(p.shape[:-1])
    for freq, amp in scales:
        for _ in range(8):
            d = rng.normal(size=3)
            out += amp / 8 ** 0.5 * np.sin(freq * (p @ (d / np.linalg.norm(d))) + rng.uniform(0, 2 * np.pi))
    return out


def bunny_sdf(p: np.ndarray) -> np.ndarray:
    """A crouching long-eared animal, about 2.4 wide and 2.6 tall, sitting on y = 0."""
    d = _ellipsoid(p, (0.0, 0.72, 0.0), (0.95, 0.72, 0.72))
    d = _smooth_union(d, _ellipsoid(p, (0.82, 1.32, 0.0), (0.46, 0.42, 0.4)), 0.25)
    for z in (-0.17, 0.17):
        d = _smooth_union(d, _capsule(p, (0.75, 1.6, z), (0.55 + abs(z), 2.45, 2.2 * z), 0.1), 0.08)
        d = _smooth_union(d, _ellipsoid(p, (0.7, 0.12, 1.8 * z), (0.32, 0.12, 0.14)), 0.12)
        d = _smooth_union(d, _ellipsoid(p, (-0.35, 0.3, 2.9 * z), (0.45, 0.3, 0.22)), 0.15)
    return _smooth_union(d, _ellipsoid(p, (-0.98, 0.75, 0.0), (0.2, 0.2, 0.2)), 0.1)


def teapot_sdf(p: np.ndarray) -> np.ndarray:
    """A squat vessel with a spout, a ring handle, a lid and a knob, about 3.4 wide, on y = 0."""
    d = _ellipsoid(p, (0.0, 0.78, 0.0), (1.05, 0.78, 1.05))
    d = np.maximum(d, -p[..., 1] + 0.04)  # a flat base
    d = _smooth_union(d, _capsule(p, (0.8, 0.6, 0.0), (1.55, 1.35, 0.0), 0.16), 0.12)
    d = _smooth_union(d, _capsule(p, (1.55, 1.35, 0.0), (1.72, 1.5, 0.0), 0.11), 0.05)
    d = _smooth_union(d, _torus_xy(p, (-1.05, 0.85, 0.0), 0.42, 0.08), 0.08)
    d = _smooth_union(d, _ellipsoid(p, (0.0, 1.5, 0.0), (0.62, 0.12, 0.62)), 0.08)
    return _smooth_union(d, _ellipsoid(p, (0.0, 1.7, 0.0), (0.13, 0.13, 0.13)), 0.08)


def surface_nets(f: np.ndarray, origin: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero level set of samples ``f`` on a grid (negative inside) as triangles: one vertex per
    cell the surface crosses (the mean of its edge crossings), one quad per crossed grid edge."""
    n = np.array(f.shape)
    sums = np.zeros((*(n - 1), 3))
    counts = np.zeros(tuple(n - 1))
    quads = []
    cell_index = np.full(tuple(n - 1), -1)
    for axis in range(3):
        a = np.take(f, range(n[axis] - 1), axis)
        b = np.take(f, range(1, n[axis]), axis)
        crossed = (a < 0) != (b < 0)
        idx = np.argwhere(crossed)
        t = a[crossed] / (a[crossed] - b[crossed])
        points = idx.astype(float)
        points[:, axis] += t
        others = [k for k in range(3) if k != axis]
        for du in (0, 1):
            for dv in (0, 1):
                c = idx.copy()
                c[:, others[0]] -= du
                c[:, others[1]] -= dv
                ok = np.all((c >= 0) & (c < n - 1), axis=1)
                np.add.at(sums, tuple(c[ok].T), points[ok])
                np.add.at(counts, tuple(c[ok].T), 1)
        quads.append((axis, idx, a[crossed] < 0))
    active = counts > 0
    cell_index[active] = np.arange(active.sum())
    vertices = origin + step * (sums[active] / counts[active][:, None])
    faces = []
    for axis, idx, inside_first in quads:
        u, v = [k for k in range(3) if k != axis]
        corners = []
        for du, dv in ((1, 1), (0, 1), (0, 0), (1, 0)):
            c = idx.copy()
            c[:, u] -= du
            c[:, v] -= dv
            corners.append(c)
        ok = np.all([np.all((c >= 0) & (c < n - 1), axis=1) for c in corners], axis=0)
        q = np.stack([cell_index[tuple(c[ok].T)] for c in corners], 1)
        flip = inside_first[ok] == (axis == 1)  # the winding that makes normals point outwards
        q[flip] = q[flip][:, ::-1]
        faces.append(np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))
    return vertices, np.concatenate(faces)


def scanned_mesh(kind: str, resolution: int = 112, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of the ``bunny`` or ``teapot`` shape, roughened like a scan."""
    sdf = {"bunny": bunny_sdf, "teapot": teapot_sdf}[kind]
    lo, hi = np.array([-2.0, -0.2, -2.0]), np.array([2.0, 2.8, 2.0])
    step = float((hi - lo).max() / (resolution - 1))
    axes = [lo[k] + step * np.arange(int(np.ceil((hi[k] - lo[k]) / step)) + 1) for k in range(3)]
    p = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    rng = np.random.default_rng(seed)
    f = sdf(p) + _noise(p, rng, [(5.0, 0.02), (23.0, 0.006), (61.0, 0.002)])
    f = np.maximum(f, -p[..., 1])  # cut flat where it meets the ground
    vertices, faces = surface_nets(f, lo, step)
    vertices[:, 1] -= vertices[:, 1].min()  # standing on y = 0
    return vertices, faces


def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """A binary little-endian PLY of positions and triangles (no normals)."""
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    tri = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    tri["n"], tri["i"] = 3, faces
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(vertices.astype("<f4").tobytes())
        f.write(tri.tobytes())
    return path


def write_scanned(folder: Path, kind: str) -> Path:
    """``folder/<kind>.ply``, built once per folder."""
    path = Path(folder) / f"{kind}.ply"
    if not path.exists():
        write_ply(path, *scanned_mesh(kind))
    return path
