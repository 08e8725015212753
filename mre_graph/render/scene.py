"""Scene values that flow along scene, camera and light links.

Conventions as in :mod:`.transforms`. Objects keep their CPU geometry so that tests
and benchmarks can ray-cast exactly what is drawn.
"""
from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .geometry import MeshData
from .transforms import normal_matrix, perspective

if TYPE_CHECKING:
    from ..context import EvalContext

_serials = itertools.count(1)


@dataclass(eq=False)
class Camera:
    """A perspective camera; the projection follows the aspect of whatever renders it."""

    view: np.ndarray  # world -> camera
    fov: float = 40.0  # vertical, degrees
    near: float = 0.1
    far: float = 1000.0
    shift: tuple[float, float] = (0.0, 0.0)  # lens shift in NDC units (1 = half the image)

    @functools.cached_property
    def world(self) -> np.ndarray:
        """camera -> world (a camera value is not changed once made: computed once)"""
        return np.linalg.inv(self.view)

    @property
    def position(self) -> np.ndarray:
        return self.world[:3, 3]

    def projection(self, aspect: float) -> np.ndarray:
        """Perspective projection; a lens shift moves the image by ``shift`` NDC units
        (an off-axis frustum: the view direction stays, the image plane slides)."""
        p = perspective(self.fov, aspect, self.near, self.far)
        p[0, 2], p[1, 2] = -self.shift[0], -self.shift[1]
        return p


@dataclass(eq=False)
class Light:
    """A directional or point light. ``color`` already includes the intensity."""

    kind: str  # directional | point
    color: tuple[float, float, float]
    ambient: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (0.0, -1.0, 0.0)  # unit, the way the light travels
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attenuation: tuple[float, float, float] = (1.0, 0.0, 0.0)  # 1 / (a0 + a1 d + a2 d^2)


@dataclass(eq=False)
class Material:
    """How an object is shaded (uniform names as in vvvv's shaders)."""

    shader: str | None = None  # None: the FillFront's default shader
    color: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)  # cAmb: albedo (Constant: the colour)
    specular: tuple[float, float, float, float] = (0.35, 0.35, 0.35, 1.0)  # cSpc
    power: float = 25.0  # lPower: Phong exponent
    gi: float = 1.0  # GI flag, 0 switches SSAO and cube-map light off
    texture: Any = None  # an OwnedTexture (sRGB, mip-mapped), or None
    tex_transform: np.ndarray = field(default_factory=lambda: np.eye(3))  # tTex, applied to (u, v, 1)
    cull: str = "back"  # back | front | none
    double_sided: bool = False  # light back faces with the flipped normal


@dataclass(eq=False)
class GPUMesh:
    """Vertex and index buffers of one MeshData (interleaved position, normal, uv as float32);
    the buffers belong to the node that uploaded them. Positions are stored relative to the
    mesh's bounds centre ``offset`` (float64, object space), so that a mesh modelled far from
    its origin keeps float32 precision on the GPU."""

    data: MeshData
    vbo: Any  # moderngl.Buffer
    ibo: Any
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    serial: int = field(default_factory=lambda: next(_serials))  # drawers key vertex arrays by it

    @classmethod
    def upload(cls, ctx: "EvalContext", data: MeshData) -> "GPUMesh":
        offset = data.bounds.mean(axis=0) if len(data.positions) else np.zeros(3)
        interleaved = np.hstack([data.positions - offset, data.normals, data.uvs]).astype("f4")
        return cls(data, ctx.buffer(interleaved), ctx.buffer(data.faces.astype("u4")), offset)


INSTANCE_FLOATS = 16 + 9  # tW (column-major mat4) + normal matrix (column-major mat3)


@dataclass(eq=False)
class SceneObject:
    """A mesh drawn once per transform (one instanced draw) with one material. ``serial`` is
    unique for the process (drawers cache vertex arrays and instance buffers by it).

    Transforms stay float64 here; a drawer uploads them relative to an origin of its own
    (the camera, the light) with :meth:`instance_rows`, so float32 on the GPU only sees
    coordinates near that origin."""

    mesh: GPUMesh
    transforms: np.ndarray  # (n, 4, 4) float64 object -> world
    material: Material
    name: str = ""
    serial: int = field(default_factory=lambda: next(_serials))
    normal_matrices: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.transforms = np.asarray(self.transforms, np.float64).reshape(-1, 4, 4)
        self.normal_matrices = np.array([normal_matrix(t) for t in self.transforms]).reshape(-1, 3, 3)

    @classmethod
    def create(cls, ctx: "EvalContext | None", mesh: GPUMesh, transforms: np.ndarray, material: Material,
               name: str = "") -> "SceneObject":
        """An object; ``ctx`` is not used any more (drawers upload the instance data), kept so
        that callers need not change."""
        return cls(mesh, transforms, material, name)

    @property
    def count(self) -> int:
        return len(self.transforms)

    def instance_rows(self, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Per-instance vertex attributes (n, 25) float32: tW, mapping the vertex buffer's
        coordinates to world minus ``origin`` (composed in float64, then rounded), and the
        normal matrix, both column-major."""
        model = self.transforms.copy()
        model[:, :3, 3] += model[:, :3, :3] @ self.mesh.offset - np.asarray(origin, np.float64)
        rows = np.concatenate([model.transpose(0, 2, 1).reshape(-1, 16),
                               self.normal_matrices.transpose(0, 2, 1).reshape(-1, 9)], axis=1)
        return rows.astype("f4")

    def instance_bounds(self) -> np.ndarray:
        """Axis-aligned world bounds of each instance, shape (n, 2, 3)."""
        lo, hi = self.mesh.data.bounds
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        world = np.einsum("nij,cj->nci", self.transforms, corners)[..., :3]
        return np.stack([world.min(axis=1), world.max(axis=1)], axis=1)

    def world_bounds(self) -> np.ndarray:
        """Axis-aligned bounds of all instances in world space, shape (2, 3)."""
        boxes = self.instance_bounds()
        return np.array([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])

    def world_triangles(self) -> np.ndarray:
        """All instances' triangles in world space, shape (n * m, 3, 3) float64 (for ray casting)."""
        tri = self.mesh.data.triangles()
        homo = np.concatenate([tri, np.ones(tri.shape[:2] + (1,))], axis=2)
        return np.einsum("nij,mkj->nmki", self.transforms, homo)[..., :3].reshape(-1, 3, 3)


@dataclass(eq=False)
class Scene:
    """Objects to draw, in order."""

    objects: tuple[SceneObject, ...] = ()

    def bounds(self) -> np.ndarray | None:
        if not self.objects:
            return None
        b = np.array([o.world_bounds() for o in self.objects])
        return np.array([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])

    def world_triangles(self) -> np.ndarray:
        if not self.objects:
            return np.zeros((0, 3, 3))
        return np.concatenate([o.world_triangles() for o in self.objects])
