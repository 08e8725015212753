"""The compute rasteriser: a scene into a visibility buffer, then a resolve per object.

For devices whose graphics pipeline is the bottleneck (data-centre GPUs run it on a few SMs
and ROPs), FillFront can rasterise in compute shaders instead (``raster: compute``):

1. ``visbuffer_clear``: every pixel empty (no id, depth 1), the counters 0;
2. ``visbuffer_setup``, one dispatch for every object, one invocation per (instance, triangle):
   transform, clip (near, far, guard band), cull, snap; small triangles are rasterised there,
   larger ones appended to a list;
3. ``visbuffer_scan``: each large triangle's range of 16x16-pixel tiles (a prefix sum), and
   ``visbuffer_tiles``: one work group per tile of a large triangle (an indirect dispatch), so a
   screen-sized triangle is spread over thousands of work groups;
4. the resolve: ``visbuffer_classify`` lists the 8x8 tiles each object shows,
   ``visbuffer_objects`` places the lists, and each object's material, compiled as a compute
   shader (``MRE_RESOLVE``, see ``shaders/visbuffer_resolve.glsl``), runs over its own tiles
   (an indirect dispatch) and writes the MRT images.

Visibility is one 64-bit ``atomicMin`` of depth|id per covered pixel where the device has
64-bit atomics (``atomic64``), else two passes of 32-bit atomics (``two_pass``): the nearest
depth, then the smallest id at exactly that depth. Ids grow in draw order, so depth ties go to
the earlier draw, as the hardware test ``<`` decides. Nothing is read back to the CPU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Hashable, Literal, Mapping

import numpy as np

from ..gl.gpu import Indirect
from ..gl.sample import Sample
from .scene import INSTANCE_FLOATS

if TYPE_CHECKING:
    from ..context import EvalContext
    from ..gl.textures import Texture
    from .scene import SceneObject

Visibility = Literal["atomic64", "two_pass", "count", "emulated64"]
VIS_MODES: dict[str, int] = {"atomic64": 0, "two_pass": 1, "count": 2, "emulated64": 3}
CULL = {"none": 0, "back": 1, "front": 2}
GUARD_PIXELS = 4096  # the guard band beyond the viewport: snapped coordinates stay exact in doubles
BIG_CAPACITY = 1 << 16  # large (sub-)triangles per frame before the setup stage rasterises them itself
BIG_WORDS, OBJECT_WORDS, TABLE_WORDS = 20, 8, 8
VERTEX_FLOATS = 8  # a mesh vertex: position, normal, uv
STATE_WORDS, STATE_TILES_ARGS = 16, 4
RESOLVE_TILE = 8
EMPTY = 0xFFFFFFFF
GROUPS_X = 32768
SMALL_PIXELS = 16  # triangles whose pixel box is under this on both sides are rasterised by the setup


@dataclass(frozen=True)
class Draw:
    """One object as the compute raster sees it: its instance buffer (relative to the view's
    origin, as the draws upload it), its culling and its first id."""

    obj: "SceneObject"
    instances: Any  # moderngl.Buffer: 25 floats per instance
    cull: str
    base: int

    @property
    def triangles(self) -> int:
        return len(self.obj.mesh.data.faces)

    @property
    def ids(self) -> int:
        return self.triangles * self.obj.count


@dataclass
class VisibilityBuffer:
    """The GPU buffers of one raster size (cached by the node), and the draws of the last frame."""

    size: tuple[int, int]
    vis: Any
    state: Any
    big: Any
    prefix: Any
    overflow: Any
    draws: list[Draw]
    shared: dict[str, Any] | None = None  # the draws' meshes, instances and table (see _shared)


RASTER_STAGES = ("visbuffer_clear.glsl", "visbuffer_setup.glsl", "visbuffer_scan.glsl", "visbuffer_tiles.glsl",
                 "visbuffer_classify.glsl", "visbuffer_objects.glsl")
MODE_STAGES = ("visbuffer_setup.glsl", "visbuffer_tiles.glsl")  # compiled per visibility path


def mode_defines(mode: Visibility) -> dict[str, int]:
    """The defines of the stages compiled per visibility path."""
    return {"MRE_VIS_MODE": VIS_MODES[mode], "MRE_VIS_SMALL": SMALL_PIXELS}


def compile_raster(ctx: "EvalContext", mode: Visibility) -> None:
    """Compile every raster stage for a visibility path (raises the first compile error)."""
    for shader in RASTER_STAGES:
        ctx.compute_program(shader, mode_defines(mode) if shader in MODE_STAGES else None)


def groups_for(count: int, local: int) -> tuple[int, int]:
    """Work groups for ``count`` invocations of ``local`` each, laid out as (x <= 32768, y) rows."""
    n = max(0, math.ceil(count / local))
    return (n, 1) if n <= GROUPS_X else (GROUPS_X, math.ceil(n / GROUPS_X))


def groups_for_grid(size: tuple[int, int], tile: int) -> tuple[int, int]:
    """Work groups of ``tile`` x ``tile`` invocations covering an image."""
    return (math.ceil(size[0] / tile), math.ceil(size[1] / tile))


def plan_draws(objects, instance_buffers: Mapping[int, Any], cull: str | None = None) -> list[Draw]:
    """Give each object its first id (in draw order); refuses scenes of 2^32 - 1 ids or more."""
    draws, base = [], 0
    for obj in objects:
        draw = Draw(obj, instance_buffers[obj.serial], cull or obj.material.cull, base)
        base += draw.ids
        draws.append(draw)
    if base >= EMPTY:
        raise ValueError(f"the compute raster numbers triangles x instances in 32 bits: {base} is too many")
    return draws


def _buffers(ctx: "EvalContext", size: tuple[int, int], ids: int) -> dict[str, Any]:
    w, h = size
    make = lambda: {  # noqa: E731
        "vis": ctx.storage_buffer(8 * w * h), "state": ctx.storage_buffer(4 * STATE_WORDS),
        "big": ctx.storage_buffer(4 * BIG_WORDS * BIG_CAPACITY), "prefix": ctx.storage_buffer(4 * BIG_CAPACITY)}
    fixed = ctx.cached(("visbuffer", w, h), make)
    words = max(1, math.ceil(ids / 32))
    overflow = ctx.cached(("visbuffer-overflow", words), lambda: ctx.storage_buffer(4 * words))
    return dict(fixed, overflow=overflow)


def rasterise(ctx: "EvalContext", draws: list[Draw], size: tuple[int, int], view: np.ndarray,
              projection: np.ndarray, mode: Visibility) -> VisibilityBuffer:
    """Rasterise the draws into a visibility buffer (``count`` mode: coverage counts instead)."""
    w, h = size
    b = _buffers(ctx, size, sum(d.ids for d in draws))
    defines = mode_defines(mode)
    overflow_words = b["overflow"].size // 4
    ctx.compute("visbuffer_clear.glsl", groups_for(max(w * h, overflow_words, STATE_WORDS), 256),
                buffers={0: b["vis"], 1: b["state"], 9: b["overflow"]},
                uniforms={"mre_pixels": w * h, "mre_overflow_words": overflow_words,
                          "mre_empty_id": 0 if mode == "count" else EMPTY})
    guard = (1.0 + 2.0 * GUARD_PIXELS / w, 1.0 + 2.0 * GUARD_PIXELS / h)
    common = {"tV": view, "tP": projection, "mre_size": (w, h), "mre_big_capacity": BIG_CAPACITY,
              "mre_guard": guard}
    passes = (0, 1) if mode == "two_pass" else (0,)
    drawn = [d for d in draws if d.ids]
    shared = _shared(ctx, drawn) if drawn else None
    for vis_pass in passes:
        if shared is not None:  # every object in one dispatch (visbuffer_setup.glsl's table)
            total = drawn[-1].base + drawn[-1].ids
            ctx.compute("visbuffer_setup.glsl", groups_for(total, 64), defines=defines,
                        uniforms=dict(common, mre_object_count=len(drawn), mre_total_ids=total, mre_vis_pass=vis_pass),
                        buffers={0: b["vis"], 1: b["state"], 2: b["big"], 4: shared["vertices"],
                                 5: shared["indices"], 6: shared["instances"], 9: b["overflow"], 10: shared["table"]})
        if vis_pass == 0:
            ctx.compute("visbuffer_scan.glsl", (1,), buffers={1: b["state"], 2: b["big"], 3: b["prefix"]},
                        uniforms={"mre_big_capacity": BIG_CAPACITY})
        tile_uniforms = {"mre_size": (w, h), "mre_big_capacity": BIG_CAPACITY, "mre_vis_pass": vis_pass}
        ctx.compute("visbuffer_tiles.glsl", Indirect(b["state"], 4 * STATE_TILES_ARGS), defines=defines,
                    buffers={0: b["vis"], 1: b["state"], 2: b["big"], 3: b["prefix"]}, uniforms=tile_uniforms)
    return VisibilityBuffer(size, b["vis"], b["state"], b["big"], b["prefix"], b["overflow"], draws, shared)


def _shared(ctx: "EvalContext", draws: list[Draw]) -> dict[str, Any]:
    """The draws' meshes (vertices, indices) and instances back to back in shared buffers, and the
    table of their rows (TABLE_*): what one setup dispatch for every object reads. The meshes'
    buffers are copied once for a set of meshes, the instances (which move with the view's
    origin) every frame, each on the GPU."""
    meshes = list({d.obj.mesh.serial: d.obj.mesh for d in draws}.values())
    key = tuple(m.serial for m in meshes)  # serials are never reused (GL names are, once freed)
    vertices = ctx.cached(("visbuffer-vertices", key), lambda: ctx.concat_buffers([m.vbo for m in meshes]))
    indices = ctx.cached(("visbuffer-indices", key), lambda: ctx.concat_buffers([m.ibo for m in meshes]))
    first_vertex, first_index, vertex, index = {}, {}, 0, 0
    for m in meshes:  # by the buffers' sizes, as they were copied
        first_vertex[m.serial], first_index[m.serial] = vertex, index
        vertex += m.vbo.size // (4 * VERTEX_FLOATS)
        index += m.ibo.size // 4
    total = sum(d.instances.size for d in draws)
    instances = ctx.cached(("visbuffer-instances", total), lambda: ctx.storage_buffer(total))
    table = np.zeros((len(draws), TABLE_WORDS), np.uint32)
    offset = 0
    for row, d in zip(table, draws):
        ctx.copy_buffer(instances, d.instances, d.instances.size, 0, offset)
        row[:7] = (d.base, d.triangles, d.obj.count, CULL[d.cull], first_vertex[d.obj.mesh.serial],
                   first_index[d.obj.mesh.serial], offset // (4 * INSTANCE_FLOATS))
        offset += d.instances.size
    rows = ctx.cached(("visbuffer-table", len(draws)), lambda: ctx.storage_buffer(table.nbytes))
    rows.write(table.tobytes())
    return {"vertices": vertices, "indices": indices, "instances": instances, "table": rows}


@dataclass(frozen=True)
class Material:
    """How the resolve shades one object: its material's resolve program file, defines,
    uniforms and sampled textures (names the program does not declare are dropped)."""

    shader: str
    defines: Mapping[str, Any]
    uniforms: Mapping[str, Any]
    inputs: Mapping[str, Any]


# the uniforms of front.glsl the resolve reads per object from the material table (MRE_MATERIAL_FLOATS)
MATERIAL_UNIFORMS = ("cAmb", "cSpc", "lPower", "GI", "doubleSided", "alphaCutoff", "cPbr", "cEmi", "normalScale", "tTex")
MATERIAL_FLOATS = 32


def material_row(uniforms: Mapping[str, Any]) -> np.ndarray:
    """An object's material uniforms as its row of the resolve's material table."""
    row = np.zeros(MATERIAL_FLOATS, np.float32)
    get = lambda name, size: np.resize(np.asarray(uniforms.get(name, 0.0), np.float32).ravel(), size)  # noqa: E731
    row[0:4], row[4:8] = get("cAmb", 4), get("cSpc", 4)
    row[8:12] = (float(uniforms.get("lPower", 0.0)), float(uniforms.get("GI", 0.0)),
                 float(uniforms.get("doubleSided", 0)), float(uniforms.get("alphaCutoff", -1.0)))
    row[12:16] = get("cPbr", 4)
    row[16:19], row[19] = get("cEmi", 3), float(uniforms.get("normalScale", 1.0))
    tex = np.asarray(uniforms.get("tTex", np.eye(3)), np.float32).reshape(3, 3)
    for c in range(3):  # columns, each padded to a vec4
        row[20 + 4 * c:23 + 4 * c] = tex[:, c]
    return row


def _frozen(value: Any) -> Hashable:
    """A uniform's or texture's value as a key part: equal values, equal keys."""
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, (int, float, str, bool)) or value is None:
        return value
    if isinstance(value, Sample):
        return ("sample", id(value.texture), _frozen(value.filter), _frozen(value.wrap))
    return id(value)  # a texture: the same object


def resolve_groups(materials: list[Material]) -> list[int]:
    """For each object, the first object of its resolve group: the objects whose material program,
    textures and uniforms (but those of the material table) are the same, in one dispatch."""
    first: dict[Hashable, int] = {}
    leaders = []
    for index, m in enumerate(materials):
        key = (m.shader, _frozen(tuple(sorted(m.defines.items()))),
               tuple(sorted((k, _frozen(v)) for k, v in m.uniforms.items() if k not in MATERIAL_UNIFORMS)),
               tuple(sorted((k, _frozen(v)) for k, v in m.inputs.items())))
        leaders.append(first.setdefault(key, index))
    return leaders


def resolve(ctx: "EvalContext", vis: VisibilityBuffer, images: Mapping[int, "Texture"],
            material_for: Callable[["SceneObject"], Material]) -> None:
    """Run every object's material over the pixels where it is visible, writing ``images``
    ({binding: texture}: the MRE_LOC_* bindings of front.glsl): one dispatch per resolve group
    (:func:`resolve_groups`), each object's own material uniforms from a table."""
    draws = [d for d in vis.draws if d.ids]
    if not draws:
        return
    w, h = vis.size
    tiles = math.ceil(w / RESOLVE_TILE) * math.ceil(h / RESOLVE_TILE)
    n = len(draws)
    materials = [material_for(d.obj) for d in draws]
    leaders = resolve_groups(materials)
    groups = sorted(set(leaders))
    table = np.zeros((n + 1, OBJECT_WORDS), np.uint32)
    table[:n, 0] = [d.base for d in draws]
    table[n, 0] = draws[-1].base + draws[-1].ids
    table[:n, 7] = leaders
    objects = ctx.cached(("visbuffer-objects", n), lambda: ctx.storage_buffer(table.nbytes))
    objects.write(table.tobytes())
    rows = np.stack([material_row(m.uniforms) for m in materials])
    material_table = ctx.cached(("visbuffer-materials", n), lambda: ctx.storage_buffer(rows.nbytes))
    material_table.write(rows.tobytes())
    capacity = tiles * min(RESOLVE_TILE * RESOLVE_TILE, len(groups))
    object_tiles = ctx.cached(("visbuffer-object-tiles", capacity), lambda: ctx.storage_buffer(4 * capacity))
    grid = (math.ceil(w / RESOLVE_TILE), math.ceil(h / RESOLVE_TILE))
    classify = {0: vis.vis, 7: objects, 8: object_tiles}
    for fill in (0, 1):
        ctx.compute("visbuffer_classify.glsl", grid, buffers=classify,
                    uniforms={"mre_size": (w, h), "mre_object_count": n, "mre_fill": fill})
        if fill == 0:
            ctx.compute("visbuffer_objects.glsl", (1,), buffers={7: objects}, uniforms={"mre_object_count": n})
    bound = {binding: (texture, "write") for binding, texture in images.items()}
    shared = vis.shared
    for k, leader in enumerate(groups):
        material = materials[leader]
        program = ctx.compute_program(material.shader, material.defines)
        uniforms = {k: v for k, v in material.uniforms.items() if k in program.declared}
        uniforms.update(mre_size=(w, h), mre_object=leader, mre_object_count=n)
        inputs = {k: v for k, v in material.inputs.items() if k in program.declared}
        # each pixel is written by the one object visible there: the groups' resolves may overlap
        ctx.compute(material.shader, Indirect(objects, 4 * (OBJECT_WORDS * leader + 4)), defines=material.defines,
                    barrier=k == len(groups) - 1,
                    buffers={0: vis.vis, 4: shared["vertices"], 5: shared["indices"], 6: shared["instances"],
                             7: objects, 8: object_tiles, 10: shared["table"], 11: material_table},
                    images=bound, inputs=inputs, uniforms=uniforms)


def read_visibility(vis: VisibilityBuffer) -> tuple[np.ndarray, np.ndarray]:
    """(ids, depths) as (h, w) arrays, top row first (tests and tools; reads back)."""
    w, h = vis.size
    words = np.frombuffer(vis.vis.read(size=8 * w * h), np.uint32).reshape(h, w, 2)[::-1]
    return words[..., 0].copy(), words[..., 1].view(np.float32).copy()
