"""``mre watch``: keep a patch open, re-render what changed on every save, optionally serve a
live page of its buffers (:mod:`mre_graph.live`)."""
from __future__ import annotations

import argparse
import re
import signal
import sys
import threading
from pathlib import Path

from ..errors import Code, MreError, display_path
from ..imageio import WRITABLE
from .options import size

NAME = "watch"
HELP = "re-render a patch on every save of it, its modules, shaders and files; --serve shows it live"
DEFAULT_ADDRESS = "127.0.0.1:8040"
EXTRA = "pip install '.[serve]'"


def address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT``: a port alone binds the loopback address; IPv6 hosts go in brackets."""
    match = re.fullmatch(r"\s*(?:(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):)?(\d{1,5})\s*", text)
    if not match or int(match.group(2)) > 65535:
        raise argparse.ArgumentTypeError(f"bad address '{text}': write [HOST:]PORT, e.g. 8040 or 127.0.0.1:8040")
    host = (match.group(1) or "127.0.0.1").strip("[]")
    return host, int(match.group(2))


def configure(p) -> None:
    p.add_argument("patch", help="patch file to watch")
    p.add_argument("-o", "--out", help="output file rewritten on every render (.png or .exr; "
                                       "default: PATCH_STEM.png)")
    p.add_argument("--output", action="append", default=[], metavar="NAME",
                   help="which patch output to write and show (repeatable; 'all'; default: the first)")
    p.add_argument("--size", type=size, help="render size WxH (overrides the patch)")
    p.add_argument("--frame", type=int, default=0, help="the frame to render (default 0)")
    p.add_argument("--dump", metavar="DIR", help="keep every buffer the outputs need in DIR (EXR + PNG)")
    p.add_argument("--serve", nargs="?", const=DEFAULT_ADDRESS, type=address, metavar="[HOST:]PORT",
                   help=f"serve a live page of the buffers (default {DEFAULT_ADDRESS}; loopback unless a host "
                        f"is given; needs {EXTRA})")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="with --serve on a public address: a host name the page may be reached by, besides IP "
                        "addresses and this machine's own names (repeatable; others get 421, against DNS rebinding)")


def _require(modules: list[str], what: str) -> None:
    """A one-line error naming the modules that do not import and the README's install command."""
    import importlib
    missing = []
    for m in modules:
        try:
            importlib.import_module(m)
        except ImportError:  # absent, or installed but broken
            missing.append(m)
    if missing:
        raise MreError(f"{what} needs {', '.join(missing)}: {EXTRA} (from the MRE checkout)",
                       code=Code.MISSING_EXTRA)


def _options(args):
    from ..live.loop import WatchOptions

    patch = Path(args.patch)
    if not patch.is_file():
        raise MreError(f"{args.patch}: no such patch file", code=Code.FILE_NOT_FOUND)
    out = Path(args.out) if args.out else Path(f"{patch.stem}.png")
    if out.suffix.lower() not in WRITABLE:
        raise MreError(f"-o {out}: cannot write '{out.suffix or 'no suffix'}' files; use .png or .exr",
                       code=Code.BAD_ARGUMENT)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise MreError(f"-o {out}: the folder {out.parent} does not exist", code=Code.FILE_NOT_FOUND)
    if args.frame < 0:
        raise MreError("--frame must be 0 or more", code=Code.BAD_ARGUMENT)
    return WatchOptions(patch=patch, outputs=list(args.output), out=out,
                        dump=Path(args.dump) if args.dump else None, size=args.size, frame=args.frame,
                        backend=args.backend, pass_mode=args.pass_mode)


def run(args) -> int:
    from ..live.hosts import is_loopback

    if args.allow_host and (not args.serve or is_loopback(args.serve[0])):
        raise MreError("--allow-host names hosts for --serve on a public address (a loopback bind answers to "
                       "loopback names only)", code=Code.BAD_ARGUMENT)
    if args.serve:  # watching itself needs no extra: without watchfiles it polls (live.watcher)
        _require(["starlette", "uvicorn"], "mre watch --serve")
    from ..live.hub import Hub
    from ..live.loop import LivePatch
    from ..live.watcher import watch_loop
    from ..registry import build_registry

    options = _options(args)
    registry = build_registry(args.plugins)
    stop = threading.Event()
    hub = Hub()
    server = None
    if args.serve:
        from ..live.editor import Editor
        from ..live.server import LiveServer
        host, port = args.serve
        try:
            server = LiveServer(hub, host, port, allow_hosts=frozenset(args.allow_host),
                                editor=Editor(options.patch, list(args.plugins or [])))
        except OSError as exc:
            raise MreError(f"--serve {host}:{port}: cannot listen there: {exc.strerror or exc}",
                           code=Code.BAD_ARGUMENT) from None
    live = LivePatch(options, registry, publish=hub.publish if server else None, frames=hub.frames if server else None)
    previous = _on_signals(stop)
    try:
        if server:
            server.start()
            exposed = "" if is_loopback(server.host) else " (reachable from other machines)"
            _status(f"serving {server.url}{exposed}: the patch's buffers; its pins editable with this URL's token")
        live.update(reload=False)
        _status(f"watching {display_path(options.patch)} and {len(live.watched()) - 1} file(s) it uses; "
                f"writing {display_path(options.out)}; Ctrl-C stops")
        watch_loop(live, stop)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if server:
            server.stop()
        live.close()
        _status("stopped")
    return 0


def _status(line: str) -> None:
    print(f"mre: {line}", file=sys.stderr, flush=True)


def _on_signals(stop: threading.Event) -> dict:
    """Ctrl-C or SIGTERM ends the loop after the render in progress; a second one interrupts it."""
    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
    return {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
