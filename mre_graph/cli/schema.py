"""``mre schema``: the JSON Schema of the patch format (for YAML editors)."""
from __future__ import annotations

import json

NAME = "schema"
HELP = "print the JSON Schema of the patch format"
USES_GL = False


def configure(p) -> None:
    p.add_argument("-o", "--out")
    p.add_argument("--builtin", action="store_true",
                   help="the built-in nodes only (the schema shipped with the patches), no installed plugins")


def run(args) -> int:
    from ..imageio import atomic_path
    from ..registry import build_registry
    from ..schema import patch_schema

    text = json.dumps(patch_schema(build_registry(args.plugins, installed=not args.builtin)), indent=2)
    if args.out:
        with atomic_path(args.out) as tmp:
            tmp.write_text(text + "\n")
    else:
        print(text)
    return 0
