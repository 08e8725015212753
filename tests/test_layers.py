"""The package's layers, read from the code: every import runs down (or sideways within a
layer), no import cycle, no module takes another's private name, the engine imports no node,
and nodes import only the public node API (``mre_graph`` and ``mre_graph.render``)."""
from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]

# Bottom to top; a module may import its own layer and those below. docs/layout.md draws it.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("errors", "yamldoc", "yamlblock", "yamlsrc", "cache", "files", "png", "imageio", "version", "checkout", "resources", "checks")),
    ("gl", ("gl",)),
    ("images", ("dump", "view", "image")),
    ("model", ("patch", "pins", "declared", "node", "context", "registry", "graph", "plan", "spreads", "validation", "edits", "patch_edits", "help", "materials",
               "schema", "dot")),
    ("render toolkit", ("render",)),
    ("engine", ("scheduler", "frames", "session", "benchmark")),
    ("output", ("output", "video")),
    ("front ends", ("live", "distributed")),
    ("cli", ("cli",)),
    ("public API", ("",)),  # the package itself: mre_graph/__init__.py
]
LAYER_OF = {part: i for i, (_, parts) in enumerate(LAYERS) for part in parts}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT / "mre_graph").with_suffix("")
    parts = [p for p in rel.parts if p != "__init__"]
    return ".".join(["mre_graph", *parts])


def imports_of(path: Path, name: str) -> list[tuple[str, str, int]]:
    """(module, imported name or "", line) for every import of mre_graph code in the file,
    function-level and type-only ones included."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found += [(target, a.name, node.lineno) for a in node.names if target.startswith("mre_graph")]
        elif isinstance(node, ast.Import):
            found += [(a.name, "", node.lineno) for a in node.names if a.name.startswith("mre_graph")]
    return found


def engine_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / "mre_graph").rglob("*.py"))}


MODULES = engine_modules()


def resolve(target: str, name: str) -> str:
    """The module an import reaches: ``from pkg import mod`` is the module, else the package."""
    return f"{target}.{name}" if f"{target}.{name}" in MODULES else target


def layer(module: str) -> int:
    parts = module.split(".")
    return LAYER_OF[parts[1] if len(parts) > 1 else ""]


def import_graph() -> nx.DiGraph:
    graph = nx.DiGraph()
    for name, path in MODULES.items():
        graph.add_node(name)
        for target, imported, line in imports_of(path, name):
            graph.add_edge(name, resolve(target, imported), line=line, name=imported)
    return graph


def test_every_engine_module_has_a_layer():
    assert [m for m in MODULES if (m.split(".") + [""])[1] not in LAYER_OF] == []


def test_imports_run_down_the_layers():
    upward = [f"{a} -> {b} (line {d['line']}): {LAYERS[layer(a)][0]} imports {LAYERS[layer(b)][0]}"
              for a, b, d in import_graph().edges(data=True) if b.startswith("mre_graph.nodes") or layer(b) > layer(a)]
    assert upward == []


def test_no_import_cycle():
    assert [" -> ".join(c) for c in nx.simple_cycles(import_graph())] == []


def test_no_module_imports_a_private_name_of_another():
    private = [f"{name}: {target}.{imported} (line {line})" for name, path in MODULES.items()
               for target, imported, line in imports_of(path, name)
               if imported.startswith("_") and imported != "__version__"]
    assert private == []


def test_the_engine_imports_no_node():
    assert [f"{a} -> {b}" for a, b in import_graph().edges if b.startswith("mre_graph.nodes")] == []


def _public(module: str) -> set[str]:
    import importlib
    return set(importlib.import_module(module).__all__)


@pytest.mark.parametrize("path", sorted((ROOT / "nodes").glob("*.py")), ids=lambda p: p.name)
def test_nodes_import_only_the_public_node_api(path):
    public = {"mre_graph": _public("mre_graph"), "mre_graph.render": _public("mre_graph.render")}
    name = f"mre_graph.nodes.{path.stem}"
    wrong = [f"line {line}: {target}" + (f".{imported}" if imported else "")
             for target, imported, line in imports_of(path, name)
             if target not in public or imported not in public[target]]
    assert wrong == []
