"""How cost grows with the scene: objects, instances, triangles, with and without shadows.

    python benchmarks/bench_scale.py [--objects 1,10,100,1000,4000,10000] [--instances 1,100,10000,100000]
                                     [--triangles 10000,100000,1000000] [--size 160x90] [--repeats 7]

Small images (160x90 by default), so that pixels cost little and the CPU side shows.

- **objects**: N distinct objects (eight shapes, each object its own transform and colour), a
  camera-only frame (the camera moves, nothing else changes) of the front pass, with no
  shadow, a sun (directional VSM) and a point light (cube VSM). Beside it, the floor: the
  same objects drawn by a plain moderngl loop, one uniform write and one draw per object.
  Columns: wall time of the frame (glFinish to glFinish), the CPU time to issue it (no wait),
  and the GPU time (a timer query; llvmpipe: the wall time).
- **light moves**: the point light moves instead of the camera (the cube shadow map and the
  front pass re-render), against one camera-only front pass.
- **instances**: one box drawn K times; camera-only frame, and the rebuild of the instance
  transforms when the translate spread changes (the Mesh node's time).
- **triangles**: one mesh file (GLB, no normals) of T triangles rendered once by ``mre render``
  in a fresh process: wall time and peak memory, then again with the mesh cache warm.

The plot (``scale-*.png``, needs matplotlib) shows the curves; the tables are written as
``scale-*.md``/``.json``.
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

import moderngl
import numpy as np

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, measure, measure_gpu, write_report
from mre_graph.render.transforms import look_at, perspective
from mre_graph.session import Session

SHAPES = [{"primitive": "box", "size": [1.0, 0.6 + 0.1 * k, 0.8]} for k in range(8)]  # eight meshes


def grid(n: int, spacing: float = 2.0) -> np.ndarray:
    side = int(np.ceil(np.sqrt(n)))
    k = np.arange(n)
    return np.c_[(k % side - side / 2) * spacing, np.zeros(n) + 0.5, (k // side - side / 2) * spacing]


def camera_at(n: int, step: int) -> list[float]:
    """A camera orbiting the grid (a new position every frame)."""
    r = max(6.0, np.sqrt(n) * 1.6)
    a = 0.6 + 0.01 * step
    return [float(r * np.cos(a)), float(r * 0.7), float(r * np.sin(a))]


def objects_patch(n: int, shadow: str, size: tuple[int, int]) -> str:
    rng = np.random.default_rng(n)
    shader = {"none": "PhongDirectional_MRT", "sun": "PhongDirectional_MRT_VSM", "point": "PhongPoint_MRT_VSM"}[shadow]
    objects = [dict(SHAPES[k % len(SHAPES)], translate=[round(float(v), 3) for v in p],
                    rotate=[0.0, float(rng.uniform(0, 360)), 0.0], color=rng.uniform(0.2, 1, 3).round(3).tolist())
               for k, p in enumerate(grid(n))]
    nodes = {"cam": {"type": "Camera", "position": camera_at(n, 0), "target": [0, 0, 0], "fov": 50, "far": 10000},
             "scene": {"type": "Scene", "objects": objects},
             "front": {"type": "FillFront", "shader": shader}}
    links = ["scene.scene -> front.scene", "cam.camera -> front.camera", "light.light -> front.light"]
    if shadow == "point":
        nodes["light"] = {"type": "PointLight", "position": [0.5, 3.0, 0.5], "attenuation": [1, 0, 0.01]}
    else:
        nodes["light"] = {"type": "DirectionalLight", "direction": [-0.4, -1, -0.3]}
    if shadow != "none":
        nodes["shadowmap"] = {"type": "VSMShadowMap", "size": 256, "projection": "cube"} if shadow == "point" else \
            {"type": "VSMShadowMap", "size": 512}
        links += ["scene.scene -> shadowmap.scene", "light.light -> shadowmap.light", "shadowmap.moments -> front.shadow"]
    return json.dumps({"mre": 1, "settings": {"size": list(size)}, "nodes": nodes, "links": links,
                       "outputs": {"color": "front.color"}})


def instances_patch(k: int, size: tuple[int, int]) -> str:
    nodes = {"cam": {"type": "Camera", "position": camera_at(k, 0), "target": [0, 0, 0], "fov": 50, "far": 10000},
             "box": {"type": "Mesh", "primitive": "box", "translate": grid(k).round(3).tolist()},
             "sun": {"type": "DirectionalLight"},
             "front": {"type": "FillFront"}}
    return json.dumps({"mre": 1, "settings": {"size": list(size)}, "nodes": nodes,
                       "links": ["box.scene -> front.scene", "cam.camera -> front.camera", "sun.light -> front.light"],
                       "outputs": {"color": "front.color"}})


class Frames:
    """Camera-only (or light-only) frames of a session: wall, CPU issue and GPU time."""

    def __init__(self, session: Session, pin: str, positions):
        self.session, self.pin, self.positions, self.step = session, pin, positions, 0

    def issue(self) -> None:
        self.step += 1
        self.session.set(self.pin, self.positions(self.step))
        self.session.scheduler.evaluate(("color",), 0)
        self.session.scheduler.finish_frame()

    def measure(self, repeats: int) -> tuple[Samples, Samples, Samples]:
        gpu = self.session.gpu
        wall = measure(self.issue, repeats=repeats, warmup=2, sync=gpu.finish)
        issue = Samples()
        for _ in range(repeats):
            gpu.finish()
            t0 = time.perf_counter()
            self.issue()
            issue.values.append((time.perf_counter() - t0) * 1e3)
        gpu_time = measure_gpu(gpu, self.issue, repeats=repeats, warmup=1)
        return wall, issue, gpu_time


class PlainLoop:
    """The same objects by plain moderngl: the model-view matrices in one NumPy product, then per
    object two uniform writes (matrix, colour) and one draw, into the same MRT targets (RGBA16F
    colour, RGBA32F position, RGBA16F normal, DEPTH32F). Not camera-relative (float32 world
    coordinates), no culling."""

    VS = """#version 330
    in vec3 PosO; in vec3 NormO; in vec2 TexCdO;
    uniform mat4 tWV; uniform mat4 tP;
    out vec3 PosWV; out vec3 NormWV;
    void main() { vec4 v = tWV * vec4(PosO, 1.0); PosWV = v.xyz; NormWV = mat3(tWV) * NormO; gl_Position = tP * v; }
    """
    FS = """#version 330
    in vec3 PosWV; in vec3 NormWV; uniform vec4 cAmb;
    layout(location = 0) out vec4 c; layout(location = 1) out vec4 p; layout(location = 2) out vec4 n;
    void main() { vec3 N = normalize(NormWV); c = vec4(cAmb.rgb * max(N.z, 0.1), 1.0); p = vec4(PosWV, 1.0);
                  n = vec4(N, 1.0); }
    """

    def __init__(self, session: Session, n: int, size: tuple[int, int]):
        ctx: moderngl.Context = session.gpu.ctx
        self.ctx, self.n, self.size = ctx, n, size
        scene = session.value("scene.scene")[0]
        self.program = ctx.program(vertex_shader=self.VS, fragment_shader=self.FS)
        self.vaos = {}
        self.items = []
        for obj in scene.objects:
            if obj.mesh.serial not in self.vaos:
                self.vaos[obj.mesh.serial] = ctx.vertex_array(
                    self.program, [(obj.mesh.vbo, "3f 3f 8x", "PosO", "NormO")], obj.mesh.ibo,
                    index_element_size=4)
            self.items.append((self.vaos[obj.mesh.serial], np.asarray(obj.material.color, "f4").tobytes()))
        self.models = np.concatenate([obj.buffer_transforms()[:1] for obj in scene.objects])
        w, h = size
        self.targets = [ctx.texture(size, 4, dtype=d) for d in ("f2", "f4", "f2")]
        self.depth = ctx.depth_texture(size)
        self.fbo = ctx.framebuffer(self.targets, self.depth)
        self.step = 0
        self.aspect = w / h

    def issue(self) -> None:
        self.step += 1
        eye = np.array(camera_at(self.n, self.step))
        view = look_at(eye, [0, 0, 0])
        self.fbo.use()
        self.fbo.clear(0, 0, 0, 0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.program["tP"].write(perspective(50, self.aspect, 0.1, 10000).T.astype("f4").tobytes())
        tWV, cAmb = self.program["tWV"], self.program["cAmb"]
        # every model-view matrix in one NumPy product, column-major float32; then per object only
        # the uniform writes and the draw
        model_view = np.ascontiguousarray(np.einsum("ij,njk->nki", view, self.models), "f4")
        for (vao, color), matrix in zip(self.items, model_view):
            tWV.write(matrix)
            cAmb.write(color)
            vao.render()
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)

    def measure(self, repeats: int) -> tuple[Samples, Samples]:
        sync = self.ctx.finish
        wall = measure(self.issue, repeats=repeats, warmup=2, sync=sync)
        issue = Samples()
        for _ in range(repeats):
            sync()
            t0 = time.perf_counter()
            self.issue()
            issue.values.append((time.perf_counter() - t0) * 1e3)
        return wall, issue

    def release(self) -> None:
        for obj in (*self.vaos.values(), self.program, *self.targets, self.depth, self.fbo):
            obj.release()


def bench_objects(counts, size, repeats) -> tuple[Table, Table, dict]:
    table = Table(f"Camera-only frames, N distinct objects, {size[0]}x{size[1]}",
                  ["objects", "shadow", "wall ms", "CPU issue ms", "GPU ms", "plain loop wall ms",
                   "plain loop issue ms", "wall / plain", "draws"])
    light_table = Table(f"Point light moves (cube VSM re-rendered), {size[0]}x{size[1]}",
                        ["objects", "light move wall ms", "camera-only front pass wall ms", "ratio"])
    curves: dict = {}
    for n in counts:
        for shadow in ("none", "sun", "point"):
            with Session.from_text(objects_patch(n, shadow, size), base_dir=".") as s:
                s.render("color")
                frames = Frames(s, "cam.position", lambda step, n=n: camera_at(n, step))
                wall, issue, gpu_time = frames.measure(repeats)
                draws = (s.stats.notes.get("front") or {}).get("draws", "?") if s.stats else "?"
                plain_wall = plain_issue = None
                if shadow == "none":
                    plain = PlainLoop(s, n, size)
                    pw, pi = plain.measure(repeats)
                    plain.release()
                    plain_wall, plain_issue = pw.median, pi.median
                if shadow == "point":
                    light = Frames(s, "light.position",
                                   lambda step: [0.5 + 0.01 * step, 3.0, 0.5])
                    moved, _, _ = light.measure(repeats)
                    front = curves.get(("none", n), {}).get("wall", wall.median)
                    light_table.add(n, moved.median, front, moved.median / front)
                table.add(n, shadow, wall.median, issue.median, gpu_time.median,
                          plain_wall if plain_wall is not None else float("nan"),
                          plain_issue if plain_issue is not None else float("nan"),
                          wall.median / plain_wall if plain_wall else float("nan"), draws)
                curves[(shadow, n)] = {"wall": wall.median, "issue": issue.median, "gpu": gpu_time.median,
                                       "plain": plain_wall}
            print(f"objects {n} {shadow}: {wall.median:.2f} ms", flush=True)
    table.notes.append("eight box meshes (12 triangles each, as in the issue's case), each object its own "
                       "transform and colour; one Scene node; the camera moves every frame")
    table.notes.append("plain loop: the same meshes and targets, per object a model-view uniform write and "
                       "one draw (no culling, no batching): the floor the issue set")
    light_table.notes.append("ratio: a frame where only the point light moved (shadow cube + front pass) over a "
                             "camera-only frame of the front pass with no shadow")
    return table, light_table, curves


def bench_instances(counts, size, repeats) -> tuple[Table, dict]:
    table = Table(f"One box, K instances, {size[0]}x{size[1]}",
                  ["instances", "camera-only wall ms", "CPU issue ms", "rebuild ms (Mesh node)", "draws"])
    curves = {}
    for k in counts:
        with Session.from_text(instances_patch(k, size), base_dir=".", profile=True) as s:
            s.render("color")
            frames = Frames(s, "cam.position", lambda step, k=k: camera_at(k, step))
            wall, issue, _ = frames.measure(repeats)
            rebuild = Samples()
            base = grid(k)
            for r in range(repeats):
                s.set("box.translate", (base + 0.001 * (r + 1)).tolist())
                s.scheduler.evaluate(("color",), 0)
                s.scheduler.finish_frame()
                rebuild.values.append(s.stats.cpu_ms.get("box", float("nan")))
            draws = (s.stats.notes.get("front") or {}).get("draws", "?")
            table.add(k, wall.median, issue.median, rebuild.median, draws)
            curves[k] = {"wall": wall.median, "issue": issue.median, "rebuild": rebuild.median}
        print(f"instances {k}: {wall.median:.2f} ms, rebuild {rebuild.median:.2f} ms", flush=True)
    table.notes.append("rebuild: the Mesh node's CPU time when its translate spread changes (validation of the "
                       "pin values is not included: it happens in set())")
    return table, curves


def noisy_sphere_glb(path: Path, triangles: int) -> int:
    """A GLB of about ``triangles`` triangles without normals (an icosphere, displaced)."""
    import trimesh
    level = 0
    while 20 * 4 ** (level + 1) <= triangles:
        level += 1
    mesh = trimesh.creation.icosphere(subdivisions=level)
    rng = np.random.default_rng(0)
    mesh.vertices *= 1 + 0.02 * rng.standard_normal((len(mesh.vertices), 1))
    extra = triangles - len(mesh.faces)
    if extra > 0:  # top up with a grid so the count is close to what was asked
        side = max(1, int(np.sqrt(extra / 2)))
        g = np.linspace(-1, 1, side + 1)
        gx, gz = np.meshgrid(g, g)
        verts = np.c_[gx.ravel(), np.full(gx.size, -1.2), gz.ravel()]
        idx = np.arange((side + 1) ** 2).reshape(side + 1, side + 1)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
        faces = np.r_[np.c_[a, c, b], np.c_[b, c, d]]
        grid_mesh = trimesh.Trimesh(verts, faces, process=False)
        mesh = trimesh.util.concatenate([mesh, grid_mesh])
    scene = trimesh.Scene(mesh)
    data = scene.export(file_type="glb", include_normals=False)
    path.write_bytes(data)
    return len(mesh.faces)


def mesh_patch(glb: Path, size) -> str:
    return json.dumps({"mre": 1, "settings": {"size": list(size)},
                       "nodes": {"cam": {"type": "Camera", "position": [2.5, 1.5, 3.0], "target": [0, 0, 0]},
                                 "mesh": {"type": "Mesh", "file": str(glb)}, "sun": {"type": "DirectionalLight"},
                                 "front": {"type": "FillFront"}},
                       "links": ["mesh.scene -> front.scene", "cam.camera -> front.camera", "sun.light -> front.light"],
                       "outputs": {"color": "front.color"}})


def run_render(patch: Path, out: Path, cache: Path) -> tuple[float, float, int]:
    """``mre render`` in a fresh process: (wall s, peak RSS GiB, exit code)."""
    code = ("import resource, sys, time; from mre_graph.cli import main; t = time.perf_counter(); "
            "rc = 0\ntry:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    rc = e.code or 0\n"
            # VmHWM: this process's own peak (ru_maxrss keeps the parent's across the spawn's exec)
            "hwm = [int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM')]\n"
            "print('WALL', time.perf_counter() - t, 'RSS', (hwm or [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss])[0])\n"
            "sys.exit(rc)")
    env = dict(os.environ, MRE_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, "render", str(patch), "-o", str(out)], env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rss = next((float(line.split()[3]) for line in done.stdout.splitlines() if line.startswith("WALL")), float("nan"))
    if done.returncode:
        print(done.stderr[-2000:])
    return wall, rss / 2 ** 20, done.returncode


def cached_load_seconds(glb: Path, cache: Path) -> float:
    """load_mesh_file of ``glb`` from the cache folder the renders filled, best of 3."""
    from mre_graph.render.mesh_files import load_mesh_file
    saved = os.environ.get("MRE_CACHE_DIR")
    os.environ["MRE_CACHE_DIR"] = str(cache)
    try:
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            load_mesh_file(glb)
            times.append(time.perf_counter() - t0)
        return min(times)
    finally:
        if saved is None:
            os.environ.pop("MRE_CACHE_DIR")
        else:
            os.environ["MRE_CACHE_DIR"] = saved


def bench_triangles(counts, size) -> tuple[Table, dict]:
    table = Table("One mesh file (GLB without normals) rendered once by a fresh `mre render`",
                  ["triangles", "file MB", "first render s", "peak GiB", "cached render s", "cached peak GiB",
                   "cached load s", "exit"])
    curves = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for t in counts:
            glb = tmp / f"mesh{t}.glb"
            faces = noisy_sphere_glb(glb, t)
            patch = tmp / f"mesh{t}.yaml"
            patch.write_text(mesh_patch(glb, size))
            cache = tmp / f"cache{t}"
            first = run_render(patch, tmp / f"m{t}.png", cache)
            again = run_render(patch, tmp / f"m{t}b.png", cache)
            table.add(faces, glb.stat().st_size / 1e6, first[0], first[1], again[0], again[1],
                      cached_load_seconds(glb, cache), first[2] or again[2])  # a signal's exit is negative
            curves[faces] = {"first": first[0], "cached": again[0], "peak": first[1]}
            print(f"triangles {faces}: {first[0]:.2f} s, {first[1]:.2f} GiB; cached {again[0]:.2f} s", flush=True)
    table.notes.append("wall time of the whole process (interpreter start, imports, GL context, load, draw, PNG); "
                       "peak = the process's maximum resident set")
    table.notes.append("cached: a second process with the same cache folder (MRE_CACHE_DIR), the mesh prepared once; "
                       "cached load: load_mesh_file alone from that cache (in this process, best of 3)")
    return table, curves


def plot(curves: dict, path: Path) -> Path | None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return None
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    objects = curves.get("objects", {})
    for shadow, style in (("none", "o-"), ("sun", "s-"), ("point", "^-")):
        pts = sorted((n, v["wall"]) for (s, n), v in objects.items() if s == shadow)
        if pts:
            axes[0].plot(*zip(*pts), style, label=f"MRE, {shadow} shadow")
    plain = sorted((n, v["plain"]) for (s, n), v in objects.items() if s == "none" and v["plain"])
    if plain:
        axes[0].plot(*zip(*plain), "k--", label="plain moderngl loop")
    axes[0].set(xscale="log", yscale="log", xlabel="objects", ylabel="camera-only frame, ms", title="objects")
    inst = sorted(curves.get("instances", {}).items())
    if inst:
        axes[1].plot([k for k, _ in inst], [v["wall"] for _, v in inst], "o-", label="camera-only frame")
        axes[1].plot([k for k, _ in inst], [v["rebuild"] for _, v in inst], "s-", label="rebuild (Mesh node)")
    axes[1].set(xscale="log", yscale="log", xlabel="instances of one box", ylabel="ms", title="instances")
    tri = sorted(curves.get("triangles", {}).items())
    if tri:
        axes[2].plot([k for k, _ in tri], [v["first"] for _, v in tri], "o-", label="first render, s")
        axes[2].plot([k for k, _ in tri], [v["cached"] for _, v in tri], "s-", label="cached, s")
        axes[2].plot([k for k, _ in tri], [v["peak"] for _, v in tri], "^-", label="peak GiB")
    axes[2].set(xscale="log", yscale="log", xlabel="triangles", title="one mesh file, fresh process")
    for ax in axes:
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return path


def ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="1,10,100,1000,4000,10000")
    ap.add_argument("--instances", default="1,100,10000,100000")
    ap.add_argument("--triangles", default="10000,100000,1000000,1300000")
    ap.add_argument("--size", default="160x90")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    tables, curves = [], {}
    if args.objects:
        objects, lights, curves["objects"] = bench_objects(ints(args.objects), size, args.repeats)
        tables += [objects, lights]
    if args.instances:
        table, curves["instances"] = bench_instances(ints(args.instances), size, args.repeats)
        tables.append(table)
    if args.triangles:
        table, curves["triangles"] = bench_triangles(ints(args.triangles), size)
        tables.append(table)
    from mre_graph.session import get_gpu
    info = machine_info(get_gpu())
    name = f"scale-{machine_tag(info)}"
    write_report(name, tables, info, args.out)
    plot(curves, Path(args.out) / f"{name}.png")


if __name__ == "__main__":
    main()
