"""Validating and loading large patches: a Scene node of N inline objects (mixed primitives with
translate / rotate / scale spreads of three
instances, colour and material pins), written in block style, one key or number a line (5000
objects: about 325k lines).

    python benchmarks/bench_validate.py [--objects 100,1000,5000] [--repeats 7]

Times `mre validate` (process start to exit) and `Session.open` (load, validate and prepare the
graph, in a process with the GL context already made: no rendering).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from mre_graph.benchmark import Samples, Table, machine_info, machine_tag, measure, write_report

PRIMITIVES = ("box", "sphere", "cylinder", "torus", "capsule", "plane")


def _vector(key: str, values) -> list[str]:
    return [f"          {key}:"] + [f"            - {v}" for v in values]


def _spread(key: str, vectors) -> list[str]:
    """A spread of vectors (one per instance) in block style: ``- - x`` then ``  - y``, ``  - z``."""
    lines = [f"          {key}:"]
    for vector in vectors:
        lines += [f"            - - {vector[0]}"] + [f"              - {v}" for v in vector[1:]]
    return lines


def object_lines(i: int) -> list[str]:
    """Object ``i`` of the large patch, one key or number a line (65 lines)."""
    kind = PRIMITIVES[i % len(PRIMITIVES)]
    lines = [f"        - name: obj{i}", f"          primitive: {kind}"]
    x, z = i % 100 * 0.5, (i // 100) % 50 * 0.5
    lines += _spread("translate", ((x, 0, z), (x, 1.5, z), (x, 3, z)))  # three instances
    lines += _spread("rotate", ((i % 360, (i * 7) % 360, 0), (0, i % 90, 0), (0, 0, i % 45)))
    lines += _spread("scale", ((0.25, 0.25 + i % 3 * 0.125, 0.25), (0.2, 0.2, 0.2), (0.1, 0.1, 0.1)))
    lines += _vector("size", (1, 1, 1))
    lines += _vector("color", (round(i % 10 / 10, 2), 0.5, round(1 - i % 7 / 7, 3)))
    lines += _vector("specular", (0.2, 0.2, 0.2, 1))
    lines += _vector("tex_scale", (1, 1))
    lines += _vector("tex_offset", (0, 0))
    lines += [f"          radius: {0.3 + i % 5 * 0.05:.2f}", "          height: 1.0", "          tube: 0.1",
              f"          segments: {8 + i % 4 * 4}", "          crease: 30.0", "          power: 20",
              "          gi: 1.0", "          tex_rotate: 0", "          cull: back",
              f"          double_sided: {'true' if i % 2 else 'false'}", "          shader: ''"]
    return lines


def large_patch(n: int) -> str:
    """A patch whose Scene node holds ``n`` objects (the objects start at line 12)."""
    head = ["mre: 1", "settings:", "  size:", "    - 64", "    - 64", "nodes:", "  cam:", "    type: Camera",
            "  scene:", "    type: Scene", "    objects:"]
    body = [line for i in range(n) for line in object_lines(i)]
    tail = ["  sun:", "    type: DirectionalLight", "  fill:", "    type: FillFront", "links:",
            "  - scene.scene -> fill.scene", "  - cam.camera -> fill.camera", "  - sun.light -> fill.light",
            "outputs:", "  image: fill.color", ""]
    return "\n".join(head + body + tail)


LOAD = r"""
import sys, time
from mre_graph.session import Session, get_gpu
gpu = get_gpu()
t0 = time.perf_counter()
Session.open(sys.argv[1]).close()
print((time.perf_counter() - t0) * 1e3)
"""

# Where `mre validate`'s time goes, phase by phase in one process as the command runs them
# (mre_graph/cli/validate.py): the imports and the node registry, reading the YAML with its
# source marks, building the graph (expansion and every pin's value checked), the GL-free checks.
PHASES = r"""
import sys, time
t0 = time.perf_counter()
from mre_graph.cli.validate import check_without_gl
from mre_graph.graph import build_graph
from mre_graph.patch import load_patch_file
from mre_graph.registry import build_registry
registry = build_registry([])
t1 = time.perf_counter()
patch = load_patch_file(sys.argv[1])
t2 = time.perf_counter()
graph = build_graph(patch, registry)
t3 = time.perf_counter()
check_without_gl(graph, registry)
t4 = time.perf_counter()
print(*((b - a) * 1e3 for a, b in ((t0, t1), (t1, t2), (t2, t3), (t3, t4))))
"""
PHASE_NAMES = ("imports and the node registry", "YAML read with source marks", "graph built, pin values checked",
               "GL-free checks (files, shaders)")


def child_ms(code: str, patch: Path, env: dict) -> list[float]:
    """The milliseconds a child Python process running ``code`` on ``patch`` prints."""
    out = subprocess.run([sys.executable, "-c", code, str(patch)], check=True, capture_output=True, text=True,
                         env=env).stdout
    return [float(x) for x in out.split()]


def phases(patch: Path, repeats: int, env: dict, warmup: int = 1) -> list[Samples]:
    """Each phase's time over ``repeats`` runs (after ``warmup`` runs, as :func:`measure` does)."""
    found = [Samples() for _ in PHASE_NAMES]
    runs: list[list[float]] = []
    measure(lambda: runs.append(child_ms(PHASES, patch, env)), repeats=repeats, warmup=warmup)
    for run in runs[warmup:]:
        for samples, ms in zip(found, run):
            samples.values.append(ms)
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", default="100,1000,5000")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    # As a user runs it: Python caches compiled modules (the warm-up run writes them), even where
    # the environment running the benchmark turned that off.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    mre = Path(sys.executable).parent / "mre"
    command = [str(mre)] if mre.exists() else [sys.executable, "-m", "mre_graph.cli"]
    table = Table(f"Validating and loading a Scene of N objects, median of {args.repeats} runs",
                  ["objects", "patch lines", "`mre validate` s", "fastest validate s", "load into a Session s"])
    counts = [int(x) for x in args.objects.split(",")]
    largest = max(counts)
    split = Table(f"Where `mre validate` spends its time, {largest} objects, one process, median of {args.repeats}",
                  ["phase", "median s", "min s", "max s"])
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            patch = Path(tmp) / f"scene{n}.yaml"
            text = large_patch(n)
            patch.write_text(text)
            validate = measure(lambda: subprocess.run(command + ["validate", str(patch)], check=True,
                                                      capture_output=True, env=env),
                               repeats=args.repeats, warmup=1)
            last: list[float] = []
            load = measure(lambda: last.append(child_ms(LOAD, patch, env)[-1]), repeats=args.repeats, warmup=1,
                           timer=lambda: last[-1])
            table.add(n, text.count("\n"), validate.median / 1e3, validate.min / 1e3, load.median / 1e3)
            if n == largest:
                for name, samples in zip(PHASE_NAMES, phases(patch, args.repeats, env)):
                    split.add(name, samples.median / 1e3, samples.min / 1e3, samples.max / 1e3)
    table.notes.append("fastest: the quickest of the runs (this shared machine's load moves the median by up to "
                       "a third between runs)")
    table.notes.append("`mre validate` includes process start and imports (Python's compiled-module cache "
                       "on, as for a user; a warm-up run fills it); the load column is "
                       "`Session.open` alone (parse, validate, build the graph; no rendering)")
    from mre_graph.session import get_gpu
    info = machine_info(get_gpu())
    split.notes.append("the phases as `mre validate` runs them (mre_graph/cli/validate.py), timed inside one "
                       "process; the rest of the command's time is Python's own start and printing")
    write_report(f"validate-{machine_tag(info)}", [table, split], info, args.out)


if __name__ == "__main__":
    main()
