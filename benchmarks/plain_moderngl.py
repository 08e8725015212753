"""The engine's pass shaders run by a few lines of plain moderngl: the floor the nodes are held to.

A pass file (``vec4 mre_pixel(ivec2)`` or the several-output form) gets its includes
inlined and a ``main`` written here, as a fragment shader over a full-screen triangle or
as a compute shader; textures, samplers and uniforms are bound by hand. No pool, no
scheduler, no program cache lookups: what is left is the GPU's (or llvmpipe's) work.
"""
from __future__ import annotations

import re
from pathlib import Path

import moderngl
import numpy as np

SHADERS = Path(__file__).resolve().parents[1] / "shaders"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.M)


def inline(name: str) -> str:
    """The pass file with its #includes replaced by their text (each file once)."""
    seen: set[str] = set()

    def load(file: str) -> str:
        if file in seen:
            return ""
        seen.add(file)
        return _INCLUDE.sub(lambda m: load(m.group(1)), (SHADERS / file).read_text())
    return load(name)


class PlainPass:
    """One pass program: ``run(outputs, inputs, uniforms)`` with moderngl objects."""

    def __init__(self, ctx: moderngl.Context, shader: str, outputs: int, mode: str = "fragment",
                 defines: dict | None = None, image_formats: list[str] | None = None):
        self.ctx, self.mode, self.n = ctx, mode, outputs
        head = "".join(f"#define {k} {v}\n" for k, v in (defines or {}).items())
        head += "uniform ivec2 mre_size;\nvec2 mre_uv(ivec2 p) { return (vec2(p) + 0.5) / vec2(mre_size); }\n"
        body = inline(shader)
        call = "o0 = mre_pixel(p);" if outputs == 1 else f"mre_pixel(p, {', '.join(f'o{i}' for i in range(outputs))});"
        if mode == "compute":
            images = "".join(f"layout({f}, binding = {i}) uniform writeonly image2D img{i};\n"
                             for i, f in enumerate(image_formats))
            locals_ = "".join(f"vec4 o{i}; " for i in range(outputs))
            stores = "".join(f"imageStore(img{i}, p, o{i}); " for i in range(outputs))
            self.program = ctx.compute_shader(
                f"#version 430\n{head}{body}\nlayout(local_size_x = 8, local_size_y = 8) in;\n{images}"
                f"void main() {{ ivec2 p = ivec2(gl_GlobalInvocationID.xy); "
                f"if (p.x >= mre_size.x || p.y >= mre_size.y) return; {locals_}{call} {stores}}}\n")
        else:
            outs = "".join(f"layout(location = {i}) out vec4 o{i};\n" for i in range(outputs))
            self.program = ctx.program(
                vertex_shader="#version 330\nvoid main() { vec2 p = vec2(float((gl_VertexID << 1) & 2), "
                              "float(gl_VertexID & 2)); gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }\n",
                fragment_shader=f"#version 330\n{head}{body}\n{outs}"
                                f"void main() {{ ivec2 p = ivec2(gl_FragCoord.xy); {call} }}\n")
            self.vao = ctx.vertex_array(self.program, [])
        self.fbo: moderngl.Framebuffer | None = None

    def run(self, outputs: list[moderngl.Texture], inputs: dict[str, moderngl.Texture], uniforms: dict) -> None:
        for unit, (name, tex) in enumerate(inputs.items()):
            tex.use(location=unit)
            if name in self.program:
                self.program[name].value = unit
        for name, value in dict(uniforms, mre_size=outputs[0].size).items():
            if name not in self.program:
                continue
            if isinstance(value, np.ndarray):
                self.program[name].write(np.ascontiguousarray(value.T, dtype="f4").tobytes())
            else:
                self.program[name].value = value
        w, h = outputs[0].size
        if self.mode == "compute":
            for i, tex in enumerate(outputs):
                tex.bind_to_image(i, read=False, write=True)
            self.program.run((w + 7) // 8, (h + 7) // 8)
            self.ctx.memory_barrier()
        else:
            if self.fbo is None:
                self.fbo = self.ctx.framebuffer(color_attachments=outputs)
            self.fbo.use()
            self.vao.render(moderngl.TRIANGLES, vertices=3)


def texture(ctx: moderngl.Context, size, components: int, dtype: str = "f2", filter: str = "nearest",
            data: np.ndarray | None = None) -> moderngl.Texture:
    """A texture with its own filtering (nearest or linear, clamped), optionally filled (top row first)."""
    raw = None if data is None else np.ascontiguousarray(data[::-1], dtype={"f2": "f2", "f4": "f4"}[dtype]).tobytes()
    tex = ctx.texture(tuple(size), components, raw, dtype=dtype)
    f = moderngl.LINEAR if filter == "linear" else moderngl.NEAREST
    tex.filter = (f, f)
    tex.repeat_x = tex.repeat_y = False
    return tex


def timer(ctx: moderngl.Context, gpu_queries: bool):
    """(fn -> ms) timing one call: a timer query on GPUs, wall clock after finish on llvmpipe."""
    import time
    query = ctx.query(time=True) if gpu_queries else None

    def time_it(fn) -> float:
        ctx.finish()
        if query is not None:
            with query:
                fn()
            ctx.finish()
            return query.elapsed / 1e6
        t0 = time.perf_counter()
        fn()
        ctx.finish()
        return (time.perf_counter() - t0) * 1e3
    return time_it
