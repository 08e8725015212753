"""Scene values that flow along scene, camera and light links.

Conventions: right-handed world, y up; cameras look down their -z axis
(OpenGL). Matrices are float64 NumPy 4x4, column-vector convention
(``p_world = W @ p_object``). Objects keep their CPU geometry so that tests and
benchmarks can ray-cast exactly what is drawn.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import moderngl
import numpy as np

from .geometry import MeshData


# -- transforms ----------------------------------------------------------------------------------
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


def trs(translation=(0, 0, 0), rotation=(0, 0, 0), scaling=(1, 1, 1)) -> np.ndarray:
    """translate @ rotate @ scale."""
    return translate(translation) @ rotate_euler(rotation) @ scale(scaling)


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


# -- values --------------------------------------------------------------------------------------
@dataclass(eq=False)
class Camera:
    """A perspective camera; the projection follows the aspect of whatever renders it."""

    view: np.ndarray  # world -> camera
    fov: float = 40.0  # vertical, degrees
    near: float = 0.1
    far: float = 1000.0
    shift: tuple[float, float] = (0.0, 0.0)  # lens shift in NDC units (1 = half the image)

    @property
    def world(self) -> np.ndarray:
        """camera -> world"""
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
    texture: moderngl.Texture | None = None
    tex_transform: np.ndarray = field(default_factory=lambda: np.eye(3))  # tTex, applied to (u, v, 1)
    cull: str = "back"  # back | front | none
    double_sided: bool = False  # light back faces with the flipped normal


@dataclass(eq=False)
class GPUMesh:
    """Vertex and index buffers of one MeshData (interleaved position, normal, uv as float32)."""

    data: MeshData
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer

    @classmethod
    def upload(cls, ctx: moderngl.Context, data: MeshData) -> "GPUMesh":
        interleaved = np.hstack([data.positions, data.normals, data.uvs]).astype("f4")
        return cls(data, ctx.buffer(interleaved.tobytes()), ctx.buffer(data.faces.astype("u4").tobytes()))

    @property
    def index_count(self) -> int:
        return self.data.faces.size

    def release(self) -> None:
        self.vbo.release()
        self.ibo.release()


INSTANCE_FLOATS = 16 + 9  # tW (column-major mat4) + normal matrix (column-major mat3)


@dataclass(eq=False)
class SceneObject:
    """A mesh drawn once per transform (one instanced draw) with one material."""

    mesh: GPUMesh
    transforms: np.ndarray  # (n, 4, 4) float64 object -> world
    material: Material
    instances: moderngl.Buffer
    name: str = ""

    @classmethod
    def create(cls, ctx: moderngl.Context, mesh: GPUMesh, transforms: np.ndarray, material: Material,
               name: str = "") -> "SceneObject":
        transforms = np.asarray(transforms, np.float64).reshape(-1, 4, 4)
        rows = [np.r_[t.T.ravel(), normal_matrix(t).T.ravel()] for t in transforms]
        buffer = ctx.buffer(np.asarray(rows, "f4").tobytes())
        return cls(mesh, transforms, material, buffer, name)

    @property
    def count(self) -> int:
        return len(self.transforms)

    def world_bounds(self) -> np.ndarray:
        """Axis-aligned bounds of all instances in world space, shape (2, 3)."""
        lo, hi = self.mesh.data.bounds
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        world = np.einsum("nij,cj->nci", self.transforms, corners)[..., :3].reshape(-1, 3)
        return np.array([world.min(axis=0), world.max(axis=0)])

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

    @property
    def triangle_count(self) -> int:
        return sum(o.count * len(o.mesh.data.faces) for o in self.objects)
