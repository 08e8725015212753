"""FillFront against the no-framework floor and pyrender, on a ~100k-triangle mesh.

    python benchmarks/bench_fill_front.py [--repeats 15] [--sizes 512x512,1920x1080] [--accuracy-only]

Three renderers draw the same PLY file from the same camera:
- FillFront (MRT: colour RGBA16F, position RGBA32F, normal RGBA16F, depth), one node
  re-run per sample, timed as the scheduler times nodes (timer queries on GPUs,
  wall clock after glFinish on llvmpipe);
- a hand-written moderngl MRT draw: the same three targets, one program, one draw;
- pyrender's OffscreenRenderer (always 4x MSAA, always reads the images back), colour and
  the depth-only path, in a subprocess (it owns its own EGL context).
FillFront is also timed with a read-back of its colour target, to compare like with like.

Accuracy (a report of its own, fill-front-accuracy-*, not timed): the G-buffer against ray casting through every pixel
centre (tests/raycast.py), on the tests' plane + sphere + box scene at the origin and moved
with its camera to (d, 0, d) for d = 1e4 and 1e5 (camera-relative draws: the errors should not
move), and on the courtyard scene; and a coarse 6 x 12 sphere whose OBJ / PLY / GLB file
carries analytic normals (the normal buffer should be the file's normals interpolated).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, measure_gpu, write_report
from mre_graph.frames import FramePipeline
from mre_graph.render.geometry import uv_sphere
from mre_graph.session import Session

EYE, TARGET, FOV = (0.0, 0.6, 3.2), (0.0, 0.0, 0.0), 40.0


def make_mesh(path: Path, segments: int = 316) -> int:
    import trimesh

    positions, normals, _, faces = uv_sphere(1.0, segments)
    bumps = 1.0 + 0.03 * np.sin(9 * positions[:, 0]) * np.sin(7 * positions[:, 1])
    mesh = trimesh.Trimesh(positions * bumps[:, None], faces, vertex_normals=normals, process=False)
    mesh.export(path)
    return len(faces)


PATCH = """\
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  cam: {{type: Camera, position: {eye}, target: {target}, fov: {fov}}}
  sun: {{type: DirectionalLight, direction: [-0.4, -1, -0.5]}}
  mesh: {{type: Mesh, file: {mesh}}}
  front: {{type: FillFront, shader: PhongDirectional_MRT}}
links: [mesh.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light]
outputs: {{color: front.color, position: front.position, normal: front.normal, depth: front.depth}}
"""

PLAIN_VS = """
#version 330
uniform mat4 mvp; uniform mat4 mv;
in vec3 in_pos; in vec3 in_nrm;
out vec3 v_pos; out vec3 v_nrm;
void main() { v_pos = (mv * vec4(in_pos, 1.0)).xyz; v_nrm = mat3(mv) * in_nrm; gl_Position = mvp * vec4(in_pos, 1.0); }
"""
PLAIN_FS = """
#version 330
uniform vec3 light_dir;
in vec3 v_pos; in vec3 v_nrm;
layout(location = 0) out vec4 color; layout(location = 1) out vec4 position; layout(location = 2) out vec4 normal;
void main() {
    vec3 n = normalize(v_nrm);
    color = vec4(vec3(0.1) + vec3(max(dot(n, -light_dir), 0.0)), 1.0);
    position = vec4(v_pos, 1.0);
    normal = vec4(n, 1.0);
}
"""

PYRENDER_WORKER = r"""
import json, sys, time
import numpy as np
np.infty = np.inf  # pyrender 0.1.45 still uses the NumPy 1 name
import pyrender, trimesh
mesh_file, w, h, repeats, eye, target, fov = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), json.loads(sys.argv[5]), json.loads(sys.argv[6]), float(sys.argv[7])
sys.path.insert(0, sys.argv[8])
from mre_graph.render.transforms import look_at
tm = trimesh.load(mesh_file, process=False)
scene = pyrender.Scene(ambient_light=[0.1, 0.1, 0.1])
scene.add(pyrender.Mesh.from_trimesh(tm, smooth=True))
pose = np.linalg.inv(look_at(eye, target))
scene.add(pyrender.PerspectiveCamera(yfov=np.radians(fov), aspectRatio=w / h), pose=pose)
scene.add(pyrender.DirectionalLight(intensity=3.0), pose=pose)
r = pyrender.OffscreenRenderer(w, h)
out = {}
for name, flags in (("color", pyrender.RenderFlags.NONE), ("depth", pyrender.RenderFlags.DEPTH_ONLY)):
    times = []
    for i in range(repeats + 3):
        t0 = time.perf_counter()
        r.render(scene, flags=flags)
        if i >= 3:
            times.append((time.perf_counter() - t0) * 1e3)
    out[name] = times
out["renderer"] = __import__("OpenGL.GL", fromlist=["glGetString"]).glGetString(0x1F01).decode()
print(json.dumps(out))
"""


def plain_mrt(gpu, mesh_file: Path, w: int, h: int, repeats: int) -> Samples:
    import moderngl
    import trimesh

    from mre_graph.render.transforms import look_at, perspective

    ctx = gpu.ctx
    tm = trimesh.load(mesh_file, process=False)
    data = np.hstack([tm.vertices, tm.vertex_normals]).astype("f4")
    vbo, ibo = ctx.buffer(data.tobytes()), ctx.buffer(np.asarray(tm.faces, "u4").tobytes())
    prog = ctx.program(vertex_shader=PLAIN_VS, fragment_shader=PLAIN_FS)
    vao = ctx.vertex_array(prog, [(vbo, "3f 3f", "in_pos", "in_nrm")], index_buffer=ibo, index_element_size=4)
    targets = [ctx.texture((w, h), 4, dtype=d) for d in ("f2", "f4", "f2")]
    depth = ctx.depth_texture((w, h))
    fbo = ctx.framebuffer(targets, depth)
    view = look_at(EYE, TARGET)
    prog["mv"].write(view.T.astype("f4").tobytes())
    prog["mvp"].write((perspective(FOV, w / h, 0.1, 100) @ view).T.astype("f4").tobytes())
    prog["light_dir"].value = (-0.4, -1.0, -0.5)

    def draw():
        fbo.use()
        fbo.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        vao.render()
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    samples = measure_gpu(gpu, draw, repeats=repeats, warmup=3)
    for obj in (vao, prog, vbo, ibo, fbo, depth, *targets):
        obj.release()
    return samples


def plain_same_shader(gpu, mesh_file: Path, w: int, h: int, repeats: int) -> Samples:
    """FillFront's own program (PhongDirectional_MRT.glsl, assembled as FillFront assembles it for
    three targets) drawn by plain moderngl: one instanced draw with a one-row instance buffer, the
    same targets and formats, uniforms written once. The floor for the same work."""
    import moderngl
    import trimesh

    from mre_graph.gl.passes import draw_stage_source
    from mre_graph.gl.shaders import ShaderLibrary
    from mre_graph.render.transforms import look_at, perspective
    from mre_graph.resources import resource_dir

    ctx = gpu.ctx
    source = ShaderLibrary([resource_dir("shaders")]).load("PhongDirectional_MRT.glsl")
    defines = {"MRE_LOC_COLOR": 0, "MRE_LOC_POSITION": 1, "MRE_LOC_NORMAL": 2}
    prog = ctx.program(vertex_shader=draw_stage_source(source, "vertex", defines).text,
                       fragment_shader=draw_stage_source(source, "fragment", defines).text)
    tm = trimesh.load(mesh_file, process=False)
    data = np.hstack([tm.vertices, tm.vertex_normals, np.zeros((len(tm.vertices), 2))]).astype("f4")
    vbo, ibo = ctx.buffer(data.tobytes()), ctx.buffer(np.asarray(tm.faces, "u4").tobytes())
    model = np.eye(4)
    model[:3, 3] -= EYE  # camera-relative world, as FillFront draws
    row = np.concatenate([model.T.ravel(), np.eye(3).ravel()]).astype("f4")
    inst = ctx.buffer(row.tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f 3f 2f", "PosO", "NormO", "TexCdO"),
                                  (inst, "4f 4f 4f 4f 3f 3f 3f/i", "tW0", "tW1", "tW2", "tW3", "tN0", "tN1", "tN2")],
                           index_buffer=ibo, index_element_size=4)
    view = look_at(EYE, TARGET)
    view[:3, 3] = 0.0  # rotation only: the world is camera-relative
    values = {"tV": view, "tP": perspective(FOV, w / h, 0.1, 100), "tVI": np.linalg.inv(view), "tTex": np.eye(3),
              "cAmb": (0.8, 0.8, 0.8, 1.0), "cSpc": (0.3, 0.3, 0.3, 1.0), "lPower": 25.0, "GI": 1.0,
              "lDir": (-0.4, -1.0, -0.5), "lCol": (1.0, 1.0, 1.0), "lAmb": (0.1, 0.1, 0.1)}
    for name, value in values.items():
        if name in prog:
            prog[name].write(np.asarray(value, "f4").T.tobytes())
    white = ctx.texture((1, 1), 4, b"\xff\xff\xff\xff")
    white.use(0)
    if "tex0" in prog:
        prog["tex0"].value = 0
    targets = [ctx.texture((w, h), 4, dtype=d) for d in ("f2", "f4", "f2")]
    depth = ctx.depth_texture((w, h))
    fbo = ctx.framebuffer(targets, depth)

    def draw():
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)  # every target, as FillFront clears them
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        vao.render(instances=1)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    samples = measure_gpu(gpu, draw, repeats=repeats, warmup=3)
    for obj in (vao, prog, vbo, ibo, inst, white, fbo, depth, *targets):
        obj.release()
    return samples


def fill_front(mesh_file: Path, w: int, h: int, repeats: int) -> tuple[Samples, Samples, Samples, Samples, Session]:
    text = PATCH.format(w=w, h=h, eye=list(EYE), target=list(TARGET), fov=FOV, mesh=mesh_file.name)
    session = Session.from_text(text, base_dir=mesh_file.parent, profile=True)
    names = ["color", "position", "normal", "depth"]
    session.images(names)
    gpu_only = Samples()
    for i in range(repeats + 3):
        session.invalidate("front")
        session.scheduler.evaluate(tuple(names))
        session.scheduler.finish_frame()
        if i >= 3:
            gpu_only.values.append(session.stats.times_ms["front"])
    with_readback = Samples()
    for i in range(repeats + 3):
        session.invalidate("front")
        session.gpu.finish()
        t0 = time.perf_counter()
        session.images(["color"])
        if i >= 3:
            with_readback.values.append((time.perf_counter() - t0) * 1e3)
    colour_depth = Samples()  # as pyrender's colour render: colour and depth in NumPy, in their storage types
    for i in range(repeats + 3):
        session.invalidate("front")
        session.gpu.finish()
        t0 = time.perf_counter()
        spreads = session.scheduler.evaluate(("color", "depth"))
        try:
            for name in ("color", "depth"):
                spreads[name][0].read(native=True)
        finally:
            session.scheduler.finish_frame()
        if i >= 3:
            colour_depth.values.append((time.perf_counter() - t0) * 1e3)
    pipelined = Samples()  # the same through the frame pipeline mre render uses: pixel-pack buffers, one wait
    frames = FramePipeline(session, ["color", "depth"], read="native", depth=1)
    for i in range(repeats + 3):
        session.invalidate("front")
        session.gpu.finish()
        t0 = time.perf_counter()
        results = list(frames.run([i]))
        assert results[0].images["depth"][0].pixels.dtype == np.float32
        if i >= 3:
            pipelined.values.append((time.perf_counter() - t0) * 1e3)
    frames.close()
    return gpu_only, with_readback, colour_depth, pipelined, session


def pyrender_times(mesh_file: Path, w: int, h: int, repeats: int) -> dict | None:
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", PYGLET_HEADLESS="true")  # no X server on GPU machines
    root = str(Path(__file__).resolve().parents[1])
    cmd = [sys.executable, "-c", PYRENDER_WORKER, str(mesh_file), str(w), str(h), str(repeats),
           json.dumps(list(EYE)), json.dumps(list(TARGET)), str(FOV), root]
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    if result.returncode != 0:
        print(f"pyrender did not run: {result.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
        return None
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--sizes", default="512x512,1920x1080")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    ap.add_argument("--accuracy-only", action="store_true", help="only the G-buffer accuracy report")
    args = ap.parse_args()
    if args.accuracy_only:
        from mre_graph.session import get_gpu
        info = machine_info(get_gpu())
        write_report(f"fill-front-accuracy-{machine_tag(info)}", [accuracy_table()], info, args.out)
        return
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        mesh_file = Path(tmp) / "mesh.ply"
        triangles = make_mesh(mesh_file)
        table = Table(f"Front pass of a {triangles}-triangle mesh, median of {args.repeats}",
                      ["size", "renderer", "median ms", "min ms", "max ms", "x same-shader floor"])
        gpu = None
        for w, h in sizes:
            front, front_read, front_cd, front_pipe, session = fill_front(mesh_file, w, h, args.repeats)
            gpu = session.gpu
            plain = plain_mrt(gpu, mesh_file, w, h, args.repeats)
            same = plain_same_shader(gpu, mesh_file, w, h, args.repeats)
            session.close()
            base = same.median
            rows = [("plain moderngl, FillFront's own shader (the floor for the same work)", same),
                    ("plain moderngl, one-line Lambert MRT shader (lighter work)", plain),
                    ("FillFront (MRT, 3 targets + depth)", front),
                    ("FillFront + colour read-back", front_read),
                    ("FillFront + colour + depth read-back (native: half colour, float depth; like pyrender colour)",
                     front_cd),
                    ("FillFront + colour + depth through the frame pipeline (pixel-pack buffers, native; what mre "
                     "render does)", front_pipe)]
            py = pyrender_times(mesh_file, w, h, args.repeats)
            if py:
                rows += [("pyrender colour (4x MSAA, reads back colour+depth)", Samples(py["color"])),
                         ("pyrender depth only (reads back depth)", Samples(py["depth"]))]
            for name, samples in rows:
                table.add(f"{w}x{h}", name, samples.median, samples.min, samples.max, samples.median / base)
        info = machine_info(gpu)
        table.notes.append(f"timing: {gpu.timer_kind} for the moderngl rows; wall clock for pyrender "
                           "(its render call includes the read-back)")
        if py:
            table.notes.append(f"pyrender GL renderer: {py['renderer']}")
        write_report(f"fill-front-{machine_tag(info)}", [table], info, args.out)
        write_report(f"fill-front-accuracy-{machine_tag(info)}", [accuracy_table()], info, args.out)


def accuracy_table() -> Table:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from raycast import gbuffer_reference
    from test_fill_front import _angles, _coarse_sphere_file, _far_patch, _front_of_mesh, _gbuffer_errors
    from test_ssao import COURTYARD, COURTYARD_CAMERA

    table = Table("G-buffer against ray casting through pixel centres (positions relative, normals in degrees)",
                  ["scene", "size", "pixels compared", "position error max", "position error p99",
                   "normal error max (deg)", "normal error p99 (deg)"])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for offset in (0.0, 1e4, 1e5):
            rel, angle, n, _ = _gbuffer_errors(tmp, offset)
            table.add(f"plane, sphere, box at ({offset:g}, 0, {offset:g})", "160x120", int(n), float(rel.max()),
                      float(np.percentile(rel, 99)), float(angle.max()), float(np.percentile(angle, 99)))
        text = _far_patch(0.0).replace("size: [160, 120]", "size: [320, 192]")
        objects = "\n".join("      " + line for line in COURTYARD.strip().splitlines())
        text = text[:text.index("    objects:\n") + len("    objects:\n")] + objects + "\n" + text[text.index("  front:"):]
        text = text.replace(text[text.index("  cam: {type: Camera, "):text.index("}", text.index("  cam:")) + 1],
                            "  cam: {type: Camera, " + COURTYARD_CAMERA + "}")
        session = Session.from_text(text, base_dir=tmp)
        out = session.render()
        scene, cam = session.value("scene.scene")[0], session.value("cam.camera")[0]
        session.close()
        hit, pos, normal = gbuffer_reference(scene, cam, (320, 192))
        both = hit & (out["position"][..., 3] == 1)
        got = out["position"][..., :3].astype(np.float64)
        rel = np.linalg.norm(got - pos, axis=-1) / np.maximum(np.linalg.norm(pos, axis=-1), 1e-30)
        same = both & (rel < 1e-2)
        angle = _angles(out["normal"][..., :3].astype(np.float64), normal)[same]
        table.add("courtyard (pixels on one surface)", "320x192", int(same.sum()), float(rel[same].max()),
                  float(np.percentile(rel[same], 99)), float(angle.max()), float(np.percentile(angle, 99)))
        for suffix in ("obj", "ply", "glb"):
            _coarse_sphere_file(tmp / f"sphere.{suffix}")
            out, scene, cam = _front_of_mesh(tmp, f"file: sphere.{suffix}")
            hit, pos, normal = gbuffer_reference(scene, cam, (128, 96))
            both = hit & (out["position"][..., 3] == 1)
            got = out["position"][..., :3].astype(np.float64)
            rel = np.linalg.norm(got - pos, axis=-1)[both] / np.linalg.norm(pos, axis=-1)[both]
            angle = _angles(out["normal"][..., :3].astype(np.float64), normal)[both]
            table.add(f"6x12 sphere, {suffix.upper()} with analytic normals", "128x96", int(both.sum()),
                      float(rel.max()), float(np.percentile(rel, 99)), float(angle.max()), float(np.percentile(angle, 99)))
    table.notes.append("pixels whose centre lies on an edge between two surfaces are left out (relative position "
                       "error above 1e-2: the ray and the rasteriser may take either side); the courtyard's box "
                       "edges can still pick different faces at one point, which shows in its normal maximum")
    return table


if __name__ == "__main__":
    main()
