"""The live page's web server (the ``serve`` extra: starlette on uvicorn, in a thread).

It serves the page (three files of package data, by fixed names), the latest
snapshot as JSON, server-sent events announcing each new one, and each buffer of the
snapshot as a PNG view, a thumbnail (the graph's previews) or raw float32 (one copy per buffer,
shared by every client).
A buffer is found by name in the snapshot (a dictionary look-up): nothing from a request
ever names a file. With an editor (:mod:`.editor`) it also gives the patch's source and
takes pin edits, which are written into the patch file in place; both need the run's token
(in the URL ``mre watch --serve`` prints), and writes an ``Origin`` of this server. Requests must name an allowed host (``Host:`` header), so that a web
page elsewhere cannot reach the server through DNS rebinding: a loopback name or address
when bound to loopback; bound to another address, also IP literals, this machine's own
names and those given with ``--allow-host``.

Under abuse it holds: a connection must send its request head within HEADER_TIMEOUT_S
(slow or idle clients are closed, never left to exhaust the file limit), at most
MAX_CONNECTIONS are open at once (the rest are refused with 503 and closed), a bad
request costs one log line, and stopping takes under half a second.
"""
from __future__ import annotations

import asyncio
import json
import socket
import threading
from importlib.resources import files

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response, StreamingResponse
from starlette.routing import Route

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from ..errors import Code, MreError
from .editor import MAX_BODY_BYTES as MAX_EDIT_BYTES, Editor
from .hosts import is_ip_literal, is_loopback, own_names
from .hub import Hub

KEEPALIVE_S = 15.0  # an event stream's keep-alive comment
HEADER_TIMEOUT_S = 10.0  # from connecting (or the last response) to a whole request head
IDLE_TIMEOUT_S = 5.0  # a kept-alive connection with no request
MAX_CONNECTIONS = 256  # well under the usual 1024 open files
MAX_HEAD_BYTES = 16 * 1024
SHUTDOWN_S = 0.3
MAX_FRAME = 10_000_000  # as the command line's frame ranges
PAGE_FILES = {"/": ("page.html", "text/html; charset=utf-8"),
              "/page.js": ("page.js", "text/javascript; charset=utf-8"),
              "/page.css": ("page.css", "text/css; charset=utf-8"),
              "/favicon.svg": ("favicon.svg", "image/svg+xml"),
              "/favicon.ico": ("favicon.svg", "image/svg+xml")}  # what browsers ask for unprompted
HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}
PAGE_POLICY = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; "
               "base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
def _request_host(scope) -> str:
    for key, value in scope.get("headers", ()):
        if key == b"host":
            text = value.decode("latin-1").strip()
            if text.startswith("["):
                return text[1:text.find("]")] if "]" in text else ""
            return text.rsplit(":", 1)[0] if text.count(":") == 1 else text
    return ""


class HostAllowList:
    """ASGI middleware: refuse requests whose Host header is not allowed (421). Loopback names and
    addresses always are; ``public`` adds IP literals (a DNS-rebinding page sends its own domain
    name, never an address) and the names in ``names``."""

    def __init__(self, app, public: bool = False, names: frozenset[str] = frozenset()):
        self.app, self.public, self.names = app, public, frozenset(n.lower().rstrip(".") for n in names)

    def allowed(self, host: str) -> bool:
        if is_loopback(host):
            return True
        return self.public and (is_ip_literal(host) or host.lower().rstrip(".") in self.names)

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http" and not self.allowed(_request_host(scope)):
            what = "a loopback host name" if not self.public else "its own names (see --allow-host)"
            response = Response(f"this server answers only to {what}\n", 421, media_type="text/plain",
                                headers=HEADERS)
            await response(scope, receive, send)
            return
        await self.app(scope, receive, send)


class GuardedH11(H11Protocol):
    """uvicorn's HTTP/1.1 protocol with a deadline for each request head and a connection cap."""

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._head_timer = None
        self._timed_cycle = None
        if len(self.connections) > MAX_CONNECTIONS:
            transport.write(b"HTTP/1.1 503 Service Unavailable\r\ncontent-length: 0\r\nconnection: close\r\n\r\n")
            transport.close()
            return
        self._arm_head_timer()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.cycle is not None and self.cycle is not self._timed_cycle:  # a whole head arrived
            self._timed_cycle = self.cycle
            self._cancel_head_timer()

    def send_400_response(self, msg: str) -> None:
        """A request that turned bad mid-way (a malformed chunked body): uvicorn answers 400 and
        closes; the application's own response to it is dropped (it would meet a closed stream
        and print a traceback), so the bad request costs uvicorn's one log line."""
        if self.cycle is not None and not self.cycle.response_complete:
            self.cycle.disconnected = True
            self.cycle.message_event.set()
        if self.conn.our_state in (h11.IDLE, h11.SEND_RESPONSE):
            super().send_400_response(msg)
        else:  # the application's response had begun: nothing more can be said on this stream
            self.transport.close()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_head_timer()  # the next request's head has its deadline too

    def connection_lost(self, exc) -> None:
        self._cancel_head_timer()
        super().connection_lost(exc)

    def _arm_head_timer(self) -> None:
        self._cancel_head_timer()
        self._head_timer = self.loop.call_later(HEADER_TIMEOUT_S, self._head_timeout)

    def _cancel_head_timer(self) -> None:
        if getattr(self, "_head_timer", None) is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timeout(self) -> None:
        self._head_timer = None
        if not self.transport.is_closing():
            self.transport.close()


def _origin_is_own(request: Request) -> bool:
    """A write's Origin must be this server itself (scheme, the Host it was addressed by, port)."""
    origin = request.headers.get("origin")
    host = request.headers.get("host")
    return bool(origin and host) and origin.rstrip("/") == f"{request.url.scheme}://{host}"


def make_app(hub: Hub, loopback_only: bool = True, allow_hosts: frozenset[str] = frozenset(),
             editor: "Editor | None" = None):
    """The ASGI application over a hub (``loopback_only``: the server is bound to loopback;
    ``allow_hosts``: host names a public bind answers to, besides this machine's own;
    ``editor``: the write path, :mod:`.editor`, behind its token and an Origin check)."""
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

    def png(made: str):
        """A handler serving one PNG a buffer makes (``view_png``, ``thumb_png``), made off the loop."""
        async def serve(request: Request) -> Response:
            buffer, missing = _buffer(request)
            if missing:
                return missing
            body = await asyncio.to_thread(getattr, buffer, made)
            return Response(body, media_type="image/png", headers=HEADERS)
        return serve

    view, thumb = png("view_png"), png("thumb_png")

    async def raw(request: Request) -> Response:
        buffer, missing = _buffer(request)
        if missing:
            return missing
        body = await asyncio.to_thread(lambda: buffer.raw_bytes)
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

    def refused(status: int, message: str) -> Response:
        return JSONResponse({"error": message}, status, headers=HEADERS)

    def _authorised(request: Request) -> Response | None:
        if editor is None:
            return refused(404, "this server has no editor")
        if not editor.authorised(request.query_params.get("token") or request.headers.get("x-mre-token")):
            return refused(403, "a write needs the token of the URL mre watch printed")
        return None

    def reader(method: str):
        async def read(request: Request) -> Response:
            denied = _authorised(request)
            if denied:
                return denied
            module = request.query_params.get("module") if method == "graph" else None
            if module is not None and len(module) > 512:
                return refused(400, "a module path is at most 512 characters")
            call = (lambda: editor.graph(module)) if module else getattr(editor, method)
            try:
                return JSONResponse(await asyncio.to_thread(call), headers=HEADERS)
            except MreError as exc:  # the file does not parse now (or names no module): the page says so
                return JSONResponse({"error": str(exc)}, 409, headers=HEADERS)
        return read

    def _write_refused(request: Request, what: str, max_bytes: int, limit) -> Response | None:
        """Why a request that changes something is refused (None: it is not): the token, an Origin
        of this server, a small body, the rate limit."""
        denied = _authorised(request)
        if denied:
            return denied
        if not _origin_is_own(request):
            return refused(403, f"{what} must come from this server's own page (Origin)")
        length = request.headers.get("content-length")
        if length is None or not length.isdigit() or int(length) > max_bytes:
            return refused(413, f"{what} is a JSON body of at most {max_bytes} bytes")
        if not limit.take():
            return refused(429, f"too many: {what} at most {limit.rate:g} a second; slow down")
        return None

    async def set_frame(request: Request) -> Response:
        """The time controls: render frame N next ({"frame": N}); behind the token and Origin, as edits."""
        denied = _write_refused(request, "a frame request", 256, editor.frames) if editor else _authorised(request)
        if denied:
            return denied
        try:
            frame = json.loads(await request.body())["frame"]
        except (ValueError, KeyError, TypeError):
            frame = None
        if type(frame) is not int or not 0 <= frame <= MAX_FRAME:
            return refused(400, f'a frame request is {{"frame": N}}, N a whole number from 0 to {MAX_FRAME}')
        hub.frames.ask(frame)
        return JSONResponse({"ok": True, "frame": frame}, 202, headers=HEADERS)

    async def _json_body(request: Request, what: str, max_bytes: int) -> tuple[dict | None, Response | None]:
        denied = _write_refused(request, what, max_bytes, editor.frames) if editor else _authorised(request)
        if denied:
            return None, denied
        try:
            body = json.loads(await request.body())
        except ValueError:
            body = None
        return (body, None) if isinstance(body, dict) else (None, refused(400, f"{what} is a JSON object"))

    async def play(request: Request) -> Response:
        """Realtime play on or off ({"on": true}): frame after frame as fast as the loop renders."""
        body, denied = await _json_body(request, "a play request", 256)
        if denied:
            return denied
        if type(body.get("on")) is not bool:
            return refused(400, 'a play request is {"on": true} or {"on": false}')
        hub.frames.play(body["on"])
        return JSONResponse({"ok": True, "on": body["on"]}, 202, headers=HEADERS)

    async def hold(request: Request) -> Response:
        """A pin value for the render only ({"node", "pin", "value"}: a camera orbited in the view),
        not written into the patch (the page writes it with /api/pin on release)."""
        body, denied = await _json_body(request, "a held value", MAX_EDIT_BYTES)
        if denied:
            return denied
        node, pin = body.get("node"), body.get("pin")
        if not isinstance(node, str) or not isinstance(pin, str) or "value" not in body:
            return refused(400, 'a held value is {"node": ..., "pin": ..., "value": ...}')
        hub.frames.hold(node, pin, body["value"])
        return JSONResponse({"ok": True}, 202, headers=HEADERS)

    async def set_pin(request: Request) -> Response:
        denied = _write_refused(request, "an edit", MAX_EDIT_BYTES, editor.writes) if editor else _authorised(request)
        if denied:
            return denied
        try:
            body = json.loads(await request.body())
            node, pin, value, base = body["node"], body["pin"], body["value"], body.get("base")
        except (ValueError, KeyError, TypeError):
            return refused(400, 'an edit is {"node": ..., "pin": ..., "value": ..., "base": sha256}')
        return await _written(lambda: editor.set_pin(node, pin, value, base))

    async def edit(request: Request) -> Response:
        """Patching: {"op": add_node | remove_node | rename_node | add_link | remove_link, its
        fields, "base": sha256}; refused as a pin edit is (token, Origin, size, rate, validation)."""
        denied = _write_refused(request, "an edit", MAX_EDIT_BYTES, editor.writes) if editor else _authorised(request)
        if denied:
            return denied
        try:
            body = json.loads(await request.body())
            op, base = body["op"], body.get("base")
            fields = {k: v for k, v in body.items() if k not in ("op", "base")}
        except (ValueError, KeyError, TypeError, AttributeError):
            return refused(400, 'an edit is {"op": ..., its fields..., "base": sha256}')
        return await _written(lambda: editor.edit(op, fields, base))

    async def _written(call) -> Response:
        """The answer to a write: its result, or the engine's refusal (409 for a conflict)."""
        try:
            result = await asyncio.to_thread(call)
        except MreError as exc:
            status = 409 if exc.diagnostics[0].code == Code.EDIT_CONFLICT else 400
            return JSONResponse({"error": str(exc), "problems": [d.to_dict() for d in exc.diagnostics]}, status,
                                headers=HEADERS)
        except OSError as exc:
            return refused(500, f"cannot write the patch: {exc.strerror or exc}")
        hub.frames.look_now()  # the render loop picks the edit up now, not when the watcher reports it
        return JSONResponse(result, headers=HEADERS)

    routes = [Route(path, page) for path in PAGE_FILES]
    routes += [Route(f"/api/{name}", reader(name)) for name in ("source", "pins", "graph", "types")]
    routes += [Route("/api/pin", set_pin, methods=["POST"]), Route("/api/frame", set_frame, methods=["POST"]),
               Route("/api/edit", edit, methods=["POST"]), Route("/api/play", play, methods=["POST"]),
               Route("/api/hold", hold, methods=["POST"])]
    routes += [Route("/api/state", state), Route("/api/buffer.png", view), Route("/api/thumb.png", thumb),
               Route("/api/buffer.f32", raw),
               Route("/events", events)]
    app = Starlette(routes=routes)
    return HostAllowList(app, public=not loopback_only, names=frozenset() if loopback_only else own_names() | allow_hosts)


def _event(hub: Hub) -> str:
    return f"event: state\ndata: {json.dumps(hub.snapshot.to_dict(), separators=(',', ':'))}\n\n"


class LiveServer:
    """uvicorn serving :func:`make_app` on its own thread and event loop."""

    def __init__(self, hub: Hub, host: str, port: int, allow_hosts: frozenset[str] = frozenset(),
                 editor: Editor | None = None):
        import uvicorn

        self.hub = hub
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.socket = socket.create_server((host, port), family=family)  # OSError: in use, not allowed
        self.host = host
        self.port = self.socket.getsockname()[1]
        self.editor = editor
        config = uvicorn.Config(make_app(hub, loopback_only=is_loopback(host), allow_hosts=frozenset(allow_hosts),
                                         editor=editor),
                                log_level="warning", access_log=False, lifespan="off", http=GuardedH11,
                                timeout_keep_alive=IDLE_TIMEOUT_S, timeout_graceful_shutdown=SHUTDOWN_S,
                                h11_max_incomplete_event_size=MAX_HEAD_BYTES)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.socket]},
                                       name="mre-live-server", daemon=True)

    @property
    def url(self) -> str:
        """The page's address; with an editor, carrying its token (writes need it)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + (f"?token={self.editor.token}" if self.editor else "")

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        """Stop within SHUTDOWN_S (and the loop's last turn): event streams end, downloads in
        flight are cut."""
        self.hub.close()
        self.server.should_exit = True
        if self.thread.is_alive():
            self.thread.join(timeout=5)
        self.socket.close()
