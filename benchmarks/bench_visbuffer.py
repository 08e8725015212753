"""FillFront's compute raster (a visibility buffer) against its hardware draws and a bare moderngl draw.

    python benchmarks/bench_visbuffer.py [--repeats N] [--sizes 1920x1080,3840x2160] [--scenes demo,100k,1m]
                                         [--accuracy-size 640x360] [--no-accuracy] [--out DIR]

Three renderers, side by side in one run, per scene and size:
- FillFront ``raster: hardware``: one MRT draw per object (colour, position, normal);
- FillFront ``raster: compute``: the visibility buffer rasterised in compute shaders, then each
  material's resolve; every visibility path the device has (``atomic64`` where it has 64-bit
  atomics, ``two_pass`` always), the path named in each row;
- a bare moderngl MRT draw of the same meshes and instances: one program, the same three targets
  (the hardware floor, no engine in the way).
FillFront is timed as the scheduler times nodes (``profile=True``: timer queries on GPUs, wall
clock after glFinish on llvmpipe), the node re-run per sample; "CPU ms" is the evaluation's wall
time without waiting for the GPU (what Python costs; on a fast GPU the node cannot be faster).
Scenes: the demo scene (PhongDirectional_MRT), a bumpy sphere of ~100k and of ~1M triangles.
The whole ``patches/mre.yaml`` frame (every node dirty) is timed with each raster too.

Accuracy (not timed; a report of its own, visbuffer-accuracy-*; ``--accuracy-only``): compute against hardware on the demo scene, the 100k mesh and a room of
large triangles (camera inside a box, a point light): coverage mismatches (all must lie within
1/32 px of a projected triangle edge), and on the other pixels the position, normal and colour
differences.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, measure_gpu, write_report
from mre_graph.gl.context import choose_raster
from mre_graph.session import Session, get_gpu

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE))
from bench_fill_front import PLAIN_FS  # noqa: E402  (the same floor shader: one Lambert term, three targets)

OUTPUTS = ("color", "position", "normal")
MESH_SEGMENTS = {"100k": 316, "1m": 1000}  # uv_sphere(1, n): n * (n / 2) * 2 triangles, less the poles'
MESH_CAMERA = "position: [0.0, 0.6, 3.2], target: [0, 0, 0], fov: 40"
DEMO_CAMERA = "position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38"


def make_mesh(path: Path, segments: int) -> int:
    import trimesh

    from mre_graph.render.geometry import uv_sphere
    positions, normals, _, faces = uv_sphere(1.0, segments)
    bumps = 1.0 + 0.03 * np.sin(9 * positions[:, 0]) * np.sin(7 * positions[:, 1])
    trimesh.Trimesh(positions * bumps[:, None], faces, vertex_normals=normals, process=False).export(path)
    return len(faces)


def objects_list(n: int) -> str:
    """``objectsN``: N distinct small boxes in a square grid (the case the object count decides)."""
    side = math.ceil(math.sqrt(n))
    step = 2.0 / side
    boxes = [f"- {{primitive: box, size: [{0.6 * step:.4f}, {0.6 * step:.4f}, {0.6 * step:.4f}], "
             f"translate: [{-1 + step * (k % side + 0.5):.4f}, 0, {-1 + step * (k // side + 0.5):.4f}], "
             f"color: [0.7, 0.6, 0.5]}}" for k in range(n)]
    return "\n".join(boxes)


def scene_patch(scene: str, raster: str, size, visibility: str = "auto", mesh: Path | None = None) -> str:
    from test_visbuffer import front_patch
    if scene.startswith("objects"):
        objects = objects_list(int(scene.removeprefix("objects")))
    else:
        objects = "demo" if scene == "demo" else f"- {{file: {mesh.name}, color: [0.7, 0.6, 0.5]}}"
    camera = DEMO_CAMERA if scene == "demo" else MESH_CAMERA
    return front_patch(objects, raster, size=size, camera=camera, front_pins=f", visibility: {visibility}")


def time_front(session: Session, repeats: int, warmup: int) -> tuple[Samples, Samples]:
    """GPU (or wall-finish) time of the front node, and its CPU-side evaluation time."""
    gpu_ms, cpu_ms = Samples(), Samples()
    for i in range(warmup + repeats):
        session.invalidate("front")
        session.gpu.finish()
        t0 = time.perf_counter()
        session.scheduler.evaluate(OUTPUTS)
        cpu = (time.perf_counter() - t0) * 1e3
        session.scheduler.finish_frame()
        if i >= warmup:
            gpu_ms.values.append(session.stats.times_ms["front"])
            cpu_ms.values.append(cpu)
    return gpu_ms, cpu_ms


def open_scene(scene: str, raster: str, size, tmp: Path, visibility="auto", profile=True) -> Session:
    mesh = tmp / f"{scene}.ply" if scene != "demo" and not scene.startswith("objects") else None
    if mesh is not None and not mesh.exists():
        make_mesh(mesh, MESH_SEGMENTS[scene])
    return Session.from_text(scene_patch(scene, raster, size, visibility, mesh), base_dir=tmp, profile=profile)


# -- the bare moderngl draw ---------------------------------------------------------------------------
PLAIN_VS = """
#version 330
uniform mat4 tV; uniform mat4 tP;
in vec3 pos; in vec3 nrm; in vec4 w0; in vec4 w1; in vec4 w2; in vec4 w3; in vec3 n0; in vec3 n1; in vec3 n2;
out vec3 v_pos; out vec3 v_nrm;
void main() {
    vec4 view = tV * (mat4(w0, w1, w2, w3) * vec4(pos, 1.0));
    v_pos = view.xyz; v_nrm = mat3(tV) * (mat3(n0, n1, n2) * nrm); gl_Position = tP * view;
}
"""


def plain_draw(session: Session, size, repeats: int, warmup: int) -> Samples:
    """The scene's meshes and instances drawn by a few lines of moderngl (after the session
    rendered once: its scene and camera values are reused)."""
    import moderngl

    from mre_graph.render.drawing import relative_view
    gpu = session.gpu
    ctx = gpu.ctx
    scene_node = next(n for n, st in session.scheduler.states.items()
                      if st.outputs and "scene" in st.outputs and n != "front")
    scene, camera = session.value(f"{scene_node}.scene")[0], session.value("cam.camera")[0]
    w, h = size
    prog = ctx.program(vertex_shader=PLAIN_VS, fragment_shader=PLAIN_FS)
    origin = np.asarray(camera.position, np.float64)
    prog["tV"].write(relative_view(camera.view, origin).T.astype("f4").tobytes())
    prog["tP"].write(camera.projection(w / h).T.astype("f4").tobytes())
    prog["light_dir"].value = (-0.9, -0.75, -0.25)
    owned, draws = [], []
    for obj in scene.objects:
        inst = ctx.buffer(obj.instance_rows(origin).tobytes())
        vao = ctx.vertex_array(prog, [(obj.mesh.vbo, "3f 3f 2x4", "pos", "nrm"),
                                      (inst, "4f 4f 4f 4f 3f 3f 3f/i", "w0", "w1", "w2", "w3", "n0", "n1", "n2")],
                               index_buffer=obj.mesh.ibo, index_element_size=4)
        owned += [inst, vao]
        draws.append((vao, obj.count, obj.material.cull))
    targets = [ctx.texture((w, h), 4, dtype=d) for d in ("f2", "f4", "f2")]
    depth = ctx.depth_texture((w, h))
    fbo = ctx.framebuffer(targets, depth)

    def draw():
        fbo.use()
        fbo.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        for vao, count, cull in draws:
            if cull == "none":
                ctx.disable(moderngl.CULL_FACE)
            else:
                ctx.enable(moderngl.CULL_FACE)
                ctx.cull_face = cull
            vao.render(instances=count)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    samples = measure_gpu(gpu, draw, repeats=repeats, warmup=warmup)
    for obj in (fbo, depth, *targets, *owned, prog):
        obj.release()
    return samples


# -- the whole frame -------------------------------------------------------------------------------------
def whole_frame(raster: str, size, repeats: int, warmup: int) -> tuple[float, float, dict]:
    """patches/mre.yaml at ``size``, every node dirty: (the frame's summed node times, FillFront's, notes)."""
    from mre_graph.resources import resource_dir
    session = Session.open(resource_dir("patches") / "mre.yaml", size=size, profile=True)
    session.set("front.raster", raster)
    totals, fronts = [], []
    for i in range(warmup + repeats):
        session.invalidate()
        session.scheduler.evaluate(("image",))
        session.scheduler.finish_frame()
        if i >= warmup:
            totals.append(sum(session.stats.times_ms.values()))
            fronts.append(session.stats.times_ms["front"])
    notes = session.stats.notes.get("front", {})
    session.close()
    return float(np.median(totals)), float(np.median(fronts)), notes


# -- accuracy ----------------------------------------------------------------------------------------------
def accuracy_rows(size, tmp: Path) -> list[list]:
    from test_visbuffer import EDGE, ROOM, edge_distance, front_patch, projected_edges
    cases = {
        "demo scene": (lambda r: scene_patch("demo", r, size), "scene/objects.scene"),
        "100k mesh": (lambda r: scene_patch("100k", r, size, mesh=tmp / "100k.ply"), "scene.scene"),
        "room (large triangles)": (lambda r: front_patch(
            ROOM, r, size=size, shader="PhongPoint_MRT", camera="position: [0, 1.6, 3.5], target: [0.5, 1.0, -2], fov: 75",
            light="lamp: {type: PointLight, position: [0.5, 2.5, 0.5], intensity: 4, attenuation: [1, 0.1, 0.05], "
                  "ambient: [0.1, 0.1, 0.1]}"), "scene.scene"),
    }
    if not (tmp / "100k.ply").exists():
        make_mesh(tmp / "100k.ply", MESH_SEGMENTS["100k"])
    rows = []
    for name, (text, scene_name) in cases.items():
        out = {}
        for raster in ("hardware", "compute"):
            s = Session.from_text(text(raster), base_dir=tmp)
            out[raster] = s.render()
            scene, camera = s.value(scene_name)[0], s.value("cam.camera")[0]
            s.close()
        hw, cp = out["hardware"], out["compute"]
        cov_hw, cov_cp = hw["position"][..., 3] == 1, cp["position"][..., 3] == 1
        mismatch = np.argwhere(cov_hw != cov_cp)
        edges = projected_edges(scene, camera, size)
        far = int(np.sum(edge_distance(mismatch, edges, size) > EDGE)) if len(mismatch) else 0
        on = cov_hw & cov_cp
        rel = (np.linalg.norm(hw["position"][..., :3].astype(np.float64) - cp["position"][..., :3], axis=-1)
               / np.maximum(np.linalg.norm(hw["position"][..., :3], axis=-1), 1e-30))
        near_edge = np.zeros(rel.shape, bool)  # pixels that took another surface: judged by distance
        nrm = np.abs(hw["normal"][..., :3].astype(np.float64) - cp["normal"][..., :3]).max(axis=-1)
        suspects = np.argwhere(on & ((rel > 1e-4) | (nrm > 1e-2)))
        if len(suspects):
            close = edge_distance(suspects, edges, size) <= EDGE
            near_edge[tuple(suspects[close].T)] = True
        keep = on & ~near_edge
        c_hw = hw["color"][..., :3].astype(np.float64)
        crel = np.abs(c_hw - cp["color"][..., :3]).max(axis=-1) / np.maximum(np.abs(c_hw).max(axis=-1), 1e-3)
        rows.append([name, f"{size[0]}x{size[1]}", int(on.sum()), len(mismatch), far, int(near_edge.sum()),
                     float(rel[keep].max()), float(nrm[keep].max()), float(np.percentile(crel[keep], 99.9)),
                     float(crel[keep].max()), float(np.mean(crel[keep] <= 1e-3))])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=None, help="default: 15 on GPUs, 3 on software rasterisers")
    ap.add_argument("--sizes", default="1920x1080,3840x2160")
    ap.add_argument("--scenes", default="demo,100k,1m")
    ap.add_argument("--accuracy-size", default="640x360")
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--accuracy-only", action="store_true", help="only the accuracy report")
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    gpu = get_gpu()
    device = gpu.device
    repeats = args.repeats or (3 if device.software else 15)
    warmup = 1 if device.software else 3
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    paths = (["atomic64"] if device.has_int64_atomics else []) + ["two_pass"]
    print(f"device: {gpu.renderer}; 64-bit atomics: {device.has_int64_atomics}; visibility paths run: "
          f"{', '.join(paths)}; raster auto picks: {choose_raster(gpu.renderer, gpu.version_code)}", flush=True)
    speed = Table(f"FillFront raster: hardware vs compute vs a bare moderngl draw (colour, position, normal), "
                  f"timing: {gpu.timer_kind}, median of {repeats}",
                  ["scene", "triangles", "size", "renderer", "median ms", "min ms", "CPU ms", "x hardware"])
    frame = Table(f"patches/mre.yaml, whole frame (every node dirty), median of {repeats}",
                  ["size", "raster", "visibility", "frame ms (sum of nodes)", "FillFront ms"])
    info = machine_info(gpu)
    info.update(visibility_paths=paths, raster_auto=choose_raster(gpu.renderer, gpu.version_code))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.no_accuracy:
            write_report(f"visbuffer-accuracy-{machine_tag(info)}", [accuracy_table(args.accuracy_size, tmp)],
                         info, args.out)
        if args.accuracy_only:
            return
        for scene in args.scenes.split(","):
            for size in sizes:
                hw = open_scene(scene, "hardware", size, tmp)
                hw.render(list(OUTPUTS))
                triangles = sum(len(o.mesh.data.faces) * o.count for o in hw.value(
                    "scene/objects.scene" if scene == "demo" else "scene.scene")[0].objects)
                hw_gpu, hw_cpu = time_front(hw, repeats, warmup)
                plain = plain_draw(hw, size, repeats, warmup)
                hw.close()
                label = f"{size[0]}x{size[1]}"
                speed.add(scene, triangles, label, "bare moderngl MRT draw (floor)", plain.median, plain.min,
                          float("nan"), plain.median / hw_gpu.median)
                speed.add(scene, triangles, label, "FillFront raster: hardware", hw_gpu.median, hw_gpu.min,
                          hw_cpu.median, 1.0)
                for path in paths:
                    cp = open_scene(scene, "compute", size, tmp, visibility=path)
                    cp.render(list(OUTPUTS))
                    ran = cp.stats.notes["front"]
                    cp_gpu, cp_cpu = time_front(cp, repeats, warmup)
                    cp.close()
                    speed.add(scene, triangles, label, f"FillFront raster: compute ({ran['visibility']})",
                              cp_gpu.median, cp_gpu.min, cp_cpu.median, cp_gpu.median / hw_gpu.median)
                print(speed.rows[-1], flush=True)
        for size in sizes[:1]:
            for raster, path in [("hardware", "-")] + [("compute", p) for p in paths]:
                if raster == "compute" and path != paths[0]:
                    continue
                total, front, notes = whole_frame(raster, size, repeats, warmup)
                frame.add(f"{size[0]}x{size[1]}", notes.get("raster", raster), notes.get("visibility", "-"), total, front)
        speed.notes += [f"device: {gpu.renderer}; GL_NV_shader_atomic_int64: {device.has_int64_atomics}; "
                        f"raster auto picks {choose_raster(gpu.renderer, gpu.version_code)} here",
                        "x hardware: median over the hardware FillFront's median (below 1: faster)",
                        "CPU ms: the node's evaluation without waiting for the GPU; a GPU time near it means "
                        "the node is bound by Python's submission, not by the GPU"]
    write_report(f"visbuffer-{machine_tag(info)}", [speed, frame], info, args.out)


def accuracy_table(size_text: str, tmp: Path) -> Table:
    size = tuple(int(v) for v in size_text.split("x"))
    accuracy = Table("compute vs hardware raster (pixels both cover; 'other surface': pixels within 1/32 px of a "
                     "triangle edge where the two took different triangles or faces)",
                     ["scene", "size", "pixels", "coverage mismatches", "of them off edges", "other surface",
                      "position rel max", "normal max", "colour rel p99.9", "colour rel max", "colour within 1e-3"])
    for row in accuracy_rows(size, tmp):
        accuracy.add(*row)
    accuracy.notes.append("colour: Phong with specular powers up to 80, whose highlights follow the normals' last "
                          "float32 bits; position, normal and colour columns exclude 'other surface'")
    return accuracy


if __name__ == "__main__":
    main()
