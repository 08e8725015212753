"""``mre bench``: per-node times of a patch with every node dirty each frame, taken and
reported with the shared benchmark harness (:mod:`mre_graph.benchmark`)."""
from __future__ import annotations

import json
import sys

from ..benchmark import Samples, Table, machine_info, write_report
from .options import open_session, size as parse_size

NAME = "bench"
HELP = "time each node of a patch (all nodes dirty every frame)"


def configure(b) -> None:
    b.add_argument("patch", nargs="?")
    b.add_argument("--size", type=parse_size, action="append", default=[], help="WxH (repeatable)")
    b.add_argument("--frames", type=int, default=20, help="timed frames per size (default 20)")
    b.add_argument("--warmup", type=int, default=3, help="untimed frames first (default 3)")
    b.add_argument("--set", action="append", default=[], metavar="NODE.PIN=VALUE")
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.add_argument("-o", "--out", metavar="DIR", help="also write the report (.md and .json) into DIR")


def run(args) -> int:
    sizes = args.size or [None]
    with open_session(args, size=sizes[0], profile=True) as session:  # closed however it ends
        return _bench(args, sizes, session)


def _bench(args, sizes, session) -> int:
    info = machine_info(session.gpu)
    info["pass_mode"] = session.pass_mode
    tables, report = [], []
    for size in sizes:
        if size is not None:
            session.size = size
        per_node: dict[str, Samples] = {}
        per_node_cpu: dict[str, Samples] = {}
        totals, totals_cpu, peaks = Samples(), Samples(), []
        for i in range(args.warmup + args.frames):
            session.invalidate()
            session.images(None, frame=i)
            stats = session.stats
            if i < args.warmup:
                continue
            totals.values.append(sum(stats.times_ms.values()))
            totals_cpu.values.append(sum(stats.cpu_ms.values()))
            peaks.append(stats.texture_bytes["peak"])
            for nid, ms in stats.times_ms.items():
                per_node.setdefault(nid, Samples()).values.append(ms)
                per_node_cpu.setdefault(nid, Samples()).values.append(stats.cpu_ms.get(nid, float("nan")))
        w, h = session.size
        table = Table(f"{w}x{h}, {args.frames} frames after {args.warmup} warm-up, timing: {stats.timing}",
                      ["node", "type", "median ms", "min ms", "max ms", "spread", "CPU issue ms"])
        for nid, samples in per_node.items():
            table.add(nid, session.graph.nodes[nid].cls.type_name, samples.median, samples.min, samples.max,
                      samples.spread, per_node_cpu[nid].median)
        table.add("frame", "(sum of nodes)", totals.median, totals.min, totals.max, totals.spread, totals_cpu.median)
        table.notes.append(f"peak pooled texture bytes: {max(peaks)}")
        table.notes.append("median ms: each node's GPU time (timer queries; on software rasterisers wall clock to "
                           "glFinish); spread: (max - min) / median; CPU issue ms: the wall clock of its Python and "
                           "GL calls before any wait")
        tables.append(table)
        report.append({"size": [w, h], "nodes": {k: v.summary() for k, v in per_node.items()},
                       "nodes_cpu": {k: v.summary() for k, v in per_node_cpu.items()},
                       "frame": totals.summary(), "peak_texture_bytes": max(peaks), "timing": stats.timing})
    if args.json:
        print(json.dumps({"machine": info, "results": report}, indent=2))
    else:
        for t in tables:
            sys.stdout.write(t.markdown() + "\n")
    if args.out:
        write_report("bench", tables, info, args.out, quiet=True)
    return 0
