"""The live page's web server (the ``serve`` extra: starlette on uvicorn, in a thread).

It serves the page (three files of package data, by fixed names), the latest
snapshot as JSON, server-sent events announcing each new one, and each buffer of the
snapshot as a PNG view or as raw float32. A buffer is found by name in the snapshot
(a dictionary look-up): nothing from a request ever names a file. When bound to a
loopback address, requests must also name a loopback host (``Host:`` header), so
that a web page elsewhere cannot reach the server through DNS rebinding.
"""
from __future__ import annotations

import asyncio
import ipaddress
import json
import socket
import threading
from importlib.resources import files

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response, StreamingResponse
from starlette.routing import Route

from .hub import Hub

KEEPALIVE_S = 15.0
PAGE_FILES = {"/": ("page.html", "text/html; charset=utf-8"),
              "/page.js": ("page.js", "text/javascript; charset=utf-8"),
              "/page.css": ("page.css", "text/css; charset=utf-8"),
              "/favicon.svg": ("favicon.svg", "image/svg+xml"),
              "/favicon.ico": ("favicon.svg", "image/svg+xml")}  # what browsers ask for unprompted
HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}
PAGE_POLICY = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; "
               "base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
LOOPBACK_NAMES = {"localhost", "localhost."}


def is_loopback(host: str) -> bool:
    if host.strip("[]").lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _request_host(scope) -> str:
    for key, value in scope.get("headers", ()):
        if key == b"host":
            text = value.decode("latin-1").strip()
            if text.startswith("["):
                return text[1:text.find("]")] if "]" in text else ""
            return text.rsplit(":", 1)[0] if text.count(":") == 1 else text
    return ""


class LoopbackHostOnly:
    """ASGI middleware: refuse requests whose Host header is not a loopback name or address."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http" and not is_loopback(_request_host(scope)):
            response = Response("this server answers only to a loopback host name\n", 421,
                                media_type="text/plain", headers=HEADERS)
            await response(scope, receive, send)
            return
        await self.app(scope, receive, send)


def make_app(hub: Hub, loopback_only: bool = True):
    """The ASGI application over a hub."""
    pages = {route: (files(__package__).joinpath(name).read_bytes(), kind)
             for route, (name, kind) in PAGE_FILES.items()}

    async def page(request: Request) -> Response:
        body, kind = pages[request.url.path]
        headers = dict(HEADERS, **({"Content-Security-Policy": PAGE_POLICY} if kind.startswith("text/html") else {}))
        return Response(body, media_type=kind, headers=headers)

    async def state(request: Request) -> Response:
        snapshot = hub.snapshot
        return JSONResponse(snapshot.to_dict() if snapshot else None, headers=HEADERS)

    def _buffer(request: Request):
        snapshot = hub.snapshot
        name = request.query_params.get("name", "")
        buffer = snapshot.buffer(name) if snapshot else None
        if buffer is None:
            return None, JSONResponse({"error": "no such buffer in the current render"}, 404, headers=HEADERS)
        return buffer, None

    async def view(request: Request) -> Response:
        buffer, missing = _buffer(request)
        if missing:
            return missing
        body = await asyncio.to_thread(lambda: buffer.view_png)
        return Response(body, media_type="image/png", headers=HEADERS)

    async def raw(request: Request) -> Response:
        buffer, missing = _buffer(request)
        if missing:
            return missing
        body = await asyncio.to_thread(buffer.raw)
        return Response(body, media_type="application/octet-stream",
                        headers=dict(HEADERS, **{"X-MRE-Width": str(buffer.width), "X-MRE-Height": str(buffer.height),
                                                 "X-MRE-Channels": str(buffer.channels),
                                                 "X-MRE-Serial": str(buffer.serial)}))

    async def events(request: Request) -> Response:
        queue = hub.listen()

        async def stream():
            try:
                yield "retry: 1000\n\n"
                if hub.snapshot is not None:
                    yield _event(hub)
                while True:
                    try:
                        version = await asyncio.wait_for(queue.get(), KEEPALIVE_S)
                    except asyncio.TimeoutError:
                        yield ": keep-alive\n\n"
                        continue
                    if version is None:
                        return
                    yield _event(hub)
            finally:
                hub.unlisten(queue)

        return StreamingResponse(stream(), media_type="text/event-stream", headers=HEADERS)

    routes = [Route(path, page) for path in PAGE_FILES]
    routes += [Route("/api/state", state), Route("/api/buffer.png", view), Route("/api/buffer.f32", raw),
               Route("/events", events)]
    app = Starlette(routes=routes)
    return LoopbackHostOnly(app) if loopback_only else app


def _event(hub: Hub) -> str:
    return f"event: state\ndata: {json.dumps(hub.snapshot.to_dict(), separators=(',', ':'))}\n\n"


class LiveServer:
    """uvicorn serving :func:`make_app` on its own thread and event loop."""

    def __init__(self, hub: Hub, host: str, port: int):
        import uvicorn

        self.hub = hub
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.socket = socket.create_server((host, port), family=family)  # OSError: in use, not allowed
        self.host = host
        self.port = self.socket.getsockname()[1]
        config = uvicorn.Config(make_app(hub, loopback_only=is_loopback(host)), log_level="warning",
                                access_log=False, lifespan="off", timeout_graceful_shutdown=2)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.socket]},
                                       name="mre-live-server", daemon=True)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        self.hub.close()
        self.server.should_exit = True
        if self.thread.is_alive():
            self.thread.join(timeout=5)
        self.socket.close()
