"""Fog time per technique, against the same shader run by plain moderngl.

    python benchmarks/bench_fog.py [--sizes 480x270,1920x1080] [--repeats 15] [--out DIR]

The demo scene's G-buffer (FillFront colour + position) is rendered once; then the Fog
node is re-run alone (timed as the scheduler times nodes: timer queries on GPUs, wall
clock after glFinish on llvmpipe) in turn with the same fog.glsl run by a plain moderngl
script on copies of the same buffers (benchmarks/plain_moderngl.py), in the pass mode
the engine picks. Both results are compared pixel for pixel.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from plain_moderngl import PlainPass, texture, timer  # noqa: E402
from test_fog import PINS, demo_patch  # noqa: E402  (the scene the tests check)

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, write_report  # noqa: E402
from mre_graph.nodes.fog import Fog, _camera_uniforms, _sun_uniforms  # noqa: E402
from mre_graph.session import Session  # noqa: E402


def interleaved(session: Session, plain_run, repeats: int) -> tuple[Samples, Samples, np.ndarray]:
    """Node and plain runs taken in turn (a busy machine slows both alike)."""
    node, plain = Samples(), Samples()
    for i in range(repeats + 2):
        session.invalidate("fog")
        image = session.render("image")
        t = plain_run()
        if i >= 2:
            node.values.append(session.stats.times_ms["fog"])
            plain.values.append(t)
    return node, plain, image


def plain_runner(session: Session, technique: str, color: np.ndarray, position: np.ndarray):
    """(time one run in ms, read the result, release) for fog.glsl through plain moderngl."""
    gpu = session.gpu
    ctx = gpu.ctx
    h, w = color.shape[:2]
    pins = {k: v for k, v in (p.split(":") for p in PINS[technique].replace(" ", "").split(","))}
    pins = {k: float(v) for k, v in pins.items()}
    cam = session.value("cam.camera")[0]
    sun = session.value("sun.light")[0]
    uniforms = {"density": pins["density"], "fogColor": (0.5, 0.55, 0.6), "start": pins.get("start", 0.0),
                "maxOpacity": pins.get("max_opacity", 1.0), "fogBackground": 1,
                "falloff": pins.get("height_falloff", 0.5), "sunPower": pins.get("sun_power", 8.0)}
    uniforms.update(_camera_uniforms(cam, w / h, pins.get("height_base", 0.0)))
    uniforms.update(_sun_uniforms(None, cam, sun, None, None, pins.get("sun_strength", 1.0)))
    colors = texture(ctx, (w, h), 4, "f2", data=color)
    positions = texture(ctx, (w, h), 4, "f4", data=position)
    out = texture(ctx, (w, h), 4, "f2")
    fog = PlainPass(ctx, "fog.glsl", 1, session.pass_mode, {"FOG_TECHNIQUE": Fog.technique.index(technique)}, ["rgba16f"])
    time_it = timer(ctx, gpu.timer_kind == "gpu-query")

    def run() -> float:
        return time_it(lambda: fog.run([out], {"colors": colors, "positions": positions}, uniforms))

    def read() -> np.ndarray:
        return np.frombuffer(out.read(), np.float16).reshape(h, w, 4)[::-1].astype(np.float32)

    def release() -> None:
        for obj in (colors, positions, out):
            obj.release()
    return run, read, release


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="480x270,1920x1080")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args()
    table = None
    session = None
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        for technique in PINS:
            session = Session.from_text(demo_patch(technique, PINS[technique], size=(w, h)), base_dir=HERE,
                                        profile=True)
            if table is None:
                table = Table(f"Fog on the demo scene's G-buffer, median of {args.repeats} "
                              f"({session.pass_mode} passes, timing: {session.gpu.timer_kind})",
                              ["size", "technique", "Fog node ms", "plain moderngl ms", "node / plain",
                               "max |node - plain|"])
            buffers = session.render(["color", "position"])
            run, read, release = plain_runner(session, technique, buffers["color"], buffers["position"])
            node, plain, image = interleaved(session, run, args.repeats)
            plain_image = read()
            release()
            table.add(f"{w}x{h}", technique, node.median, plain.median, node.median / plain.median,
                      float(np.abs(image - plain_image).max()))
            info = machine_info(session.gpu)
            session.close()
    table.notes.append("node: the Fog node re-run alone (one pass: one read of colour + position, one write); "
                       "plain: the same fog.glsl through plain moderngl on the same buffers")
    write_report(f"fog-{machine_tag(info)}", [table], info, args.out)


if __name__ == "__main__":
    main()
