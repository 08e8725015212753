"""``mre graph``: a patch as a Graphviz graph."""
from __future__ import annotations

import sys

NAME = "graph"
HELP = "export a patch graph (.dot; .svg/.png with Graphviz)"
USES_GL = False


def configure(p) -> None:
    p.add_argument("patch")
    p.add_argument("-o", "--out", required=True)


def run(args) -> int:
    import networkx as nx

    from ..dot import write_graph
    from .validate import load_graph

    graph, _ = load_graph(args)
    demanded = set()
    for nid, _ in graph.outputs.values():
        demanded |= {nid} | nx.ancestors(graph.full, nid)
    write_graph(graph, args.out, demanded)
    print(f"mre: wrote {args.out}", file=sys.stderr)
    return 0
