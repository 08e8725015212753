"""Record the GL work of one frame of a session, then replay it with plain moderngl calls.

The replay is the no-framework floor of a patch: the same compiled programs, the same
textures and targets, the same uniforms (snapshot as bytes), the same order of passes and
draws — but no scheduler, no node code, no pool, no program-cache lookups, no uniform
dictionaries: what a hand-written moderngl script of the whole pipeline would issue. It
serves two benchmarks: the framework's overhead (engine frame against replayed frame) and
each pass's distance from the bandwidth floor (one node's operations replayed many times).

    recording = record(session)           # renders one frame with every node dirty
    recording.replay()                    # the whole frame again, plain moderngl
    recording.replay(node="front")        # only one node's operations
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import moderngl
import numpy as np

from mre_graph.gl.gpu import Indirect
from mre_graph.gl.passes import LOCAL_SIZE
from mre_graph.gl.sample import Sample
from mre_graph.gl.targets import RenderTarget
from mre_graph.gl.textures import Texture


@dataclass
class Op:
    """One GL operation of the frame: what runs, for which node, touching how many bytes."""

    node: str
    kind: str  # pass | draw | clear | read | write | copy
    run: Callable[[], None]
    bytes_read: int = 0
    bytes_written: int = 0
    label: str = ""


@dataclass
class Recording:
    ctx: moderngl.Context
    ops: list[Op] = field(default_factory=list)
    keep: list = field(default_factory=list)  # framebuffers and buffers the replay owns
    textures: list = field(default_factory=list)  # what the pool freed during the frame, kept for the replay

    def nodes(self) -> list[str]:
        return list(dict.fromkeys(op.node for op in self.ops))

    def replay(self, node: str | None = None) -> None:
        for op in self.ops:
            if node is None or op.node == node:
                op.run()

    def bytes(self, node: str) -> tuple[int, int]:
        ops = [op for op in self.ops if op.node == node]
        return sum(o.bytes_read for o in ops), sum(o.bytes_written for o in ops)

    def release(self) -> None:
        for obj in self.keep:
            obj.release()
        self.keep.clear()
        for tex in self.textures:
            if tex._fbo is not None:
                tex._fbo.release()
            tex.gl.release()
        self.textures.clear()


def _snapshot(program) -> list[tuple[object, bytes]]:
    """Every active uniform's current value, as raw bytes to write back."""
    members = []
    for name in program:
        member = program[name]
        if isinstance(member, moderngl.Uniform):
            members.append((member, member.read()))
    return members


def _bindings(program, textures) -> list[tuple[object, object, int]]:
    out = []
    for unit, value in enumerate(textures.values()):
        sample = value if isinstance(value, Sample) else Sample(value)
        out.append((sample.texture.gl, (sample.filter, sample.wrap), unit))
    return out


def _texture_bytes(value) -> int:
    tex = value.texture if isinstance(value, Sample) else value
    if isinstance(tex, Texture):
        return tex.nbytes
    w, h = tex.size
    return w * h * 8 * (6 if isinstance(tex.gl, moderngl.TextureCube) else 1)


@contextmanager
def _recording(gpu, rec: Recording, current: list[str]):
    """Wrap the GPU's operations so that each is performed and recorded as a plain replay."""
    ctx = gpu.ctx
    samplers = gpu.sampler
    framebuffers: dict[tuple, moderngl.Framebuffer] = {}

    def own_fbo(target: RenderTarget) -> moderngl.Framebuffer:
        """A framebuffer of the replay's own over the target's attachments (the engine releases its
        render targets when the node has run)."""
        key = tuple(t.gl.glo for t in target.colors) + ((target.depth.gl.glo,) if target.depth else ())
        if key not in framebuffers:
            framebuffers[key] = ctx.framebuffer(color_attachments=[t.gl for t in target.colors],
                                                depth_attachment=target.depth.gl if target.depth else None)
            rec.keep.append(framebuffers[key])
        return framebuffers[key]
    originals = (gpu.run_pass, gpu.draw, RenderTarget.clear, Texture.read, Texture.write, gpu.cube_texture_from,
                 gpu.draw_indirect, gpu.compute)

    def draw_state(program, textures, target, cull, depth_test):
        """What a draw's replay sets before it renders (its own framebuffer, textures, uniforms, state)."""
        state = _snapshot(program.gl)
        bound = [(tex, samplers(*filt), unit) for tex, filt, unit in _bindings(program, textures)]
        fbo = own_fbo(target)

        def apply():
            fbo.use()
            for tex, sampler, unit in bound:
                tex.use(location=unit)
                sampler.use(location=unit)
            for member, data in state:
                member.write(data)
            ctx.enable(moderngl.DEPTH_TEST) if depth_test else ctx.disable(moderngl.DEPTH_TEST)
            if cull == "none":
                ctx.disable(moderngl.CULL_FACE)
            else:
                ctx.enable(moderngl.CULL_FACE)
                ctx.cull_face = cull
        return apply

    def draw_indirect(target, program, vao, uniforms, textures, commands, first, count, cull="back",
                      depth_test=True, clip_planes=0):
        originals[6](target, program, vao, uniforms, textures, commands, first, count, cull, depth_test, clip_planes)
        if count <= 0:
            return
        apply = draw_state(program, textures, target, cull, depth_test)
        own = ctx.buffer(commands.read())  # the commands as this draw read them (later passes rewrite them)
        rec.keep.append(own)

        def replay():
            apply()
            for k in range(clip_planes):
                ctx.enable_direct(0x3000 + k)  # GL_CLIP_DISTANCE0 + k
            vao.render_indirect(own, moderngl.TRIANGLES, count=count, first=first)
            for k in range(clip_planes):
                ctx.disable_direct(0x3000 + k)
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        targets = target.colors + ([target.depth] if target.depth is not None else [])
        rec.ops.append(Op(current[0], "draw", replay, 0, sum(t.nbytes for t in targets), "indirect draws"))

    def compute(program, groups, buffers, images, textures, uniforms, shader="", barrier=True):
        originals[7](program, groups, buffers, images, textures, uniforms, shader, barrier)
        prog = program.gl
        state = _snapshot(prog)
        bound = [(tex, samplers(*filt), unit) for tex, filt, unit in _bindings(program, textures)]
        storage = [(binding, *(value if isinstance(value, tuple) else (value, 0, -1)))
                   for binding, value in buffers.items()]
        access = {"read": (True, False), "write": (False, True), "read_write": (True, True)}
        bound_images = [(binding, texture.gl, *access[mode]) for binding, (texture, mode) in images.items()]
        indirect = isinstance(groups, Indirect)
        counts = None if indirect else (tuple(int(g) for g in groups) + (1, 1))[:3]

        def replay():
            for binding, buffer, offset, size in storage:
                buffer.bind_to_storage_buffer(binding, offset=offset, size=size)
            for binding, gl, read, write in bound_images:
                gl.bind_to_image(binding, read=read, write=write)
            for tex, sampler, unit in bound:
                tex.use(location=unit)
                sampler.use(location=unit)
            for member, data in state:
                member.write(data)
            if indirect:
                prog.run_indirect(groups.buffer, groups.offset)
            elif 0 not in counts:
                prog.run(*counts)
            if barrier:
                ctx.memory_barrier()
        rec.ops.append(Op(current[0], "pass", replay, sum(_texture_bytes(v) for v in textures.values()),
                          sum(t.nbytes for t, _ in images.values()), str(shader)))

    def run_pass(program, targets, textures, uniforms, mode, shader=""):
        originals[0](program, targets, textures, uniforms, mode, shader)
        prog = program.gl
        state = _snapshot(prog)
        bound = [(tex, samplers(*filt), unit) for tex, filt, unit in _bindings(program, textures)]
        size = targets[0].size
        if mode == "compute":
            images = [t.gl for t in targets]
            groups = (math.ceil(size[0] / LOCAL_SIZE[0]), math.ceil(size[1] / LOCAL_SIZE[1]))

            def replay():
                for tex, sampler, unit in bound:
                    tex.use(location=unit)
                    sampler.use(location=unit)
                for member, data in state:
                    member.write(data)
                for i, image in enumerate(images):
                    image.bind_to_image(i, read=False, write=True)
                prog.run(*groups)
                ctx.memory_barrier()
        else:
            fbo = targets[0].framebuffer() if len(targets) == 1 else \
                ctx.framebuffer(color_attachments=[t.gl for t in targets])
            if len(targets) > 1:
                rec.keep.append(fbo)
            vao = gpu._fullscreen_vao(prog)

            def replay():
                for tex, sampler, unit in bound:
                    tex.use(location=unit)
                    sampler.use(location=unit)
                for member, data in state:
                    member.write(data)
                fbo.use()
                vao.render(moderngl.TRIANGLES, vertices=3)
        rec.ops.append(Op(current[0], "pass", replay, sum(_texture_bytes(v) for v in textures.values()),
                          sum(t.nbytes for t in targets), str(shader)))

    def draw(target, program, vao, uniforms, textures, instances=1, cull="back", depth_test=True):
        originals[1](target, program, vao, uniforms, textures, instances, cull, depth_test)
        apply = draw_state(program, textures, target, cull, depth_test)

        def replay():
            apply()
            vao.render(moderngl.TRIANGLES, instances=instances)
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        targets = target.colors + ([target.depth] if target.depth is not None else [])
        rec.ops.append(Op(current[0], "draw", replay, 0, sum(t.nbytes for t in targets), "draw"))

    def clear(self, color=(0.0, 0.0, 0.0, 0.0), depth=1.0, only=None):
        originals[2](self, color, depth, only)
        fbo = only.framebuffer() if only is not None else own_fbo(self)
        values = tuple(color)
        rec.ops.append(Op(current[0], "clear", (lambda: fbo.clear(*values)) if only is not None
                          else (lambda: fbo.clear(*values, depth=depth)), 0, 0, "clear"))

    def read(self):
        pixels = originals[3](self)
        gl = self.gl
        rec.ops.append(Op(current[0], "read", lambda: gl.read(alignment=1), self.nbytes, 0, "read-back"))
        return pixels

    def write(self, pixels):
        originals[4](self, pixels)
        gl, data = self.gl, gl_bytes(self, pixels)
        rec.ops.append(Op(current[0], "write", lambda: gl.write(data, alignment=1), 0, len(data), "upload"))

    def cube_texture_from(atlas, mipmaps=True):
        cube = originals[5](atlas, mipmaps)
        n = atlas.size[0]
        face_bytes = n * n * atlas.format.bytes_per_pixel
        whole, face = ctx.buffer(reserve=6 * face_bytes), ctx.buffer(reserve=face_bytes)
        rec.keep += [whole, face]

        def replay():
            atlas.gl.read_into(whole, alignment=1)
            for f in range(6):
                ctx.copy_buffer(face, whole, size=face_bytes, read_offset=f * face_bytes)
                cube.gl.write(f, face, alignment=1)
            if mipmaps:
                cube.gl.build_mipmaps()
        rec.ops.append(Op(current[0], "copy", replay, atlas.nbytes, atlas.nbytes, "cube copy"))
        return cube

    gpu.run_pass, gpu.draw = run_pass, draw
    gpu.cube_texture_from = cube_texture_from
    gpu.draw_indirect, gpu.compute = draw_indirect, compute
    RenderTarget.clear, Texture.read, Texture.write = clear, read, write
    try:
        yield
    finally:
        del gpu.run_pass, gpu.draw, gpu.cube_texture_from, gpu.draw_indirect, gpu.compute
        RenderTarget.clear, Texture.read, Texture.write = originals[2], originals[3], originals[4]


def gl_bytes(tex: Texture, pixels: np.ndarray) -> bytes:
    """The bytes Texture.write uploads for ``pixels``."""
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if tex.format.dtype == "f1":
        data = np.clip(np.rint(pixels * 255.0), 0, 255).astype(np.uint8)
    else:
        data = pixels.astype({"f2": np.float16, "f4": np.float32}[tex.format.dtype])
    return np.ascontiguousarray(data[::-1]).tobytes()


def record(session, outputs=None, frame: int = 0) -> Recording:
    """Render one frame with every node dirty, recording each GL operation as a plain replay."""
    scheduler = session.scheduler
    rec = Recording(session.gpu.ctx)
    current = ["?"]
    evaluate = scheduler._evaluate

    def tracked(st, ctx, args):
        current[0] = st.g.id
        return evaluate(st, ctx, args)
    scheduler._evaluate = tracked
    scheduler.pool.hold = rec.textures  # scratch the pool frees during the frame stays alive for the replay
    try:
        session.invalidate()
        with _recording(session.gpu, rec, current):
            scheduler.evaluate(tuple(outputs or session.outputs[:1]), frame)  # no read-back of the outputs
            scheduler.finish_frame()
    finally:
        del scheduler._evaluate
        scheduler.pool.hold = None
    return rec
