"""``mre nodes``: list node types and modules, or one's pins, docs and help patch."""
from __future__ import annotations

import json

from ..errors import Code, MreError, did_you_mean
from ..resources import resource_dir

NAME = "nodes"
HELP = "list node types and modules, or show one's help"
USES_GL = False


def configure(p) -> None:
    p.add_argument("type", nargs="?")
    p.add_argument("--json", action="store_true")


def run(args) -> int:
    from ..help import module_help, module_info, node_help, node_info
    from ..registry import build_registry

    registry = build_registry(args.plugins)
    modules = registry.modules()
    if args.type:
        cls = registry.get(args.type)
        if cls is not None:
            print(json.dumps(node_info(cls, registry), indent=2) if args.json else node_help(cls, registry))
            return 0
        if args.type in modules:
            info = module_info(args.type, modules[args.type], registry)
            print(json.dumps(info, indent=2) if args.json else module_help(info))
            return 0
        raise MreError(f"unknown node type '{args.type}'{did_you_mean(args.type, [*registry.names(), *modules])}",
                       code=Code.UNKNOWN_NODE_TYPE)
    if args.json:
        print(json.dumps([node_info(registry.types[n], registry) for n in registry.names()]
                         + [module_info(n, p, registry) for n, p in modules.items()], indent=2))
        return 0
    rows = [(registry.types[n].category, n, _from(registry.types[n].plugin) + registry.types[n].summary())
            for n in registry.names()]
    builtin = resource_dir("patches")
    rows += [("Modules", name, _from(None if path.is_relative_to(builtin) else f"{path.parent.name}/")
              + _first_sentence(module_info(name, path, registry)["doc"])) for name, path in modules.items()]
    width = max(len(n) for _, n, _ in rows)
    for category in sorted({c for c, _, _ in rows}, key=lambda c: (c == "Modules", c)):
        print(f"{category}:")
        for c, name, summary in rows:
            if c == category:
                print(f"  {name:<{width}}  {summary}")
    return 0


def _from(plugin: str | None) -> str:
    """The mark of a type a plugin brought: ``[plugin NAME] ``; nothing for built-in types."""
    return f"[plugin {plugin}] " if plugin else ""


def _first_sentence(text: str) -> str:
    text = " ".join(text.split())
    return text.split(". ")[0].rstrip(".") + "." if text else ""
