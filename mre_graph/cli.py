"""The ``mre`` command: render, validate, nodes, graph, schema, bench."""
from __future__ import annotations

import argparse
import json
import re
import sys
import time
import traceback
from pathlib import Path
from typing import Sequence

from .errors import MreError
from .gl.context import BACKENDS, PASS_MODES
from .imageio import ImageError, WRITABLE, write_image
from .resources import default_patch


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"bad size '{text}': write WIDTHxHEIGHT, e.g. 640x360")
    w, h = int(match.group(1)), int(match.group(2))
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise argparse.ArgumentTypeError(f"bad size '{text}': width and height must be 1..16384")
    return w, h


def _frames(text: str) -> list[int]:
    match = re.fullmatch(r"\s*(\d+)\s*(?::\s*(\d+)\s*)?", text)
    if not match:
        raise argparse.ArgumentTypeError(f"bad frames '{text}': write N (frames 0..N-1) or A:B (A to B inclusive)")
    if match.group(2) is None:
        n = int(match.group(1))
        if n < 1:
            raise argparse.ArgumentTypeError("--frames N needs N >= 1")
        return list(range(n))
    a, b = int(match.group(1)), int(match.group(2))
    if b < a:
        raise argparse.ArgumentTypeError(f"bad frames '{text}': B must not be below A")
    return list(range(a, b + 1))


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 1, like every other user error
        raise MreError(f"{message} (see `{self.prog} --help`)")


def _common(p: argparse.ArgumentParser, gl: bool = True) -> None:
    p.add_argument("--plugins", action="append", default=[], metavar="DIR", help="folder of plugin nodes (repeatable)")
    if gl:
        p.add_argument("--backend", choices=BACKENDS, default="auto", help="OpenGL context backend (default: EGL)")
        p.add_argument("--pass-mode", choices=PASS_MODES, default="auto",
                       help="full-screen passes as compute or fragment shaders (auto: by device)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mre", description="Render and inspect MRE node patches.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("render", help="render a patch to PNG/EXR")
    r.add_argument("patch", nargs="?", help="patch file (default: the built-in mre.yaml)")
    r.add_argument("-o", "--out", help="output file (.png or .exr); sequences get _#### frame numbers")
    r.add_argument("--size", type=_size, help="render size WxH (overrides the patch)")
    r.add_argument("--set", action="append", default=[], metavar="NODE.PIN=VALUE", help="set a pin (YAML value)")
    r.add_argument("--output", action="append", default=[], metavar="NAME",
                   help="which patch output to write (repeatable; 'all' for every one; default: the first)")
    r.add_argument("--frames", type=_frames, help="N (0..N-1) or A:B (inclusive)")
    r.add_argument("--dump", metavar="DIR", help="write every evaluated texture and a contact sheet")
    r.add_argument("--stats", action="store_true", help="print one JSON line of stats per frame")
    r.add_argument("--profile", action="store_true", help="time each node on the GPU (slower)")
    _common(r)

    v = sub.add_parser("validate", help="check a patch without rendering")
    v.add_argument("patch")
    _common(v, gl=False)

    n = sub.add_parser("nodes", help="list node types, or show one node's help")
    n.add_argument("type", nargs="?")
    n.add_argument("--json", action="store_true")
    _common(n, gl=False)

    g = sub.add_parser("graph", help="export a patch graph (.dot; .svg/.png with Graphviz)")
    g.add_argument("patch")
    g.add_argument("-o", "--out", required=True)
    _common(g, gl=False)

    s = sub.add_parser("schema", help="print the JSON Schema of the patch format")
    s.add_argument("-o", "--out")
    _common(s, gl=False)

    b = sub.add_parser("bench", help="time each node of a patch (all nodes dirty every frame)")
    b.add_argument("patch", nargs="?")
    b.add_argument("--size", type=_size, action="append", default=[], help="WxH (repeatable)")
    b.add_argument("--frames", type=int, default=20, help="timed frames per size (default 20)")
    b.add_argument("--warmup", type=int, default=3, help="untimed frames first (default 3)")
    b.add_argument("--set", action="append", default=[], metavar="NODE.PIN=VALUE")
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.add_argument("-o", "--out", metavar="DIR", help="also write the report (.md and .json) into DIR")
    _common(b)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        args = build_parser().parse_args(argv)
        if args.command is None:
            build_parser().print_help()
            return 1
        return COMMANDS[args.command](args)
    except MreError as exc:
        if debug:
            traceback.print_exc()
        for d in exc.diagnostics:
            print(f"mre: error: {d}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mre: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line, the traceback on request
        if debug:
            traceback.print_exc()
        print(f"mre: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return 2


# -- render ------------------------------------------------------------------------------------------
def _open(args, size=None, profile=False):
    from .session import Session

    patch = args.patch or str(default_patch())
    session = Session.open(patch, size=size, plugins=args.plugins, backend=args.backend,
                           pass_mode=args.pass_mode, profile=profile)
    for assignment in args.set:
        session.set_from_text(assignment)
    return session


def _frame_path(out: Path, frame: int, sequence: bool) -> Path:
    name = out.name
    if "#" in name:
        return out.with_name(re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", name, count=1))
    if sequence:
        return out.with_name(f"{out.stem}_{frame:04d}{out.suffix}")
    return out


def _output_path(base: Path, name: str, several: bool) -> Path:
    return base.with_name(f"{base.stem}_{name}{base.suffix}") if several else base


def cmd_render(args) -> int:
    session = _open(args, size=args.size, profile=args.profile)
    names = session.outputs
    wanted = names if "all" in args.output else (args.output or names[:1])
    for name in wanted:
        if name not in names:
            raise MreError(f"the patch has no output '{name}' (outputs: {', '.join(names)})")
    patch_stem = Path(args.patch).stem if args.patch else "mre"
    out = Path(args.out) if args.out else Path(f"{patch_stem}.png")
    if out.suffix.lower() not in WRITABLE:
        raise MreError(f"-o {out}: cannot write '{out.suffix or 'no suffix'}' files; use .png or .exr")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise MreError(f"-o {out}: the folder {out.parent} does not exist")
    settings = session.graph.spec.settings
    frames = args.frames or list(range(settings.frames or 1))
    sequence = len(frames) > 1
    dump_root = Path(args.dump) if args.dump else None
    if dump_root:
        dump_root.mkdir(parents=True, exist_ok=True)
    progress = _Progress(len(frames)) if sequence and sys.stderr.isatty() else None
    for index, frame in enumerate(frames):
        dumper = None
        if dump_root:
            from .dump import Dumper
            folder = dump_root / f"{frame:04d}" if sequence else dump_root
            folder.mkdir(parents=True, exist_ok=True)
            dumper = session.scheduler.observer = Dumper(folder)
        result = session.images(wanted, frame)
        for name in wanted:
            _write_output(result[name], _frame_path(_output_path(out, name, len(wanted) > 1), frame, sequence), name)
        if dumper:
            dumper.contact_sheet()
        if args.stats:
            print(json.dumps(session.stats.to_dict()), flush=True)
        if progress:
            progress.step(index + 1)
    if progress:
        progress.done()
    return 0


def _write_output(spread: list, path: Path, name: str) -> None:
    from .session import Image

    if not spread:
        raise MreError(f"output '{name}' is an empty spread: nothing to write")
    for i, value in enumerate(spread):
        target = path if len(spread) == 1 else path.with_name(f"{path.stem}_{i}{path.suffix}")
        if not isinstance(value, Image):
            raise MreError(f"output '{name}' is a value ({value!r}), not a texture: nothing to write to {target}")
        try:
            write_image(target, value.pixels, encoding=value.encoding, half=value.format not in ("rgba32f", "rg32f", "r32f"))
        except (ImageError, OSError) as exc:
            raise MreError(f"cannot write {target}: {exc}") from None


class _Progress:
    def __init__(self, total: int):
        self.total = total
        self.start = time.perf_counter()

    def step(self, done: int) -> None:
        width = 30
        filled = int(width * done / self.total)
        rate = done / max(time.perf_counter() - self.start, 1e-9)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} frames {rate:.1f} fps")
        sys.stderr.flush()

    def done(self) -> None:
        sys.stderr.write("\n")


# -- validate / nodes / graph / schema -----------------------------------------------------------------
def _graph(args):
    from .graph import build_graph
    from .patch import load_patch_file
    from .registry import build_registry

    registry = build_registry(args.plugins)
    return build_graph(load_patch_file(args.patch), registry), registry


def cmd_validate(args) -> int:
    graph, _ = _graph(args)
    print(f"{args.patch}: ok ({len(graph.nodes)} nodes, outputs: {', '.join(graph.outputs)})")
    return 0


def cmd_nodes(args) -> int:
    from .registry import build_registry
    from .help import node_help, node_info

    registry = build_registry(args.plugins)
    if args.type:
        cls = registry.get(args.type)
        if cls is None:
            import difflib
            hint = difflib.get_close_matches(args.type, registry.names(), n=1)
            raise MreError(f"unknown node type '{args.type}'" + (f" (did you mean '{hint[0]}'?)" if hint else ""))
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


def cmd_graph(args) -> int:
    import networkx as nx

    from .dot import write_graph

    graph, _ = _graph(args)
    demanded = set()
    for nid, _ in graph.outputs.values():
        demanded |= {nid} | nx.ancestors(graph.full, nid)
    write_graph(graph, args.out, demanded)
    print(f"wrote {args.out}")
    return 0


def cmd_schema(args) -> int:
    from .registry import build_registry
    from .schema import patch_schema

    text = json.dumps(patch_schema(build_registry(args.plugins)), indent=2)
    if args.out:
        from .imageio import atomic_path
        with atomic_path(args.out) as tmp:
            tmp.write_text(text + "\n")
    else:
        print(text)
    return 0


def cmd_bench(args) -> int:
    from .bench import run_bench

    return run_bench(args, _open)


COMMANDS = {"render": cmd_render, "validate": cmd_validate, "nodes": cmd_nodes, "graph": cmd_graph,
            "schema": cmd_schema, "bench": cmd_bench}


if __name__ == "__main__":
    sys.exit(main())
