"""``mre nodes``: list node types, or one node's pins and docs."""
from __future__ import annotations

import difflib
import json

from ..errors import MreError

NAME = "nodes"
HELP = "list node types, or show one node's help"
USES_GL = False


def configure(p) -> None:
    p.add_argument("type", nargs="?")
    p.add_argument("--json", action="store_true")


def run(args) -> int:
    from ..help import node_help, node_info
    from ..registry import build_registry

    registry = build_registry(args.plugins)
    if args.type:
        cls = registry.get(args.type)
        if cls is None:
            hint = difflib.get_close_matches(args.type, registry.names(), n=1)
            raise MreError(f"unknown node type '{args.type}'" + (f" (did you mean '{hint[0]}'?)" if hint else ""),
                           code="unknown-node-type")
        print(json.dumps(node_info(cls), indent=2) if args.json else node_help(cls))
        return 0
    if args.json:
        print(json.dumps([node_info(registry.types[n]) for n in registry.names()], indent=2))
        return 0
    rows = [(registry.types[n].category, n, registry.types[n].summary()) for n in registry.names()]
    width = max(len(n) for _, n, _ in rows)
    for category in sorted({c for c, _, _ in rows}):
        print(f"{category}:")
        for c, name, summary in rows:
            if c == category:
                print(f"  {name:<{width}}  {summary}")
    return 0
