"""Scene description: meshes and primitives with materials, groups, cameras and lights."""
from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Callable

import numpy as np

from mre_graph import Code, Finding, Input, Node, Output, PathType, PinType, PinValueError, check_shader, file_stamp, \
    register_type
from mre_graph.render import (CREASE_DEGREES, GLTF_SUFFIXES, PRIMITIVES, Camera as CameraValue, DegeneratePrimitive,
                              GPUMesh, Light, Material, MeshFileError, Scene as SceneValue, SceneObject,
                              inspect_gltf, load_mesh_file, load_texture_file, look_at, normal_matrices, primitive,
                              read_gltf_camera, repeat_to, rotations_euler, trs_many)


class ReadPathType(PathType):
    """A file the render reads: a path that ``mre validate`` also reads as the render does, so a
    file that cannot be used fails there too (a mesh file's read lands in the mesh cache, so the
    render after it does not read it again)."""

    def __init__(self, name: str, read: Callable[[Path], object], what: str) -> None:
        self.name, self.read, self.what = name, read, what

    def check(self, value, pin, env):
        found = super().check(value, pin, env)
        if found or not value:
            return found
        try:
            self.read(Path(value))
        except (MeshFileError, OSError) as exc:
            return found + [Finding(pin, str(exc), code=Code.UNSUPPORTED_FILE)]
        return found

    def describe(self, pin):
        return f"{self.what} path (relative to the patch)"


register_type(ReadPathType("mesh_path", load_mesh_file, "a mesh file"))  # every buffer, accessor, index, image
register_type(ReadPathType("camera_path", read_gltf_camera, "a glTF file"))  # its first camera, placed by its nodes


class Mesh(Node):
    """One object: a mesh file (glTF/GLB, OBJ, PLY, STL, OFF) or a primitive, with a material.

    The transform pins take spreads: N transforms draw N instances in one instanced
    draw (shorter spreads repeat). ``matrix``, when given, replaces translate/rotate/scale.
    A file's own vertex normals and uvs are used where it has them (OBJ vn/vt, PLY
    nx ny nz, glTF NORMAL/TEXCOORD_0); normals are computed, split at ``crease``
    degrees, only for meshes that carry none.
    """

    category = "Scene"
    file = Input("mesh_path", None, doc="mesh file, relative to the patch (overrides primitive)")
    primitive = Input("enum", "box", choices=PRIMITIVES, doc="procedural shape when no file is given")
    size = Input("vec3", (1.0, 1.0, 1.0), min=0.0, doc="box extents; plane uses x and z")
    radius = Input("float", 0.5, min=1e-6, doc="sphere, cylinder, capsule radius; torus major radius")
    height = Input("float", 1.0, min=0.0, doc="cylinder height, capsule straight part")
    tube = Input("float", 0.2, min=1e-6, doc="torus tube radius")
    segments = Input("int", 32, min=3, max=1024, doc="tessellation of round primitives")
    crease = Input("float", CREASE_DEGREES, min=0.0, max=180.0,
                   doc="crease angle in degrees for normals the engine computes (files without normals; "
                       "box, cylinder, torus, capsule): edges folding more sharply are hard. Files that "
                       "carry normals keep them")
    translate = Input("vec3", (0.0, 0.0, 0.0), spread=True, doc="position(s), one per instance")
    rotate = Input("vec3", (0.0, 0.0, 0.0), spread=True, doc="rotation(s) in degrees: x, then y, then z")
    scale = Input("vec3", (1.0, 1.0, 1.0), spread=True, doc="scale(s) per axis (non-uniform allowed)")
    matrix = Input("mat4", None, spread=True, doc="object -> world matrices; replace translate/rotate/scale")
    shader = Input("string", "", doc="MRT shader name (empty: the FillFront's default)")
    material = Input("material", None, doc="a material shader's node (its own uniforms as pins, e.g. Toon_MRT): "
                                           "replaces shader; mre nodes lists them under Material")
    color = Input("color", None, doc="albedo cAmb (empty: the file's base colour, else 0.8 grey)")
    specular = Input("color", (0.35, 0.35, 0.35, 1.0), doc="specular colour cSpc")
    power = Input("float", 25.0, min=0.01, max=10000.0, doc="Phong exponent")
    gi = Input("float", 1.0, min=0.0, max=1.0, doc="GI flag: 0 switches SSAO and cube-map light off")
    texture = Input("path", None, doc="colour texture (sRGB), overrides the file's")
    tex_scale = Input("vec2", (1.0, 1.0), doc="texture coordinate scale (tTex)")
    tex_offset = Input("vec2", (0.0, 0.0), doc="texture coordinate offset (tTex)")
    tex_rotate = Input("float", 0.0, doc="texture coordinate rotation in degrees (tTex)")
    cull = Input("enum", "back", choices=("back", "front", "none"), doc="faces not drawn")
    double_sided = Input("bool", False, doc="light back faces with the flipped normal")
    metallic = Input("float", None, min=0.0, max=1.0,
                     doc="metallic-roughness shading: 0 non-metal .. 1 metal (empty: the file's, else 0); "
                         "a file's material or either of these pins draws the object with the PBR shaders")
    roughness = Input("float", None, min=0.0, max=1.0, doc="metallic-roughness shading: 0 mirror .. 1 matte "
                                                           "(empty: the file's, else 0.5)")
    emissive = Input("color", None, doc="light the surface gives off, linear, added by the PBR shaders "
                                        "(empty: the file's, else none)")
    alpha_cutoff = Input("float", None, min=0.0, max=1.0,
                         doc="cut out where the base colour's alpha (colour times texture) is below this, in "
                             "the front pass and the shadow maps, as glTF's MASK (empty: the file's, else opaque)")
    scene = Output("scene")

    def evaluate(self, ctx, **pins):
        return SceneValue(tuple(build_objects(ctx, pins, "")))

    @classmethod
    def check(cls, values, env):
        """The MRT shader named in ``shader`` exists."""
        return [f for i, name in enumerate(values.get("shader", ())) for f in check_shader("shader", name, env, (i,))]


OBJECT_FIELDS = Mesh.pins.inputs
# the keys whose values resolve against the patch's folder and name files to watch (file, texture)
_PATH_KEYS = {k for k, d in OBJECT_FIELDS.items()
              if type(d.type).resolve is not PinType.resolve or type(d.type).watched_files is not PinType.watched_files}
_CHECKED_KEYS = {k for k, d in OBJECT_FIELDS.items() if type(d.type).check is not PinType.check}  # mre validate


class ObjectSpecType(PinType):
    """A mapping of Mesh pins (``{primitive: box, translate: [0, 1, 0], color: '#ff0000'}``)."""

    name = "object"

    def validate(self, value, pin):
        if not isinstance(value, dict):
            raise PinValueError(f"expected a mapping of Mesh pins, got {type(value).__name__}")
        out = {}
        for key, raw in value.items():
            decl = OBJECT_FIELDS.get(key) if key != "name" else None
            if key == "name":
                out["name"] = str(raw)
                continue
            if decl is None:
                raise PinValueError(f"unknown object key '{key}' (keys: name, {', '.join(OBJECT_FIELDS)})", (key,))
            try:
                spread = decl.validate_spread(raw) if decl.spread else [decl.type.validate(raw, decl)]
            except ValueError as exc:
                raise PinValueError(f"'{key}': {exc}", (key,) + getattr(exc, "path", ())) from None
            out[key] = spread if decl.spread else spread[0]
        if "file" not in out and "primitive" not in out:
            raise PinValueError("an object needs 'primitive' or 'file'")
        return out

    def resolve(self, value, base_dir):
        return {k: self._each(k, v, lambda d, x: d.type.resolve(x, base_dir)) if k in _PATH_KEYS else v
                for k, v in value.items()}

    def watched_files(self, value):
        return [f for k, v in value.items() if k in _PATH_KEYS
                for fs in _listed(self._each(k, v, lambda d, x: d.type.watched_files(x))) for f in fs]

    def check(self, value, pin, env):
        """Each key's own check (a missing ``file`` or ``texture``), located at the key."""
        found = []
        for key, raw in value.items():
            if key not in _CHECKED_KEYS:
                continue
            decl = OBJECT_FIELDS[key]
            for i, v in enumerate(raw if decl.spread else [raw]):
                at = (key, i) if decl.spread else (key,)
                found += [Finding(pin, f"'{key}': {f.message}", at + f.path, f.code)
                          for f in decl.type.check(v, pin, env)]
        return found

    @staticmethod
    def _each(key, value, fn):
        """``fn(decl, v)`` on a field's value (on each value of a spread field)."""
        decl = OBJECT_FIELDS.get(key)
        if decl is None:
            return value
        return [fn(decl, v) for v in value] if decl.spread else fn(decl, value)

    def describe(self, pin):
        return "a mapping of Mesh pins"

    def schema(self, pin):
        props = {"name": {"type": "string"}}
        props.update({k: (d.schema() if d.spread else d.type.schema(d)) for k, d in OBJECT_FIELDS.items()})
        return {"type": "object", "properties": props, "additionalProperties": False}


def _listed(value) -> list:
    return value if isinstance(value, list) else [value]


OBJECT = register_type(ObjectSpecType())


class Scene(Node):
    """Several objects written inline, each a mapping of Mesh pins (see `mre nodes Mesh`)::

        objects:
          - {primitive: plane, size: [20, 0, 20], color: [0.6, 0.6, 0.6]}
          - {file: bunny.glb, translate: [0, 0, 1], scale: [2, 2, 2]}
    """

    category = "Scene"
    objects = Input("object", [], spread=True, doc="the objects (Mesh pins as keys)")
    scene = Output("scene")

    def evaluate(self, ctx, objects):
        """Each object is built once per description (and the stamps of its files): a change to
        one object's pins rebuilds that object only, the others keep their SceneObjects (and so
        their serials, which drawers key their GPU data by)."""
        built = []
        for i, spec in enumerate(objects):
            name = spec.get("name", f"object{i}")
            files = tuple(file_stamp(ctx.path(spec[k])) for k in ("file", "texture") if spec.get(k))
            key = ("object", name, repr(sorted(spec.items())), files)
            built += ctx.cached(key, lambda spec=spec, name=name: self._build(ctx, spec, name))
        return SceneValue(tuple(built))

    @classmethod
    def check(cls, values, env):
        """Each object's MRT shader exists (its files are checked by the ``object`` pin type)."""
        return [Finding(f.pin, f"'shader': {f.message}", f.path, f.code)
                for i, spec in enumerate(values.get("objects", ()))
                for f in check_shader("objects", spec.get("shader", ""), env, (i, "shader"))]

    @staticmethod
    def _build(ctx, spec: dict, name: str) -> list[SceneObject]:
        pins = {k: (d.default_spread if d.spread else d.default) for k, d in OBJECT_FIELDS.items()}
        pins.update({k: v for k, v in spec.items() if k != "name"})
        return build_objects(ctx, pins, name, pin="objects")


class Group(Node):
    """Joins up to four scenes into one (as vvvv's Group)."""

    category = "Scene"
    input1 = Input("scene", None)
    input2 = Input("scene", None)
    input3 = Input("scene", None)
    input4 = Input("scene", None)
    scene = Output("scene")

    def evaluate(self, ctx, input1, input2, input3, input4):
        objects = []
        for part in (input1, input2, input3, input4):
            if part is not None:
                objects += part.objects
        return SceneValue(tuple(objects))


class Camera(Node):
    """A perspective camera: position / target / up, or a camera -> world matrix, or the
    first camera of a glTF file. The aspect ratio comes from the render size."""

    category = "Scene"
    position = Input("vec3", (6.0, 4.0, 8.0), doc="eye position")
    target = Input("vec3", (0.0, 1.0, 0.0), doc="point looked at")
    up = Input("vec3", (0.0, 1.0, 0.0), doc="up direction")
    fov = Input("float", 40.0, min=0.1, max=179.0, doc="vertical field of view in degrees")
    near = Input("float", 0.1, min=1e-6, doc="near clipping distance")
    far = Input("float", 1000.0, min=1e-5, doc="far clipping distance")
    matrix = Input("mat4", None, doc="camera -> world matrix (overrides position/target/up)")
    file = Input("camera_path", None, doc="glTF file whose first camera (in scene order, placed by its nodes) to use "
                                     "(overrides the rest)")
    shift = Input("vec2", (0.0, 0.0), min=-10.0, max=10.0,
                  doc="lens shift in NDC units (1 = half the image): an off-axis frustum")
    camera = Output("camera")

    def evaluate(self, ctx, position, target, up, fov, near, far, matrix, file, shift):
        if far <= near:
            raise ctx.error("far", f"far ({far}) must be greater than near ({near})")
        if file:
            return _gltf_camera(ctx, file)
        if matrix is not None:
            try:
                view = np.linalg.inv(matrix)
            except np.linalg.LinAlgError:
                raise ctx.error("matrix", "the camera matrix is not invertible") from None
            return CameraValue(view, fov, near, far, tuple(shift))
        try:
            view = look_at(position, target, up)
        except ValueError as exc:
            raise ctx.error("target", str(exc)) from None
        return CameraValue(view, fov, near, far, tuple(shift))


def _gltf_camera(ctx, file) -> CameraValue:
    """The glTF file's first camera (:func:`~mre_graph.render.read_gltf_camera`); the aspect
    ratio follows the render size, as every camera's does."""
    try:
        camera = read_gltf_camera(ctx.path(file))
    except (MeshFileError, OSError) as exc:
        raise ctx.error("file", str(exc)) from None
    # glTF: no zfar is an infinite far plane; a finite one keeps the depth buffer's precision
    far = camera.zfar if camera.zfar is not None else max(1000.0, camera.znear * 1e4)
    return CameraValue(np.linalg.inv(camera.world), camera.fov, camera.znear, far)


class DirectionalLight(Node):
    """A light from one direction (the sun), with an ambient term."""

    category = "Scene"
    direction = Input("vec3", (-0.5, -1.0, -0.3), doc="the way the light travels (world space)")
    color = Input("color", (1.0, 1.0, 1.0, 1.0))
    intensity = Input("float", 3.0, min=0.0)
    ambient = Input("color", (0.05, 0.05, 0.06, 1.0), doc="ambient light colour (lAmb)")
    light = Output("light")

    def evaluate(self, ctx, direction, color, intensity, ambient):
        d = np.asarray(direction, np.float64)
        if np.linalg.norm(d) < 1e-12:
            raise ctx.error("direction", "the light direction must not be zero")
        d = d / np.linalg.norm(d)
        return Light("directional", tuple(c * intensity for c in color[:3]), tuple(ambient[:3]), direction=tuple(d))


class PointLight(Node):
    """A light at a point with attenuation 1 / (a0 + a1 d + a2 d^2)."""

    category = "Scene"
    position = Input("vec3", (2.0, 4.0, 2.0))
    color = Input("color", (1.0, 1.0, 1.0, 1.0))
    intensity = Input("float", 10.0, min=0.0)
    attenuation = Input("vec3", (1.0, 0.0, 1.0), min=0.0, doc="a0, a1, a2")
    ambient = Input("color", (0.05, 0.05, 0.06, 1.0), doc="ambient light colour (lAmb)")
    light = Output("light")

    def evaluate(self, ctx, position, color, intensity, attenuation, ambient):
        if sum(attenuation) <= 0:
            raise ctx.error("attenuation", "at least one attenuation term must be positive")
        return Light("point", tuple(c * intensity for c in color[:3]), tuple(ambient[:3]),
                     position=tuple(position), attenuation=tuple(attenuation))


# -- building objects -------------------------------------------------------------------------------
def vec3_rows(values) -> np.ndarray:
    """A spread of vec3 pin values (tuples) as an (n, 3) float64 array."""
    return np.fromiter(itertools.chain.from_iterable(values), np.float64, count=3 * len(values)).reshape(-1, 3)


def instance_transforms(translate_, rotate_, scale_, matrix_) -> tuple[np.ndarray, np.ndarray, int | None]:
    """Per-instance object -> world matrices, their normal matrices, and the first instance whose
    transform squashes the object flat (None: none does). Spreads repeat to the longest (vvvv
    slicing); built as arrays, and from translate/rotate/scale the normal matrices are R S^-1,
    each rotation computed once however often it repeats."""
    if matrix_ and matrix_[0] is not None:
        transforms = np.asarray(matrix_, np.float64).reshape(-1, 4, 4)
        flat = np.flatnonzero(~_invertible(transforms[:, :3, :3]))
        normals = normal_matrices(transforms) if not len(flat) else None
        return transforms, normals, int(flat[0]) if len(flat) else None
    count = max(len(translate_), len(rotate_), len(scale_)) if translate_ and rotate_ and scale_ else 0
    t, r, sc = (vec3_rows(v) for v in (translate_, rotate_, scale_))
    size = np.abs(sc).max(axis=1)
    flat = np.flatnonzero(~((size > 0) & (np.abs(sc.prod(axis=1)) > 1e-12 * size ** 3)))
    if len(flat):
        return np.zeros((0, 4, 4)), None, int(flat[0])
    normals = repeat_to(rotations_euler(r), count) * repeat_to(1.0 / sc, count)[:, None, :]
    return trs_many(t, r, sc, count=count), normals, None


def _invertible(m: np.ndarray) -> np.ndarray:
    """Whether each (n, 3, 3) transform keeps volume (relative to its size): zero scales and
    singular matrices do not."""
    size = np.abs(m).reshape(-1, 9).max(axis=1)
    det = np.einsum("ni,ni->n", m[:, :, 0], np.cross(m[:, :, 1], m[:, :, 2]))  # the triple product
    return (size > 0) & (np.abs(det) > 1e-12 * size ** 3)


def tex_matrix(scale_uv, offset, degrees) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return np.array([[c * scale_uv[0], -s * scale_uv[1], offset[0]],
                     [s * scale_uv[0], c * scale_uv[1], offset[1]],
                     [0.0, 0.0, 1.0]])


def build_objects(ctx, pins: dict, name: str, pin: str | None = None) -> list[SceneObject]:
    """SceneObjects for one mesh/primitive description (a file may hold several meshes). Meshes
    and textures are uploaded once and cached by what made them (file stamps, parameters)."""
    if pins.get("file"):
        path = ctx.path(pins["file"])
        key = ("file", str(path), file_stamp(path), pins["crease"])
        if key[2][1] < 0:
            raise ctx.error(pin or "file", f"mesh file not found: {path}")

        def load():
            try:
                return [GPUMesh.upload(ctx, m) for m in load_mesh_file(path, pins["crease"])]
            except MeshFileError as exc:
                raise ctx.error(pin or "file", str(exc)) from None
        meshes = ctx.cached(key, load)
        if path.suffix.lower() in GLTF_SUFFIXES:
            ignored = ctx.cached(("gltf-ignored", key), lambda: inspect_gltf(path).note(path.name))
            if ignored:
                ctx.warn(ignored)
    else:
        params = dict(size=tuple(pins["size"]), radius=pins["radius"], height=pins["height"],
                      tube=pins["tube"], segments=pins["segments"], crease=pins["crease"])
        key = ("primitive", pins["primitive"], tuple(sorted(params.items())))
        try:
            meshes = ctx.cached(key, lambda: [GPUMesh.upload(ctx, primitive(pins["primitive"], **params))])
        except DegeneratePrimitive as exc:
            raise ctx.error(pin or ("tube" if pins["primitive"] == "torus" else "radius"), str(exc)) from None
    transforms, normals, flat = instance_transforms(pins["translate"], pins["rotate"], pins["scale"], pins["matrix"])
    if flat is not None:
        by_matrix = bool(pins["matrix"]) and pins["matrix"][0] is not None
        raise ctx.error(pin or ("matrix" if by_matrix else "scale"),
                        f"instance {flat}'s transform squashes the object flat (its 3x3 part is not invertible: "
                        "a zero scale or a singular matrix); normals cannot be transformed")
    texture = load_texture_file(ctx, pins["texture"], pin or "texture") if pins.get("texture") else None
    custom = pins.get("material")
    objects = []
    for index, gpu_mesh in enumerate(meshes):
        data = gpu_mesh.data
        own_texture = texture
        if own_texture is None and data.texture is not None:
            own_texture = ctx.cached(("embedded", key, index), lambda d=data: ctx.image_texture(d.texture))
        color = pins["color"] if pins["color"] is not None else (data.color or (0.8, 0.8, 0.8, 1.0))
        # a file's double-sided material draws both faces, lit from the side seen
        cull = "none" if data.double_sided else pins["cull"]
        # an unlit file material (KHR_materials_unlit) draws its colour as it is, as Constant_MRT does
        shader = custom.shader if custom is not None else pins["shader"] or ("Constant_MRT" if data.unlit else None)
        material = Material(shader, tuple(color), tuple(pins["specular"]), pins["power"],
                            pins["gi"], own_texture,
                            tex_matrix(pins["tex_scale"], pins["tex_offset"], pins["tex_rotate"]),
                            cull, pins["double_sided"] or data.double_sided, **_pbr(ctx, pins, data, (key, index)),
                            samplers={k: v for k, v in data.samplers.items() if k != "tex0" or texture is None},
                            map_uvs=data.map_uvs,
                            alpha_cutoff=pins["alpha_cutoff"] if pins["alpha_cutoff"] is not None else data.alpha_cutoff,
                            params=custom.uniforms if custom is not None else {},
                            param_textures=custom.textures if custom is not None else {})
        objects.append(SceneObject(gpu_mesh, transforms, material, name or data.name, normal_matrices=normals))
    return objects


def _pbr(ctx, pins: dict, data, key) -> dict:
    """The metallic-roughness part of an object's material: its pins, else its file's, else the
    defaults; maps uploaded once per file mesh (linear, but the emissive map sRGB)."""
    pbr = data.pbr
    given = pins["metallic"] is not None or pins["roughness"] is not None
    out = {"pbr": pbr is not None or given,
           "metallic": pins["metallic"] if pins["metallic"] is not None else (pbr.metallic if pbr else 0.0),
           "roughness": pins["roughness"] if pins["roughness"] is not None else (pbr.roughness if pbr else 0.5),
           "emissive": tuple(pins["emissive"][:3]) if pins["emissive"] is not None else
           (pbr.emissive if pbr else (0.0, 0.0, 0.0))}
    if pbr is not None:
        out["occlusion"] = pbr.occlusion_strength
        out["normal_scale"] = pbr.normal_scale
        out["maps"] = {uniform: ctx.cached(("map", key, uniform), lambda p=pixels, s=srgb: ctx.image_texture(p, srgb=s))
                       for uniform, pixels, srgb in (("texMetalRough", pbr.metal_rough_map, False),
                                                     ("texOcclusion", pbr.occlusion_map, False),
                                                     ("texEmissive", pbr.emissive_map, True),
                                                     ("texNormal", pbr.normal_map, False)) if pixels is not None}
    return out
