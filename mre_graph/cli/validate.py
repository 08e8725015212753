"""``mre validate``: check a patch (types, links, values, the files and shaders it names) without
rendering."""
from __future__ import annotations

import json

from ..errors import MreError, PatchError

NAME = "validate"
HELP = "check a patch without rendering"
USES_GL = False


def configure(p) -> None:
    p.add_argument("patch")
    p.add_argument("--json", action="store_true",
                   help="print {ok, problems: [{code, message, file, line, column, node, pin}]}")


def load_graph(args):
    from ..graph import build_graph
    from ..patch import load_patch_file
    from ..registry import build_registry

    registry = build_registry(args.plugins)
    return build_graph(load_patch_file(args.patch), registry), registry


def check_without_gl(graph, registry) -> None:
    """Raise PatchError with every GL-free finding: missing files, unknown shaders."""
    from ..validation import check_graph

    problems = check_graph(graph, registry.shader_dirs)
    if problems:
        raise PatchError(*problems)


def run(args) -> int:
    try:
        graph, registry = load_graph(args)
        check_without_gl(graph, registry)
    except MreError as exc:
        if not args.json:
            raise
        print(json.dumps({"ok": False, "problems": [d.to_dict() for d in exc.diagnostics]}, indent=2))
        return 1
    if args.json:
        print(json.dumps({"ok": True, "nodes": len(graph.nodes), "outputs": list(graph.outputs), "problems": []},
                         indent=2))
    else:
        print(f"{args.patch}: ok ({len(graph.nodes)} nodes, outputs: {', '.join(graph.outputs)})")
    return 0
