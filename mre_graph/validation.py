"""What ``mre validate`` finds in a built graph without GL: each node's literal values checked
by their pin types and by the node class (files exist, shader names resolve)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from .checks import CheckEnv, Finding
from .errors import Diagnostic
from .graph import GNode, Graph


def check_node(node: GNode, shader_dirs: Sequence[Path]) -> list[Diagnostic]:
    """The GL-free findings of one node's literal values (pins set in the patch), located."""
    env = CheckEnv(shader_dirs, node.base_dir)
    literal = {pin: spread for pin, spread in node.values.items() if pin in node.pin_locs}
    findings: list[Finding] = []
    for pin, spread in literal.items():
        decl = node.cls.pins.inputs[pin]
        for i, value in enumerate(spread):
            findings += [Finding(f.pin, f.message, (i,) + f.path, f.code) for f in decl.type.check(value, pin, env)]
    findings += node.cls.check(literal, env)
    return [Diagnostic(f.message, node.value_loc(f.pin, f.path), node=node.id, pin=f.pin, code=f.code)
            for f in findings]


def check_graph(graph: Graph, shader_dirs: Sequence[Path]) -> list[Diagnostic]:
    """Every GL-free finding of the graph's nodes, in node order."""
    return [d for node in graph.nodes.values() for d in check_node(node, shader_dirs)]
