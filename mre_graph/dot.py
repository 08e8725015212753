"""Graphviz export of a patch: nodes as records with their pins, modules as clusters."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from .errors import MreError
from .graph import Graph
from .imageio import atomic_path


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _esc(text: str) -> str:
    return "".join("\\" + c if c in "{}|<>\"" else c for c in text)


def to_dot(graph: Graph, demanded: set[str] | None = None) -> str:
    """DOT text; nodes outside ``demanded`` (not needed by any output) are drawn grey."""
    lines = ["digraph patch {", "  rankdir=LR;", '  node [shape=record, fontname="Helvetica", fontsize=10];',
             '  edge [fontname="Helvetica", fontsize=9];']
    clusters: dict[str, list[str]] = {}
    for nid in graph.nodes:
        clusters.setdefault(nid.rpartition("/")[0], []).append(nid)

    def node_line(nid: str) -> str:
        node = graph.nodes[nid]
        ins = "|".join(f"<i_{p}> {_esc(p)}" for p in node.cls.pins.inputs)
        outs = "|".join(f"<o_{p}> {_esc(p)}" for p in node.cls.pins.outputs)
        label = f"{{{{{ins}}}|{_esc(nid.rpartition('/')[2])}\\n{_esc(node.cls.type_name)}|{{{outs}}}}}"
        style = ', color=gray60, fontcolor=gray50' if demanded is not None and nid not in demanded else ""
        return f"  {_q(nid)} [label={_q(label)}{style}];"

    for prefix, members in sorted(clusters.items()):
        if prefix:
            lines.append(f"  subgraph {_q('cluster_' + prefix)} {{ label={_q(prefix)}; style=rounded;")
        lines += [node_line(n) for n in members]
        if prefix:
            lines.append("  }")
    for nid, node in graph.nodes.items():
        for pin, (src, src_pin) in node.sources.items():
            style = " [style=dashed, label=\"next frame\"]" if pin in node.cls.delayed_inputs else ""
            lines.append(f"  {_q(src)}:o_{src_pin} -> {_q(nid)}:i_{pin}{style};")
    for name, (nid, pin) in graph.outputs.items():
        lines.append(f"  {_q('output:' + name)} [shape=doubleoctagon, label={_q(name)}];")
        lines.append(f"  {_q(nid)}:o_{pin} -> {_q('output:' + name)};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_graph(graph: Graph, path: str | Path, demanded: set[str] | None = None) -> None:
    """Write .dot, or .svg/.png/.pdf through Graphviz's ``dot`` when it is installed."""
    path = Path(path)
    text = to_dot(graph, demanded)
    fmt = path.suffix.lower().lstrip(".")
    if fmt in ("dot", "gv"):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
        return
    if fmt not in ("svg", "png", "pdf"):
        raise MreError(f"cannot write a graph as '.{fmt}': use .dot, .svg, .png or .pdf")
    dot = shutil.which("dot")
    if dot is None:
        raise MreError(f"writing .{fmt} needs Graphviz's 'dot' program, which is not installed; "
                       "write a .dot file instead")
    with atomic_path(path) as tmp:
        result = subprocess.run([dot, f"-T{fmt}", "-o", str(tmp)], input=text.encode(), capture_output=True)
        if result.returncode != 0:
            raise MreError(f"dot failed: {result.stderr.decode(errors='replace').strip()}")
