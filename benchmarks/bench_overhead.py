"""Framework overhead and each pass's distance from the limit, for the whole pipeline.

    python benchmarks/bench_overhead.py [--sizes 1920x1080] [--repeats 7]

The floor is the same frame replayed with plain moderngl (benchmarks/replay.py): the same
programs, textures, uniforms and order, no scheduler, no node code. Blocks of engine
frames (every node dirty) and replayed frames alternate, and the replay is checked to give
the engine's pixels. Per pass, the replayed operations of one node are timed on their own
and set against the bytes they must read and write over the device's copy bandwidth,
measured in the same run by a plain copy pass; draws (FillFront, shadow maps) are set
against the same meshes drawn into the same targets by a trivial MRT program.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from mre_graph.benchmark import (Samples, Table, machine_info, machine_tag, measure, measure_gpu, peak_bandwidth,
                                 write_report)
from mre_graph.context import EvalContext
from mre_graph.plan import declare_plan
from mre_graph.resources import resource_dir
from mre_graph.session import Session
from replay import Recording, record

HERE = Path(__file__).parent
PATCH = resource_dir("patches") / "mre.yaml"


def gpu_ms(gpu, fn, repeats: int) -> Samples:
    """GPU time of ``fn`` (the harness's measure_gpu: timer queries on GPUs, wall clock after
    glFinish on llvmpipe), one warm-up run."""
    return measure_gpu(gpu, fn, repeats=repeats, warmup=1)


def wall_ms(gpu, fn, repeats: int) -> list[float]:
    """Wall clock of ``fn`` from glFinish to glFinish (a frame's time as a user waits for it)."""
    return measure(fn, repeats=repeats, warmup=0, sync=gpu.finish).values


def engine_frame(session: Session) -> None:
    session.invalidate()
    session.scheduler.evaluate(("image",), 0)
    session.scheduler.finish_frame()


def overhead(session: Session, repeats: int, blocks: int) -> tuple[Samples, Samples, float]:
    """(engine frame ms, replayed frame ms, max |replay - engine| of the final image)."""
    engine, floor = Samples(), Samples()
    diff = 0.0
    for _ in range(blocks):
        engine.values += wall_ms(session.gpu, lambda: engine_frame(session), repeats)
        expected = session.render("image", frame=0)
        rec = record(session)
        floor.values += wall_ms(session.gpu, rec.replay, repeats)
        final = session.value("fxaa.output")[0]
        diff = max(diff, float(np.abs(final.read() - expected).max()))
        rec.release()
    return engine, floor, diff


def cpu_times(session: Session, repeats: int) -> tuple[float, float]:
    """The CPU time (ms) to issue one frame, without waiting for the GPU: the engine's (node code,
    scheduler, pool) and the replay's (the same GL calls alone). Where the GPU finishes sooner
    than the CPU issues, the frame is CPU-bound and the difference is the framework's cost."""
    def issue(fn) -> float:
        session.gpu.finish()
        t0 = time.perf_counter()
        fn()
        ms = (time.perf_counter() - t0) * 1e3
        session.gpu.finish()
        return ms
    engine = sorted(issue(lambda: engine_frame(session)) for _ in range(repeats))[repeats // 2]
    rec = record(session)
    try:
        plain = sorted(issue(rec.replay) for _ in range(repeats))[repeats // 2]
    finally:
        rec.release()
    return engine, plain


COPY_SHADER = """#version 430
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer Src { uvec4 src[]; };
layout(std430, binding = 1) writeonly buffer Dst { uvec4 dst[]; };
void main() { uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * 65535u * 256u; dst[i] = src[i]; }
"""


def copy_bandwidths(gpu, pass_mode: str, repeats: int) -> dict[str, float]:
    """Bytes per millisecond (read + written) of the best copies we can write on this device:
    the engine's own copy pass (4096x4096 RGBA16F, 128 MiB moved) and a compute copy of a storage
    buffer with 16-byte loads, several times larger than any GPU's last-level cache."""
    ctx = EvalContext.standalone(gpu, pass_mode, shader_path=[HERE / "shaders"])
    out = {}
    try:
        src = ctx.upload(np.random.default_rng(0).random((4096, 4096, 4), np.float32), "rgba16f")
        dst = ctx.texture(src.size, "rgba16f")
        t = gpu_ms(gpu, lambda: ctx.run_pass("gather16.glsl", dst, inputs={"src": src}, defines={"TAPS": 1}),
                   repeats)
        out[f"copy pass ({pass_mode}, RGBA16F 4096x4096)"] = 2 * src.nbytes / t.median
    finally:
        ctx.close()
    if gpu.version_code >= 430:
        size = (32 if gpu.software else 512) * 2 ** 20
        a, b = gpu.ctx.buffer(reserve=size), gpu.ctx.buffer(reserve=size)
        program = gpu.ctx.compute_shader(COPY_SHADER)
        groups = size // 16 // 256
        x, y = min(groups, 65535), -(-groups // 65535)

        def copy():
            a.bind_to_storage_buffer(0)
            b.bind_to_storage_buffer(1)
            program.run(x, y)
        try:
            t = gpu_ms(gpu, copy, repeats)
            out[f"compute copy of a {size >> 20} MiB storage buffer, 16-byte loads"] = 2 * size / t.median
        finally:
            for obj in (a, b, program):
                obj.release()
    return out


def per_pass(session: Session, rec: Recording, repeats: int, copies: dict[str, float],
             draw_floors: dict[str, float]) -> Table:
    """Each node's replayed GL work against its floor: passes against the bytes they move over the
    best copy measured in this run (and over the datasheet's peak bandwidth, where known), draw
    nodes against the same draws with a trivial program. A time below the floor means the floor's
    model does not hold (a working set that stays in the cache, or a model that counts too many
    bytes): it is flagged, never counted as a goal met."""
    gpu = session.gpu
    best_name, best = max(copies.items(), key=lambda kv: kv[1])
    peak = peak_bandwidth(gpu.renderer)
    table = Table("Each node's GL work replayed alone against its floor",
                  ["node", "type", "passes", "draws", "ms (median)", "MB moved", "floor", "floor ms", "x floor",
                   "x peak bandwidth", "model", "declared MB", "x declared floor"])
    graph = session.graph
    declared = declare_plan(graph, session.scheduler.plan(tuple(graph.outputs)), session.size)
    for nid in rec.nodes():
        ops = [op for op in rec.ops if op.node == nid]
        t = gpu_ms(gpu, lambda n=nid: rec.replay(n), repeats)
        read, written = rec.bytes(nid)
        moved = read + written
        draws = sum(o.kind == "draw" for o in ops)
        at_peak = moved / peak if peak else float("nan")
        if draws and nid in draw_floors:
            kind, floor = "same draws, trivial program", draw_floors[nid]
        else:
            kind, floor = "bytes / best copy", moved / best
        ratio = t.median / floor if floor > 0 else float("nan")
        if peak and moved and not draws and t.median < at_peak:
            model = "broken: faster than the peak bandwidth allows (bytes over-counted)"
        elif ratio < 1.0:
            model = ("below its floor: the working set stays in the cache, the DRAM model does not hold"
                     if not draws else "below its floor: check the trivial draws")
        else:
            model = "ok"
        io = declared.bytes_read(graph.nodes[nid].sources.values()) + declared.bytes_written(nid)
        table.add(nid, graph.nodes[nid].cls.type_name, sum(o.kind == "pass" for o in ops), draws, t.median,
                  moved / 2 ** 20, kind, floor, ratio, t.median / at_peak if peak and moved else float("nan"), model,
                  io / 2 ** 20 if io else float("nan"), t.median / (io / best) if io and not draws else float("nan"))
    table.notes.append("copies measured in this run (bytes read + written): " + "; ".join(
        f"{name}: {bw * 1e3 / 2 ** 30:.1f} GiB/s" for name, bw in copies.items()) + f"; the floor uses the best, {best_name}")
    table.notes.append(f"peak DRAM bandwidth (datasheet): {peak * 1e3 / 2 ** 30:.0f} GiB/s" if peak else
                       "peak DRAM bandwidth: not known for this device (no datasheet figure)")
    table.notes.append("bytes moved: every texture a pass samples read once, every target written once (the fewest "
                       "bytes the pass could move); draw nodes' floor is the same meshes drawn into the same targets "
                       "by a trivial program (the next table)")
    table.notes.append("declared MB: what the plan knows before anything runs (mre_graph.plan.declare_plan): the "
                       "node's declared inputs read once and its declared outputs written once, the textures inside "
                       "a node left out; x declared floor: the pass time over those bytes at the best copy (blank "
                       "where a declaration needs what only running tells, such as the shadow map's scene)")
    return table


TRIVIAL_VS = """#version 330
uniform mat4 tV; uniform mat4 tP;
layout(location = 0) in vec3 PosO;
layout(location = 3) in vec4 tW0; layout(location = 4) in vec4 tW1; layout(location = 5) in vec4 tW2;
layout(location = 6) in vec4 tW3;
void main() { gl_Position = tP * (tV * (mat4(tW0, tW1, tW2, tW3) * vec4(PosO, 1.0))); }
"""
TRIVIAL_FS = """#version 330
layout(location = 0) out vec4 a; layout(location = 1) out vec4 b; layout(location = 2) out vec4 c;
void main() { a = vec4(1.0); b = vec4(0.5); c = vec4(0.25); }
"""


def draws_against_trivial(session: Session, rec: Recording, repeats: int) -> Table:
    """Each draw node: its own program against a trivial MRT program drawing the same meshes
    (the node's own vertex and instance buffers) into targets of the same size and format:
    what the raster pipe costs with no shading."""
    import moderngl

    from mre_graph.render.drawing import relative_view

    gpu, ctx = session.gpu, session.gpu.ctx
    table = Table("Draws: the node's own program against a trivial one, same meshes, same target formats",
                  ["node", "draws", "own program ms", "trivial program ms", "own / trivial"])
    scene = (session.value("scene/objects.scene") or session.value("scene.scene"))[0]
    camera = session.value("camera.camera")[0]
    shadow = session.value("shadow/render.moments")
    cases = {"front": (session.value("front.color")[0].size, ("f2", "f4", "f2"), True,
                       relative_view(camera.view, camera.position),
                       camera.projection(session.size[0] / session.size[1]), camera.position)}
    if shadow:
        space = shadow[0].meta["shadow"]
        origin = getattr(space, "origin", (0.0, 0.0, 0.0))
        cases["shadow/render"] = (shadow[0].size, ("f4",), False, relative_view(space.view, origin), space.projection,
                                  origin)
    for nid, (size, dtypes, color_formats, view, projection, origin) in cases.items():
        # the same instance rows the node uploads (relative to the same origin), one buffer per object
        buffers = [ctx.buffer(o.instance_rows(origin).tobytes()) for o in scene.objects]
        own = gpu_ms(gpu, lambda n=nid: rec.replay(n), repeats)
        prog = ctx.program(vertex_shader=TRIVIAL_VS, fragment_shader=TRIVIAL_FS if color_formats else
                           TRIVIAL_FS.replace("layout(location = 1) out vec4 b; layout(location = 2) out vec4 c;",
                                              "").replace(" b = vec4(0.5); c = vec4(0.25);", ""))
        targets = [ctx.texture(size, 4 if color_formats else 2, dtype=d) for d in dtypes]
        depth = ctx.depth_texture(size)
        fbo = ctx.framebuffer(targets, depth)
        vaos = [ctx.vertex_array(prog, [(o.mesh.vbo, "3f 12x 8x", "PosO"), (b, "4f 4f 4f 4f 36x/i", "tW0", "tW1",
                                                                             "tW2", "tW3")],
                                 index_buffer=o.mesh.ibo, index_element_size=4) for o, b in zip(scene.objects, buffers)]
        prog["tV"].write(np.asarray(view, np.float64).T.astype("f4").tobytes())
        prog["tP"].write(np.asarray(projection, np.float64).T.astype("f4").tobytes())

        def trivial():
            fbo.use()
            fbo.clear(depth=1.0)
            ctx.enable(moderngl.DEPTH_TEST)
            for vao, obj in zip(vaos, scene.objects):
                vao.render(moderngl.TRIANGLES, instances=obj.count)
            ctx.disable(moderngl.DEPTH_TEST)
        base = gpu_ms(gpu, trivial, repeats)
        table.add(nid, sum(op.kind == "draw" for op in rec.ops if op.node == nid), own.median, base.median,
                  own.median / base.median)
        for obj in (*vaos, *buffers, fbo, depth, *targets, prog):
            obj.release()
    return table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="1920x1080")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    session = Session.open(PATCH, size=sizes[0])
    # adaptation settles within one frame: each replay advances the eye's state a frame as the
    # engine's frames do, and the comparison below needs every frame to be the same frame
    session.set("tonemap/adapt.speed_up", 1000.0)
    session.set("tonemap/adapt.speed_down", 1000.0)
    info = machine_info(session.gpu)
    info["pass_mode"] = session.pass_mode
    summary = Table("Framework overhead: the engine's frame against the same frame replayed with plain moderngl "
                    "(every node dirty, wall clock to glFinish, no read-back)",
                    ["size", "engine ms", "engine min", "plain moderngl ms", "plain min", "engine / plain",
                     "engine CPU ms", "plain CPU ms", "max |diff|"])
    tables = []
    copies = copy_bandwidths(session.gpu, session.pass_mode, args.repeats)
    for w, h in sizes:
        session.size = (w, h)
        session.render("image")
        engine, floor, diff = overhead(session, args.repeats, args.blocks)
        engine_cpu, floor_cpu = cpu_times(session, args.repeats)
        summary.add(f"{w}x{h}", engine.median, engine.min, floor.median, floor.min, engine.median / floor.median,
                    engine_cpu, floor_cpu, diff)
        rec = record(session)
        try:
            d = draws_against_trivial(session, rec, args.repeats)
            d.title += f" ({w}x{h})"
            t = per_pass(session, rec, args.repeats, copies,
                         {row["node"]: row["trivial program ms"] for row in d.rows_as_dicts()})
            t.title += f" ({w}x{h})"
            tables += [t, d]
        finally:
            rec.release()
    summary.notes.append("the replay issues the same GL calls with the same objects in the same order; 'max |diff|' "
                         "compares its final image with the engine's (0: the replay is the same frame; the eye's "
                         "adaptation is set to settle within a frame so that every frame is the same); the CPU "
                         "columns are the time to issue a frame without waiting for the GPU (on llvmpipe the "
                         "rasteriser runs inside those calls, so they include its work)")
    session.close()
    write_report(f"overhead-{machine_tag(info)}", [summary, *tables], info, args.out)


if __name__ == "__main__":
    main()
