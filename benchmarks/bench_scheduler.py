"""Scheduler overhead per node: a 50-node patch of cheap nodes, fully cached vs fully dirty frames.

    python benchmarks/bench_scheduler.py [--nodes 50] [--frames 200]

Two patches: 50 CPU-only Math nodes (pure scheduler cost), and 50 Exposure
passes on a 1x1 texture (scheduler + minimal GL pass submission).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from mre_graph.benchmark import Table, machine_info, machine_tag, measure, write_report
from mre_graph.session import Session


def math_chain(n: int) -> str:
    nodes = ["  m0: {type: Math, a: 1, b: 1}"] + [f"  m{i}: {{type: Math, b: 1}}" for i in range(1, n)]
    links = [f"  - m{i - 1}.output -> m{i}.a" for i in range(1, n)]
    return "mre: 1\nnodes:\n" + "\n".join(nodes) + "\nlinks:\n" + "\n".join(links) + f"\noutputs: {{x: m{n - 1}.output}}\n"


def texture_chain(n: int) -> str:
    nodes = ["  p: {type: Pattern, kind: solid}"] + [f"  e{i}: {{type: Exposure, stops: 0}}" for i in range(n - 1)]
    links = ["  - p.output -> e0.input"] + [f"  - e{i - 1}.output -> e{i}.input" for i in range(1, n - 1)]
    return ("mre: 1\nsettings: {size: [1, 1]}\nnodes:\n" + "\n".join(nodes) + "\nlinks:\n" + "\n".join(links)
            + f"\noutputs: {{x: e{n - 2}.output}}\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--nodes", type=int, default=50)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    table = Table(f"Scheduler overhead, {args.nodes}-node patches, median of {args.frames} frames",
                  ["patch", "frame", "median ms/frame", "min ms/frame", "median us/node"])
    gpu = None
    for label, text in (("Math (CPU only)", math_chain(args.nodes)),
                        ("Exposure on 1x1 textures", texture_chain(args.nodes))):
        session = Session.from_text(text, base_dir=".")
        gpu = session.gpu
        session.render()
        assert len(session.graph.nodes) == args.nodes
        cached = measure(lambda: session.images(), repeats=args.frames, warmup=5)
        assert session.stats.ran == []

        def dirty():
            session.invalidate()
            session.images()
        dirty_samples = measure(dirty, repeats=args.frames, warmup=5, sync=gpu.finish)
        assert len(session.stats.ran) == args.nodes
        for name, samples in (("cached (nothing dirty)", cached), ("dirty (all re-run)", dirty_samples)):
            table.add(label, name, samples.median, samples.min, samples.median * 1e3 / args.nodes)
        session.close()
    table.notes.append("cached frame = plan lookup + dirty checks + output lookup; "
                       "dirty frame includes each node's evaluate (and, for Exposure, one GL pass each)")
    info = machine_info(gpu)
    write_report(f"scheduler-{machine_tag(info)}", [table], info, args.out)


if __name__ == "__main__":
    main()
