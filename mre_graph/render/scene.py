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
from .transforms import normal_matrices, perspective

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


MAP_SAMPLERS = ("texMetalRough", "texOcclusion", "texEmissive", "texNormal")  # beside tex0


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
    # metallic-roughness shading (the PBR shaders; Phong ones ignore it): cPbr, cEmi, the maps
    metallic: float = 0.0
    roughness: float = 0.5
    occlusion: float = 1.0  # how much the occlusion map darkens the ambient light (glTF's strength)
    emissive: tuple[float, float, float] = (0.0, 0.0, 0.0)  # linear light the surface gives off
    maps: dict = field(default_factory=dict)  # texMetalRough, texOcclusion, texEmissive, texNormal: OwnedTextures
    normal_scale: float = 1.0  # the normal map's x and y scale (glTF normalTexture.scale)
    pbr: bool = False  # authored as metallic-roughness (a glTF material): drawn by the PBR shaders
    samplers: dict = field(default_factory=dict)  # uniform -> (filter, wrap s, wrap t); else mip-mapped, repeating
    alpha_cutoff: float | None = None  # cut out where cAmb.a * tex0.a is below it (glTF MASK); None: opaque
    # a map that reads other coordinates than tex0 (its own KHR_texture_transform, or the mesh's
    # second set), by its sampler: (set, the 2x3 affine rows taking TexCd or TexCd1 to them;
    # MeshData.map_uvs); the others read TexCd itself
    map_uvs: dict = field(default_factory=dict)
    # a material node's values (its shader's own uniforms): uniform -> value, and its textures ->
    # an OwnedTexture or None (white); objects with them are drawn one by one
    params: dict = field(default_factory=dict)
    param_textures: dict = field(default_factory=dict)

    @property
    def masked(self) -> bool:
        return self.alpha_cutoff is not None

    @property
    def normal_mapped(self) -> bool:
        return "texNormal" in self.maps

    @functools.cached_property
    def map_uniforms(self) -> dict[str, np.ndarray]:
        """Each map's coordinates as its uniform (``tTexMetalRough``, ...: a 3x3 affine on (TexCd,
        1), its last entry 1, or on (TexCd1, 1), its last entry 2); all zeros where a map reads
        TexCd itself (what an unset uniform holds)."""
        out = {}
        for name in MAP_SAMPLERS:
            entry = self.map_uvs.get(name)
            out["tT" + name[1:]] = np.zeros((3, 3)) if entry is None else \
                np.vstack([np.reshape(entry[1:], (2, 3)), (0.0, 0.0, 1.0 + entry[0])])
        return out


@dataclass(eq=False)
class GPUMesh:
    """Vertex and index buffers of one MeshData (interleaved position, normal, uv as float32; its
    vertex colours and tangent frames, where it has them, in buffers of their own);
    the buffers belong to the node that uploaded them. Positions are stored relative to the
    mesh's bounds centre ``offset`` (float64, object space), so that a mesh modelled far from
    its origin keeps float32 precision on the GPU."""

    data: MeshData
    vbo: Any  # moderngl.Buffer
    ibo: Any
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cbo: Any = None  # the vertex colours (RGBA float32) where the data has them
    tbo: Any = None  # the tangent frames (xyz, w: float32) where the data has them (normal maps)
    ubo: Any = None  # the second uv set (float32 pairs) where the data has one
    serial: int = field(default_factory=lambda: next(_serials))  # drawers key vertex arrays by it

    @functools.cached_property
    def radius(self) -> float:
        """The radius of a sphere around ``offset`` that holds every vertex (object space)."""
        if not len(self.data.positions):
            return 0.0
        return float(np.sqrt(((self.data.positions - self.offset) ** 2).sum(axis=1).max()))

    @property
    def vertices(self) -> int:
        return len(self.data.positions)

    @property
    def indices(self) -> int:
        return 3 * len(self.data.faces)

    @classmethod
    def upload(cls, ctx: "EvalContext", data: MeshData) -> "GPUMesh":
        offset = data.bounds.mean(axis=0) if len(data.positions) else np.zeros(3)
        interleaved = np.hstack([data.positions - offset, data.normals, data.uvs]).astype("f4")
        colors = ctx.buffer(np.asarray(data.colors, "f4")) if data.colors is not None else None
        tangents = ctx.buffer(np.asarray(data.tangents, "f4")) if data.tangents is not None else None
        uvs1 = ctx.buffer(np.asarray(data.uvs1, "f4")) if data.uvs1 is not None else None
        return cls(data, ctx.buffer(interleaved), ctx.buffer(data.faces.astype("u4")), offset, colors, tangents, uvs1)


INSTANCE_FLOATS = 16 + 9  # tW (column-major mat4) + normal matrix (column-major mat3)
# cAmb, cSpc, (lPower, GI, doubleSided, metallic), tTex's first row + roughness, its second row +
# occlusion, (cEmi, alphaCutoff): sixteen vertex attributes in all, the most every OpenGL device has
MATERIAL_FLOATS = 4 + 4 + 4 + 4 + 4 + 4


def material_row(m: Material) -> np.ndarray:
    """A material's uniforms as the per-instance floats batched draws read (see front.glsl)."""
    tex = np.asarray(m.tex_transform, np.float64)
    return np.concatenate([m.color, m.specular, (m.power, m.gi, float(m.double_sided), m.metallic),
                           tex[0], (m.roughness,), tex[1], (m.occlusion,), m.emissive,
                           (-1.0 if m.alpha_cutoff is None else m.alpha_cutoff,)]).astype("f4")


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
    normal_matrices: np.ndarray | None = field(default=None, repr=False)  # computed when not given

    def __post_init__(self) -> None:
        self.transforms = np.asarray(self.transforms, np.float64).reshape(-1, 4, 4)
        if self.normal_matrices is None:
            self.normal_matrices = normal_matrices(self.transforms)

    @classmethod
    def create(cls, ctx: "EvalContext | None", mesh: GPUMesh, transforms: np.ndarray, material: Material,
               name: str = "") -> "SceneObject":
        """An object; ``ctx`` is not used any more (drawers upload the instance data), kept so
        that callers need not change."""
        return cls(mesh, transforms, material, name)

    @property
    def count(self) -> int:
        return len(self.transforms)

    @property
    def normal_mapped(self) -> bool:
        """Whether it is drawn with its material's normal map (that needs the mesh's tangents)."""
        return self.material.normal_mapped and self.mesh.tbo is not None

    @property
    def second_uvs(self) -> bool:
        """Whether its material reads the mesh's second uv set (a glTF texture on another TEXCOORD_n)."""
        return self.mesh.ubo is not None and any(entry[0] for entry in self.material.map_uvs.values())

    def buffer_transforms(self) -> np.ndarray:
        """(n, 4, 4) float64: the vertex buffer's coordinates (relative to the mesh's offset) -> world."""
        model = self.transforms.copy()
        model[:, :3, 3] += model[:, :3, :3] @ self.mesh.offset
        return model

    def instance_rows(self, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Per-instance vertex attributes (n, 25) float32: tW, mapping the vertex buffer's
        coordinates to world minus ``origin`` (composed in float64, then rounded), and the
        normal matrix, both column-major."""
        return instance_rows(self.buffer_transforms(), self.normal_matrices, origin)

    def instance_bounds(self) -> np.ndarray:
        """Axis-aligned world bounds of each instance, shape (n, 2, 3)."""
        lo, hi = self.mesh.data.bounds
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        world = np.einsum("nij,cj->nci", self.transforms, corners)[..., :3]
        return np.stack([world.min(axis=1), world.max(axis=1)], axis=1)

    def world_triangles(self) -> np.ndarray:
        """All instances' triangles in world space, shape (n * m, 3, 3) float64 (for ray casting)."""
        tri = self.mesh.data.triangles()
        homo = np.concatenate([tri, np.ones(tri.shape[:2] + (1,))], axis=2)
        return np.einsum("nij,mkj->nmki", self.transforms, homo)[..., :3].reshape(-1, 3, 3)


def instance_rows(model: np.ndarray, normals: np.ndarray, origin) -> np.ndarray:
    """(n, 25) float32 rows of tW relative to ``origin`` (subtracted in float64) and the normal matrix."""
    rows = np.empty((len(model), INSTANCE_FLOATS))
    rows[:, :16] = model.transpose(0, 2, 1).reshape(-1, 16)
    rows[:, 12:15] -= np.asarray(origin, np.float64)
    rows[:, 16:] = normals.transpose(0, 2, 1).reshape(-1, 9)
    return rows.astype("f4")


@dataclass(eq=False)
class InstanceArrays:
    """All instances of a scene as arrays, object after object in scene order: what batched
    drawing and culling work on without a Python loop over objects."""

    model: np.ndarray  # (n, 4, 4) float64: the vertex buffer's coordinates -> world
    normals: np.ndarray  # (n, 3, 3) normal matrices
    materials: np.ndarray  # (n, MATERIAL_FLOATS) float32
    centres: np.ndarray  # (n, 3) world centres of bounding spheres (and of the boxes)
    radii: np.ndarray  # (n,) their radii
    first: np.ndarray  # (objects,) each object's first instance
    counts: np.ndarray  # (objects,) its instance count
    halves: np.ndarray | None = None  # (n, 3) half extents of the world-axis-aligned boxes

    @functools.cached_property
    def centres_by_axis(self) -> np.ndarray:
        """(3, n) the centres, one row an axis (what culling reads fastest)."""
        return np.ascontiguousarray(self.centres.T)

    @functools.cached_property
    def reach(self) -> np.ndarray:
        """(n,) how far outside a plane a centre may lie and its sphere still reach in: the radius
        and a margin for the rounding of the plane test."""
        return self.radii * (1.0 + 1e-9) + 1e-12

    @property
    def boxes(self) -> np.ndarray:
        """(n, 2, 3) world-axis-aligned bounds of each instance (exactly those of its mesh's box)."""
        return np.stack([self.centres - self.halves, self.centres + self.halves], axis=1)

    @property
    def object_of(self) -> np.ndarray:
        """(n,) the index of each instance's object."""
        return np.repeat(np.arange(len(self.counts)), self.counts)

    @classmethod
    def of(cls, objects: tuple[SceneObject, ...]) -> "InstanceArrays":
        counts = np.array([o.count for o in objects], np.int64)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        if not objects:
            return cls(np.zeros((0, 4, 4)), np.zeros((0, 3, 3)), np.zeros((0, MATERIAL_FLOATS), "f4"),
                       np.zeros((0, 3)), np.zeros(0), first[:0], counts, np.zeros((0, 3)))
        model = np.concatenate([o.buffer_transforms() for o in objects])
        normals = np.concatenate([o.normal_matrices for o in objects])
        rows = np.array([material_row(o.material) for o in objects], "f4")
        materials = np.repeat(rows, counts, axis=0)
        # the largest stretch of each 3x3 (sqrt of the largest eigenvalue of M^T M, bounded by its
        # largest absolute row sum: exact for rotations times scales)
        linear = model[:, :3, :3]
        stretch = np.sqrt(np.abs(np.einsum("nki,nkj->nij", linear, linear)).sum(axis=2).max(axis=1))
        radii = stretch * np.repeat([o.mesh.radius for o in objects], counts)
        # a box centred on the mesh offset (the bounds' centre): world half extents |M| @ local half extents
        local = np.repeat([np.ptp(o.mesh.data.bounds, axis=0) / 2 if o.mesh.vertices else np.zeros(3)
                           for o in objects], counts, axis=0)
        halves = np.einsum("nij,nj->ni", np.abs(linear), local)
        return cls(model, normals, materials, model[:, :3, 3].copy(), radii, first, counts, halves)

    def __len__(self) -> int:
        return len(self.model)

    def rows(self, origin) -> np.ndarray:
        """(n, INSTANCE_FLOATS + MATERIAL_FLOATS) float32: transforms relative to ``origin``, then materials."""
        return np.concatenate([instance_rows(self.model, self.normals, origin), self.materials], axis=1)


@dataclass(eq=False)
class Scene:
    """Objects to draw, in order. ``serial`` is unique for the process (drawers key what they
    prepared for a scene value by it)."""

    objects: tuple[SceneObject, ...] = ()
    serial: int = field(default_factory=lambda: next(_serials))

    @functools.cached_property
    def material_shaders(self) -> tuple[tuple[str | None, bool, bool], ...]:
        """The distinct (shader, pbr, masked) of the objects' materials, in order of first use
        (shader None: the drawing node's default, or its metallic-roughness counterpart where pbr)."""
        return tuple(dict.fromkeys((o.material.shader, o.material.pbr, o.material.masked) for o in self.objects))

    @functools.cached_property
    def vertex_colored(self) -> bool:
        """Whether any object's mesh has vertex colours (known once per scene value)."""
        return any(o.mesh.cbo is not None for o in self.objects)

    @functools.cached_property
    def normal_mapped(self) -> bool:
        """Whether any object is drawn with a normal map (its material has one, its mesh tangents)."""
        return any(o.normal_mapped for o in self.objects)

    @functools.cached_property
    def second_uvs(self) -> bool:
        """Whether any object's material reads its mesh's second uv set."""
        return any(o.second_uvs for o in self.objects)

    @functools.cached_property
    def arrays(self) -> InstanceArrays:
        """The instances of every object as arrays (built once per scene value)."""
        return InstanceArrays.of(self.objects)

    def bounds(self) -> np.ndarray | None:
        """World-axis-aligned bounds of every instance, (2, 3); None without instances."""
        if not len(self.arrays):
            return None
        boxes = self.arrays.boxes
        return np.array([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])

    def world_triangles(self) -> np.ndarray:
        if not self.objects:
            return np.zeros((0, 3, 3))
        return np.concatenate([o.world_triangles() for o in self.objects])
