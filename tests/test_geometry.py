"""Crease normals (smoothing groups by edge angle) against a plain-Python reference on random,
seamed, degenerate and non-manifold meshes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mre_graph.render.geometry import crease_normals, primitive, uv_tangents


def reference_fans(positions, faces, crease):
    """Per corner (face, k): its area-weighted fan normal, by a union-find over corners written
    out in Python: corners at one position are joined across every edge whose two faces fold
    by at most ``crease`` degrees (faces in turn around an edge shared by more than two)."""
    key = {tuple(p): i for i, p in enumerate(map(tuple, positions + 0.0))}
    point = [[key[tuple(positions[v] + 0.0)] for v in f] for f in faces]
    parent = list(range(3 * len(faces)))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x
    normals, areas = [], []
    for f in faces:
        a, b, c = (np.asarray(positions[v], float) for v in f)
        n = np.cross(b - a, c - a)
        length = math.sqrt(float(n @ n))
        normals.append(n / length if length > 0 else np.zeros(3))
        areas.append(0.5 * length)
    edges: dict = {}
    for fi, pts in enumerate(point):
        if len(set(pts)) < 3:  # two corners at one point: the face joins no fan
            continue
        for k in range(3):
            edges.setdefault(frozenset((pts[k], pts[(k + 1) % 3])), []).append((fi, k))
    limit = math.cos(math.radians(crease)) - 1e-9
    for (e, users) in edges.items():
        users.sort(key=lambda u: u[0] * 3 + u[1])
        for (f1, k1), (f2, k2) in zip(users, users[1:]):  # faces in turn around the edge
            if normals[f1] @ normals[f2] < limit:
                continue
            for p in e:  # join the two faces' corners at each end of the edge
                c1 = 3 * f1 + point[f1].index(p)
                c2 = 3 * f2 + point[f2].index(p)
                parent[find(c1)] = find(c2)
    sums: dict = {}
    total: dict = {}
    for c in range(3 * len(faces)):
        sums[find(c)] = sums.get(find(c), 0) + normals[c // 3] * areas[c // 3]
        total[find(c)] = total.get(find(c), 0) + areas[c // 3]
    first: dict = {}  # a fan that cancels out takes the face normal of its vertex's first corner
    for c in range(3 * len(faces)):
        first.setdefault((faces[c // 3][c % 3], find(c)), c)
    out = np.zeros((3 * len(faces), 3))
    for c in range(3 * len(faces)):
        s = sums[find(c)]
        length = math.sqrt(float(s @ s))
        own = normals[first[(faces[c // 3][c % 3], find(c))] // 3]
        out[c] = s / length if length > 1e-9 * total[find(c)] and length > 0 else own
    return out, [find(c) for c in range(3 * len(faces))]


def random_mesh(rng, kind):
    if kind == "noisy":
        m = primitive("sphere", radius=1.0, segments=10)
        p = m.positions * (1 + 0.1 * rng.standard_normal((len(m.positions), 1)))
        return p, m.faces
    if kind == "soup":  # random triangles over a few shared points, degenerate and repeated ones too
        p = rng.integers(-2, 3, (12, 3)).astype(float)
        return p, rng.integers(0, 12, (40, 3))
    if kind == "seamed":  # a box with every face's vertices its own (uv seams everywhere)
        m = primitive("box", size=(1, 2, 3), crease=0)
        return m.positions, m.faces
    m = primitive("torus", radius=1.0, tube=0.3, segments=9)
    return m.positions, m.faces


@pytest.mark.parametrize("kind", ["noisy", "soup", "seamed", "torus"])
@pytest.mark.parametrize("crease", [0.0, 20.0, 45.0, 90.0, 180.0])
def test_crease_normals_match_a_plain_reference(kind, crease):
    rng = np.random.default_rng(7)
    positions, faces = random_mesh(rng, kind)
    source, normals, split = crease_normals(positions, faces, crease)
    np.testing.assert_array_equal(source[split], faces)  # each corner keeps its vertex
    want, fan = reference_fans(positions, faces, crease)
    np.testing.assert_allclose(normals[split].reshape(-1, 3), want, atol=1e-12)
    # one split vertex per (input vertex, fan)
    assert len(source) == len({(int(v), f) for v, f in zip(np.ravel(faces), fan)})


def test_crease_normals_do_not_depend_on_the_order_of_faces_or_vertices():
    rng = np.random.default_rng(3)
    positions, faces = random_mesh(rng, "noisy")
    _, normals, split = crease_normals(positions, faces, 25.0)
    perm_f = rng.permutation(len(faces))
    perm_v = rng.permutation(len(positions))
    inverse_v = np.argsort(perm_v)
    _, normals2, split2 = crease_normals(positions[perm_v], inverse_v[faces[perm_f]], 25.0)
    np.testing.assert_allclose(normals2[split2], normals[split][perm_f], atol=1e-12)


@pytest.mark.parametrize("angle, mirrored", [(0.0, False), (0.7, False), (2.0, True)])
def test_uv_tangents_follow_the_texture_mapping(angle, mirrored):
    """A planar grid textured by a rotated (and maybe mirrored) mapping: every tangent is dP/du of
    the mapping, unit and in the plane, and w says whether +v runs along normal x tangent (+1) or
    against it (-1, the mirrored mapping)."""
    xs, ys = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 4))
    positions = np.c_[xs.ravel(), ys.ravel(), np.zeros(xs.size)]
    c, s = np.cos(angle), np.sin(angle)
    uv = positions[:, :2] @ np.array([[c, -s], [s, c]])  # u = c x + s y, v = -s x + c y
    if mirrored:
        uv[:, 1] *= -1
    faces = []
    for j in range(3):
        for i in range(4):
            a = j * 5 + i
            faces += [(a, a + 1, a + 6), (a, a + 6, a + 5)]
    normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    frames = uv_tangents(positions, normals, uv, np.array(faces))
    np.testing.assert_allclose(frames[:, :3], np.tile([c, s, 0.0], (len(positions), 1)), atol=1e-12)
    np.testing.assert_array_equal(frames[:, 3], -1.0 if mirrored else 1.0)


def test_uv_tangents_are_unit_and_orthogonal_to_the_normals_on_a_sphere():
    sphere = primitive("sphere")
    frames = uv_tangents(sphere.positions, sphere.normals, sphere.uvs, sphere.faces)
    assert np.all(np.isfinite(frames))
    np.testing.assert_allclose(np.linalg.norm(frames[:, :3], axis=1), 1.0, atol=1e-9)
    assert np.abs(np.einsum("ij,ij->i", frames[:, :3], sphere.normals)).max() < 1e-9
    assert set(np.unique(frames[:, 3])) <= {-1.0, 1.0}


@pytest.mark.parametrize("lengths", [(5, 1, 1), (1, 1, 1), (4, 2, 3), (1, 6, 1), (2, 1, 5), (7, 7, 7)])
def test_instance_transforms_slice_spreads_as_vvvv_and_match_per_instance_matrices(lengths):
    """Each instance i takes translate[i % k], rotate[i % k], scale[i % k] (negative scales
    included); its matrix is T @ Rz @ Ry @ Rx @ S and its normal matrix the inverse transpose's
    3x3 part, both against float64 products built one instance at a time."""
    from mre_graph.render.transforms import rotate_euler, scale, translate
    from mre_graph.nodes.scene import instance_transforms
    rng = np.random.default_rng(sum(lengths))
    t, r = (rng.uniform(-50, 50, (lengths[0], 3)), rng.uniform(-360, 360, (lengths[1], 3)))
    s = rng.uniform(0.2, 3, (lengths[2], 3)) * rng.choice([-1.0, 1.0], (lengths[2], 3))
    as_pin = (lambda a: [tuple(float(v) for v in row) for row in a])
    matrices, normals, flat = instance_transforms(as_pin(t), as_pin(r), as_pin(s), None)
    count = max(lengths)
    assert flat is None and matrices.shape == (count, 4, 4) and normals.shape == (count, 3, 3)
    for i in range(count):
        expected = translate(t[i % len(t)]) @ rotate_euler(r[i % len(r)]) @ scale(s[i % len(s)])
        np.testing.assert_allclose(matrices[i], expected, rtol=0, atol=1e-12 * 50)
        inverse_transpose = np.linalg.inv(expected[:3, :3]).T
        np.testing.assert_allclose(normals[i], inverse_transpose, rtol=1e-10, atol=1e-12)
    assert normals.flags.writeable and matrices.flags.writeable  # arrays of their own, not views
