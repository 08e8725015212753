"""ToneMap (exposure + curve + colour correction + vignette, one pass) against plain moderngl and the bandwidth floor.

    python benchmarks/bench_tonemap.py [--sizes 1920x1080] [--repeats 15]

For each variant the ToneMap node is timed as the scheduler times every node (timer
queries on GPUs, wall clock after glFinish on llvmpipe), on an RGBA16F HDR input. The
same run replays the node's pass in a plain moderngl runner: the GLSL the node's pass
compiled to (recorded from its run_pass call), its uniforms and textures, one program,
one draw (fragment) or dispatch (compute), no engine in between. The bandwidth floor is
a plain moderngl copy pass (texelFetch -> RGBA16F, 16 bytes a pixel moved) measured the
same way, and, on GPUs whose memory bandwidth is listed, bytes / peak bandwidth. The
three are timed in turn, round after round (a shared machine's load falls on all alike).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import moderngl
import numpy as np

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, measure_gpu, write_report
from mre_graph.context import EvalContext
from mre_graph.gl.passes import FULLSCREEN_VS, LOCAL_SIZE, compute_source, fragment_source
from mre_graph.gl.sample import Sample
from mre_graph.session import Session

HERE = Path(__file__).resolve().parent
PEAK_BANDWIDTH = {"h100 80gb hbm3": 3.35e12, "h100 pcie": 2.0e12, "h200": 4.8e12}  # bytes/s, vendor figures
BYTES_PER_PIXEL = 16  # read RGBA16F, write RGBA16F

GRADE = ("hue_shift: 12, saturation: 1.2, value: 1.05, contrast: 1.1, levels_gamma: [1.1, 1.0, 0.95], "
         "levels_out_black: [0.02, 0.02, 0.03], vignette_amount: 0.5, vignette_radius: 0.5")
VARIANTS = {
    "hable, curve only": "curve: hable",
    "hable + colour correction + vignette": f"curve: hable, {GRADE}",
    "reinhard + colour correction + vignette": f"curve: reinhard, {GRADE}",
    "aces + colour correction + vignette": f"curve: aces, {GRADE}",
    "neutral + colour correction + vignette": f"curve: neutral, {GRADE}",
    "hable + cc + vignette, luminance texture": f"curve: hable, {GRADE}",
}
LUMINANCE_VARIANT = "hable + cc + vignette, luminance texture"

PATCH = """
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  hdr: {{type: Pattern, kind: noise, color_a: [0, 0, 0, 1], color_b: [8, 6, 4, 1], format: rgba16f}}
  lum: {{type: Pattern, kind: solid, color_a: [0.4, 0, 0, 1], width: 1, height: 1, format: rgba32f}}
  tone: {{type: ToneMap, luminance: 0.4, {pins}}}
links: [hdr.output -> tone.input{links}]
outputs: {{x: tone.output}}
"""

class Recorder:
    """Wraps EvalContext.run_pass (the nodes' door to passes) to keep the arguments of the last pass
    of one shader: what the node asked for."""

    def __init__(self, shader: str):
        self.shader, self.original, self.call = shader, EvalContext.run_pass, None

    def __enter__(self):
        recorder = self

        def record(ctx, shader, outputs, inputs=None, uniforms=None, defines=None, last=False):
            if str(shader) == recorder.shader:
                recorder.call = (shader, dict(inputs or {}), dict(uniforms or {}), dict(defines or {}), ctx.pass_mode)
            return recorder.original(ctx, shader, outputs, inputs, uniforms, defines, last)
        EvalContext.run_pass = record
        return self

    def __exit__(self, *exc):
        EvalContext.run_pass = self.original


class PlainPass:
    """A full-screen pass in plain moderngl: one program, its own textures, one draw or dispatch."""

    def __init__(self, ctx: moderngl.Context, text: str, mode: str, size: tuple[int, int],
                 textures: dict[str, moderngl.Texture], uniforms: dict):
        self.ctx, self.mode, self.size, self.textures = ctx, mode, size, textures
        self.out = ctx.texture(size, 4, dtype="f2")
        if mode == "compute":
            self.program = ctx.compute_shader(text)
        else:
            self.program = ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=text)
            self.fbo = ctx.framebuffer(color_attachments=[self.out])
            self.vao = ctx.vertex_array(self.program, [])
        for name, value in dict(uniforms, mre_size=size).items():
            if name in self.program:
                self.program[name].value = value
        for unit, name in enumerate(textures):
            if name in self.program:
                self.program[name].value = unit

    def run(self) -> None:
        for unit, tex in enumerate(self.textures.values()):
            tex.use(location=unit)
        if self.mode == "compute":
            self.out.bind_to_image(0, read=False, write=True)
            self.program.run(math.ceil(self.size[0] / LOCAL_SIZE[0]), math.ceil(self.size[1] / LOCAL_SIZE[1]))
            self.ctx.memory_barrier()
        else:
            self.fbo.use()
            self.vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        for obj in (self.out, self.program) + ((self.fbo, self.vao) if self.mode != "compute" else ()):
            obj.release()


def plain_textures(ctx, recorded_inputs: dict) -> dict[str, moderngl.Texture]:
    """Copies of the node's input textures, made with plain moderngl."""
    out = {}
    for name, value in recorded_inputs.items():
        tex = value.texture if isinstance(value, Sample) else value
        pixels = tex.read()[::-1]  # back to GL's bottom-up rows
        dtype = {"f1": "f1", "f2": "f2", "f4": "f4"}[tex.format.dtype]
        data = pixels.astype({"f1": np.uint8, "f2": np.float16, "f4": np.float32}[dtype])
        plain = ctx.texture(tex.size, tex.format.components, data.tobytes(), dtype=dtype)
        plain.filter = (moderngl.NEAREST, moderngl.NEAREST)
        out[name] = plain
    return out


def sampler(ctx, gpu, fn):
    """One timing of ``fn`` (ms): a timer query on GPUs, wall clock after glFinish on llvmpipe."""
    return lambda: measure_gpu(gpu, fn, repeats=1, warmup=0).min


def node_sampler(session: Session):
    """One timing of the ToneMap node (ms), as the scheduler times nodes."""
    def sample():
        session.invalidate("tone")
        session.scheduler.evaluate(("x",))
        session.scheduler.finish_frame()
        return session.stats.times_ms["tone"]
    return sample


def interleaved(samplers: dict, repeats: int, warmup: int = 3) -> dict[str, float]:
    """Medians of samplers run in turn, round after round, so that load on a shared machine
    falls on all of them alike."""
    values: dict[str, Samples] = {name: Samples() for name in samplers}
    for i in range(warmup + repeats):
        for name, sample in samplers.items():
            t = sample()
            if i >= warmup:
                values[name].values.append(t)
    return {name: v.median for name, v in values.items()}


def peak_bandwidth(renderer: str) -> float:
    lowered = renderer.lower()
    return next((v for k, v in PEAK_BANDWIDTH.items() if k in lowered), float("nan"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1920x1080")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    tables, info = [], None
    for size_text in args.sizes.split(","):
        w, h = (int(v) for v in size_text.split("x"))
        table = Table(f"ToneMap at {w}x{h}, RGBA16F in and out, median of {args.repeats}",
                      ["variant", "node ms", "plain moderngl ms", "node / plain", "copy floor ms",
                       "node / copy floor", "peak-bandwidth floor ms", "node / peak floor",
                       "max |node - plain| pixel"])
        for variant, pins in VARIANTS.items():
            links = ", lum.output -> tone.luminance_texture" if variant == LUMINANCE_VARIANT else ""
            session = Session.from_text(PATCH.format(w=w, h=h, pins=pins, links=links), profile=True)
            gpu, ctx = session.gpu, session.gpu.ctx
            with Recorder("tonemap.glsl") as recorder:
                node_pixels = session.scheduler.evaluate(("x",))["x"][0].read()
                shader, inputs, uniforms, defines, mode = recorder.call
            mode = mode or session.pass_mode
            source = session.scheduler.shaders.load(shader)
            text = (compute_source(source, ["rgba16f"], defines) if mode == "compute"
                    else fragment_source(source, 1, defines)).text
            session.scheduler.finish_frame()
            textures = plain_textures(ctx, inputs)
            plain = PlainPass(ctx, text, mode, (w, h), textures, uniforms)
            plain.run()
            plain_pixels = np.frombuffer(plain.out.read(), np.float16).reshape(h, w, 4)[::-1]
            same = float(np.abs(plain_pixels.astype(np.float32) - node_pixels).max())
            copy_source = session.scheduler.shaders.load(HERE / "shaders" / "copy.glsl")
            copy_text = (compute_source(copy_source, ["rgba16f"], {}) if mode == "compute"
                         else fragment_source(copy_source, 1, {})).text
            copy = PlainPass(ctx, copy_text, mode, (w, h), {"src": textures["src"]}, {})
            t = interleaved({"node": node_sampler(session), "plain": sampler(ctx, gpu, plain.run),
                             "copy": sampler(ctx, gpu, copy.run)}, args.repeats)
            t_node, t_plain, t_copy = t["node"], t["plain"], t["copy"]
            peak = peak_bandwidth(gpu.renderer)
            t_peak = w * h * BYTES_PER_PIXEL / peak * 1e3
            table.add(variant, t_node, t_plain, t_node / t_plain, t_copy, t_node / t_copy, t_peak, t_node / t_peak,
                      same)
            for obj in (plain, copy):
                obj.release()
            for tex in textures.values():
                tex.release()
            info = info or machine_info(gpu)
            table_mode = mode
            session.close()
        table.notes.append(f"timing: {gpu.timer_kind}, pass mode {table_mode}; input: RGBA16F noise in [0, 8]")
        table.notes.append("plain moderngl: the node's compiled GLSL and uniforms in one program, no engine; "
                           "copy floor: a texelFetch copy pass the same way")
        tables.append(table)
    write_report(f"tonemap-{machine_tag(info)}", tables, info, args.out)


if __name__ == "__main__":
    main()
