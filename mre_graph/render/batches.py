"""Batched drawing: a scene in one indirect multi-draw per program, face culling and texture.

A :class:`Plan`, made once per scene value and drawing node, groups the objects by what has to
change between draw calls: the program, the face culling and the material's textures. The meshes of
a group share one vertex and one index buffer (copied together on the GPU; a group of one mesh
draws from that mesh's own buffers) and each mesh is one instanced command of the group's
multi-draw, its instances those of every object of the group that uses it (a thousand objects
that share eight meshes are eight commands: a GPU's front end pays per command). Within a group
the objects are thus drawn mesh by mesh, not in scene order, which only fragments at exactly
equal depth could tell.

Each pass then culls the instances against its view (NumPy over bounding spheres), writes the
visible ones' rows (transform relative to the pass's origin, normal matrix, material: see
``shaders/front.glsl``, ``MRE_BATCHED``) in group order into one instance buffer, and points
each command's base instance at its object's rows (:class:`InstanceStream`). No Python runs per
object or instance, and nothing is written when neither the scene, the origin nor the visible
set changed.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Hashable, Mapping

import numpy as np

from ..errors import ShaderError
from .scene import INSTANCE_FLOATS, MATERIAL_FLOATS

if TYPE_CHECKING:
    from ..context import EvalContext
    from ..gl.gpu import Program
    from ..gl.targets import RenderTarget
    from .scene import InstanceArrays, Scene, SceneObject

VERTEX_LAYOUT = ("3f 3f 2f", "PosO", "NormO", "TexCdO")
VERTEX_BYTES = 8 * 4
ROW_FLOATS = INSTANCE_FLOATS + MATERIAL_FLOATS
ROW_LAYOUT = ("4f 4f 4f 4f 3f 3f 3f 4f 4f 4f 4f 4f 4f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2",
              "mre_iAmb", "mre_iSpc", "mre_iParams", "mre_iTex0", "mre_iTex1", "mre_iEmi")
COMMAND_WORDS = 5  # index count, instance count, first index, base vertex, base instance

ProgramFor = Callable[[Hashable, bool], "Program"]  # (shader key, batched) -> program
_plans = itertools.count(1)


@dataclass(eq=False)
class Group:
    """Objects drawn by one multi-draw: commands ``start`` to ``stop`` of the plan."""

    shader: Hashable  # the key ``program_for`` compiles
    cull: str
    sample: "SceneObject"  # its material's textures stand for the group's
    vbo: Any
    ibo: Any
    start: int
    stop: int


@dataclass(eq=False)
class Plan:
    """How one scene value is drawn in batches; ``loose`` objects (whose program does not compile
    batched) are drawn one by one."""

    groups: list[Group]
    commands: np.ndarray  # (commands, 5) uint32, every instance drawn (from its place in ``order``)
    order: np.ndarray  # instance indices (into the scene's arrays) in command order
    command_of: np.ndarray  # the command of each entry of ``order``
    loose: list["SceneObject"]
    serial: int = field(default_factory=lambda: next(_plans))


def make_plan(ctx: "EvalContext", scene: "Scene", program_for: ProgramFor,
              shader_of: Callable[["SceneObject"], Hashable], textured: bool, cull: str | None,
              batchable: Callable[["SceneObject"], bool] | None = None) -> Plan:
    """Group a scene's objects (in their order of first appearance) and lay out their geometry;
    the objects ``batchable`` refuses are left loose."""
    members: dict[tuple, list[int]] = {}
    refused: list["SceneObject"] = []
    for index, obj in enumerate(scene.objects):
        if batchable is not None and not batchable(obj):
            refused.append(obj)
            continue
        m = obj.material
        textures = (id(m.texture), *(id(t) for t in m.maps.values()), *sorted(m.samplers.items()),
                    *sorted(m.map_uvs.items())) if textured else None
        members.setdefault((shader_of(obj), cull or m.cull, textures), []).append(index)
    arrays = scene.arrays
    groups, commands, order, command_of, loose = [], [], [], [], refused
    drawn = 0  # instances laid out so far
    for (shader, face_cull, _), indices in members.items():
        objects = [scene.objects[i] for i in indices]
        try:
            program_for(shader, True)
        except ShaderError:  # drawn object by object (where the error, if any, is reported)
            loose += objects
            continue
        meshes = {obj.mesh.serial: obj.mesh for obj in objects}
        if len(meshes) == 1:
            mesh = next(iter(meshes.values()))
            vbo, ibo, places = mesh.vbo, mesh.ibo, {mesh.serial: (0, 0)}
        else:
            vbo = ctx.concat_buffers([m.vbo for m in meshes.values()])
            ibo = ctx.concat_buffers([m.ibo for m in meshes.values()])
            vertices = np.cumsum([0] + [m.vertices for m in meshes.values()])
            indices_at = np.cumsum([0] + [m.indices for m in meshes.values()])
            places = {s: (int(indices_at[k]), int(vertices[k])) for k, s in enumerate(meshes)}
        start = len(commands)
        sharing: dict[int, list[int]] = {}  # mesh -> its objects, in scene order
        for i, obj in zip(indices, objects):
            sharing.setdefault(obj.mesh.serial, []).append(i)
        for serial, users in sharing.items():  # one instanced command per mesh: its objects' instances
            first_index, base_vertex = places[serial]
            count = sum(scene.objects[i].count for i in users)
            command_of.append(np.full(count, len(commands)))
            order += [np.arange(arrays.first[i], arrays.first[i] + scene.objects[i].count) for i in users]
            commands.append((meshes[serial].indices, count, first_index, base_vertex, drawn))
            drawn += count
        groups.append(Group(shader, face_cull, objects[0], vbo, ibo, start, len(commands)))
    flat = (lambda parts: np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64))
    return Plan(groups, np.array(commands, np.uint32).reshape(-1, COMMAND_WORDS), flat(order), flat(command_of),
                loose)


def visible_instances(arrays: "InstanceArrays", clip: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Whether each instance's bounding sphere reaches into the frustum of ``clip`` (a world
    minus ``origin`` -> clip matrix, float64): a sphere is dropped only when it lies wholly outside
    one of the six planes, so nothing visible is ever dropped."""
    clip = np.asarray(clip, np.float64)
    planes = np.empty((6, 4))
    planes[0::2], planes[1::2] = clip[3] + clip[:3], clip[3] - clip[:3]
    planes /= np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    distance = planes[:, :3] @ (arrays.centres_by_axis - np.asarray(origin, np.float64)[:, None])
    distance += planes[:, 3:]
    distance += arrays.reach  # each plane's row by itself: six passes over contiguous rows
    keep = distance[0] >= 0
    for row in distance[1:]:
        keep &= row >= 0
    return keep


class InstanceStream:
    """The instance rows and commands one pass of a node wrote last, and the GPU buffers holding them.

    A plan's rows (transform, normal matrix, material; float32) are laid out once, in command order,
    on the CPU. A pass gathers the visible ones (only when the visible set changes), writes their
    translations relative to its origin into them (float64 subtracted, then rounded once, as the
    per-object path does) and uploads them whole, compacted, each command's base instance pointing
    at its object's first visible row. A camera move costs one subtraction and one upload."""

    def __init__(self, ctx: "EvalContext", rows: int, commands: int) -> None:
        self.rows = ctx.storage_buffer(max(rows, 1) * ROW_FLOATS * 4)
        self.commands = ctx.storage_buffer(max(commands, 1) * COMMAND_WORDS * 4)
        self.planned: int | None = None
        self.written: tuple | None = None
        self.kept: bytes | None = b"-"

    def update(self, arrays: "InstanceArrays", plan: Plan, origin: np.ndarray, chosen: np.ndarray | None) -> None:
        """Write the rows and commands of the chosen instances (None: all) unless they are written."""
        if self.planned != plan.serial:
            # tW3's translation (columns 12..14) is written again relative to each pass's origin
            self.table, self.translations = arrays.rows((0.0, 0.0, 0.0))[plan.order], arrays.model[plan.order, :3, 3]
            self.planned, self.written, self.kept = plan.serial, None, b"-"  # b"-": no visible set gathered
        key = None if chosen is None else np.packbits(chosen).tobytes()
        stamp = (plan.serial, origin.tobytes(), key)
        if stamp == self.written:
            return
        commands = plan.commands.copy()
        if key != self.kept:
            visible = None if chosen is None else chosen[plan.order]
            self.gathered = self.table if visible is None else self.table[visible]
            self.gathered_t = self.translations if visible is None else self.translations[visible]
            counts = commands[:, 1].astype(np.int64) if visible is None else \
                np.bincount(plan.command_of[visible], minlength=len(commands))
            self.counts, self.kept = counts, key
        commands[:, 1] = self.counts
        commands[:, 4] = np.cumsum(self.counts) - self.counts
        if len(self.gathered):
            self.gathered[:, 12:15] = self.gathered_t - origin
            self.rows.write(self.gathered)  # no copy: the array's own memory
        if len(commands):
            self.commands.write(commands.tobytes())
        self.written = stamp


def _bucket(n: int) -> int:
    """Capacities grow in powers of two, so a scene that grows a little reuses its buffers."""
    return 1 << max(0, int(n) - 1).bit_length()


def draw_batched(ctx: "EvalContext", target: "RenderTarget", scene: "Scene", plan: Plan, program_for: ProgramFor,
                 uniforms: Mapping[str, Any], textures_for: Callable[["SceneObject"], Mapping[str, Any]] | None,
                 origin: np.ndarray, clip: np.ndarray | None, slot: Hashable, clip_planes: int = 0) -> None:
    """Draw a plan's groups: cull, write what changed, one multi-draw per group."""
    arrays = scene.arrays
    chosen = visible_instances(arrays, clip, origin) if clip is not None and len(arrays) else None
    stream = ctx.cached(("batch-stream", slot, _bucket(len(arrays)), _bucket(len(plan.commands))),
                        lambda: InstanceStream(ctx, _bucket(len(arrays)), _bucket(len(plan.commands))))
    stream.update(arrays, plan, origin, chosen)
    if chosen is not None:
        ctx.note("culled", int(len(arrays) - chosen.sum()))
    ctx.note("commands", len(plan.commands))
    for group in plan.groups:
        program = program_for(group.shader, True)
        vao = ctx.cached(("batch-vao", program.serial, plan.serial, group.start, stream.rows.glo),
                         lambda: ctx.vertex_array(program, [(group.vbo, *VERTEX_LAYOUT), (stream.rows, *ROW_LAYOUT)],
                                                  group.ibo))
        textures = textures_for(group.sample) if textures_for else None
        # the maps' coordinates are the group's (its key holds them); set for every group, as a
        # program keeps the last group's values
        own = {**uniforms, **group.sample.material.map_uniforms} if textures_for else uniforms
        ctx.draw_indirect(target, program, vao, own, textures, stream.commands, group.start,
                          group.stop - group.start, group.cull, clip_planes)
