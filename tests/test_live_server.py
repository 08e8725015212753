"""The live page's server under abuse: slow and idle clients are closed, connections are capped,
a bad request costs one log line, every client shares one copy of a buffer, and a public bind
answers only to the host names it knows. On loopback, bounded in count and time."""
from __future__ import annotations

import contextlib
import http.client
import logging
import socket
import time

import numpy as np
import pytest

pytest.importorskip("starlette", reason="mre watch --serve needs the serve extra")
pytest.importorskip("uvicorn", reason="mre watch --serve needs the serve extra")

from mre_graph.live import server as server_module  # noqa: E402
from mre_graph.live.buffers import Buffer  # noqa: E402
from mre_graph.live.hub import Hub, NodeTime, Snapshot  # noqa: E402


def started(server):
    """Start a server and wait until it listens."""
    server.start()
    deadline = time.monotonic() + 10
    while not server.server.started and time.monotonic() < deadline:
        time.sleep(0.01)
    return server


@pytest.fixture
def live(monkeypatch):
    """A server over one buffer, with short deadlines and a small connection cap."""
    monkeypatch.setattr(server_module, "HEADER_TIMEOUT_S", 0.5)
    monkeypatch.setattr(server_module, "MAX_CONNECTIONS", 20)
    hub = Hub()
    pixels = np.random.default_rng(1).random((64, 48, 4)).astype(np.float32)
    buffer = Buffer("a.output", "a", "output", pixels, "linear", "rgba16f")
    hub.publish(Snapshot(1, 1, "p.yaml", buffer.name, (buffer,), (NodeTime("a", True, 1.0),), 1.0))
    server = started(server_module.LiveServer(hub, "127.0.0.1", 0))
    yield server, buffer
    server.stop()
    assert not server.thread.is_alive()


def get(server, path: str) -> tuple[int, bytes]:
    with contextlib.closing(http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)) as connection:
        connection.request("GET", path)
        response = connection.getresponse()
        return response.status, response.read()


def closed_within(sock: socket.socket, seconds: float) -> bool:
    """Whether the server closes the connection (EOF, after whatever it still sends) within ``seconds``."""
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            sock.settimeout(max(0.01, deadline - time.monotonic()))
            if sock.recv(65536) == b"":
                return True
    except socket.timeout:
        return False
    except ConnectionResetError:
        return True
    return False


def test_a_client_that_never_finishes_its_request_head_is_closed(live):
    server, _ = live
    with socket.create_connection(("127.0.0.1", server.port)) as silent, \
            socket.create_connection(("127.0.0.1", server.port)) as slow:
        slow.sendall(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # and nothing more
        assert closed_within(silent, 5) and closed_within(slow, 5)
        # after a response, the next head has its deadline
        with socket.create_connection(("127.0.0.1", server.port)) as kept:
            kept.sendall(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            kept.settimeout(5)
            assert kept.recv(64).startswith(b"HTTP/1.1 200")
            assert closed_within(kept, 7)


def test_connections_beyond_the_cap_are_refused_and_the_server_recovers(live):
    server, _ = live
    with contextlib.ExitStack() as sockets:
        def connect() -> socket.socket:
            return sockets.enter_context(socket.create_connection(("127.0.0.1", server.port)))
        idle = [connect() for _ in range(20)]
        time.sleep(0.1)
        extra = [connect() for _ in range(10)]
        for s in extra:
            s.settimeout(5)
            assert s.recv(64).startswith(b"HTTP/1.1 503")
        assert all(closed_within(s, 5) for s in idle)  # the idle ones reach their deadline
        assert get(server, "/api/state")[0] == 200  # and the server serves again


def test_a_malformed_request_costs_one_log_line(live, caplog):
    server, _ = live
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append
    logger = logging.getLogger("uvicorn.error")
    logger.addHandler(handler)
    try:
        for raw in (b"POST /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\nZZZ\r\n",
                    b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\nnope\r\n",
                    b"NOT HTTP AT ALL\r\n\r\n"):
            with socket.create_connection(("127.0.0.1", server.port)) as s:
                s.sendall(raw)
                s.settimeout(5)
                assert s.recv(64).startswith(b"HTTP/1.1 400")
                assert closed_within(s, 5)
        time.sleep(0.2)
    finally:
        logger.removeHandler(handler)
    assert len(records) == 3 and all(r.getMessage() == "Invalid HTTP request received." for r in records)
    assert not any(r.exc_info for r in records)
    assert get(server, "/api/state")[0] == 200


def test_every_client_downloads_the_one_copy_of_a_buffer(live):
    server, buffer = live
    bodies = [get(server, "/api/buffer.f32?name=a.output")[1] for _ in range(3)]
    assert all(b == buffer.raw() for b in bodies)
    assert buffer.raw_bytes is buffer.raw_bytes  # made once, then shared
    np.testing.assert_array_equal(np.frombuffer(bodies[0], "<f4").reshape(buffer.pixels.shape), buffer.pixels)


def test_a_buffer_encodes_each_form_once_and_a_slow_one_holds_up_no_other():
    """Threads asking for one buffer's view at once share one encoding; while its thumbnail is
    being made (held here), the view and the raw values are still served."""
    import threading

    buffer = Buffer("a.output", "a", "output", np.random.default_rng(3).random((40, 300, 4), np.float32),
                    "linear", "RGBA16F")
    views: list[bytes] = []
    askers = [threading.Thread(target=lambda: views.append(buffer.view_png)) for _ in range(8)]
    for t in askers:
        t.start()
    for t in askers:
        t.join()
    assert len(views) == 8 and all(v is views[0] for v in views)
    assert views[0].startswith(b"\x89PNG")

    other = Buffer("b.output", "b", "output", buffer.pixels.copy(), "linear", "RGBA16F")
    held, release = threading.Event(), threading.Event()
    made = []
    slow = threading.Thread(target=lambda: made.append(other._once("thumb", lambda: held.set() or release.wait(10)
                                                                   and b"thumb")))
    slow.start()
    assert held.wait(5)
    try:
        assert other.view_png == views[0] and other.raw_bytes == buffer.raw()  # not waiting for the thumbnail
    finally:
        release.set()
        slow.join()
    assert made == [b"thumb"] and other._once("thumb", lambda: b"again") == b"thumb"


def test_a_thumbnail_png_read_by_openimageio_is_the_shrunk_display_view(tmp_path):
    """Thumbnails are stored PNGs (no compression: made in microseconds); a reader nobody here
    wrote gets the display view of the box-filtered buffer back exactly."""
    oiio = pytest.importorskip("OpenImageIO", reason="reading with OpenImageIO (test extra)")
    from mre_graph.live.buffers import thumbnail
    from mre_graph.view import display_view

    pixels = np.random.default_rng(5).random((180, 400, 4), np.float32) * 3
    buffer = Buffer("a.output", "a", "output", pixels, "linear", "RGBA16F")
    path = tmp_path / "thumb.png"
    path.write_bytes(buffer.thumb_png)
    image = oiio.ImageInput.open(str(path))
    try:
        read = image.read_image(format="uint8")
    finally:
        image.close()
    np.testing.assert_array_equal(read, display_view(thumbnail(pixels), "linear"))
    assert read.shape == (180 // 5, 400 // 5, 3)


def test_a_public_bind_answers_only_to_its_own_names():
    """Bound to another address: IP literals, this machine's names and --allow-host names pass; any
    other name (a DNS-rebinding page's) gets 421. Bound to loopback: loopback only."""
    from mre_graph.live.hosts import own_names

    public = server_module.HostAllowList(None, public=True, names=frozenset({"render-box.lan", *own_names()}))
    for host in ("192.168.1.5", "10.0.0.2", "[fe80::1]", "render-box.lan", "RENDER-BOX.LAN.", "localhost",
                 next(iter(own_names()))):
        assert public.allowed(host), host
    for host in ("evil.example", "render-box.lan.evil.example", "192.168.1.5.nip.io", ""):
        assert not public.allowed(host), host
    loopback = server_module.HostAllowList(None)
    assert loopback.allowed("127.0.0.1") and loopback.allowed("localhost")
    assert not loopback.allowed("192.168.1.5") and not loopback.allowed("render-box.lan")


def test_allow_host_needs_a_public_serve(mre, tmp_path):
    (tmp_path / "p.yaml").write_text("mre: 1\nnodes: {v: {type: Value, value: 1}}\noutputs: {x: v.output}\n")
    for args in (["--allow-host", "box.lan"], ["--serve", "8123", "--allow-host", "box.lan"]):
        res = mre("watch", "p.yaml", *args)
        assert res.returncode == 1 and "--allow-host names hosts for --serve on a public address" in res.stderr
        assert "Traceback" not in res.stderr


# -- the write path: pin edits into the patch file ---------------------------------------------------
EDITABLE = """\
mre: 1
nodes:
  tex: {type: Pattern, kind: checker}   # the input
  gain: {type: Exposure, stops: 0.5}
links: [tex.output -> gain.input]
outputs: {image: gain.output}
"""


@pytest.fixture
def editing(tmp_path, monkeypatch):
    from mre_graph.live.editor import Editor

    path = tmp_path / "p.yaml"
    path.write_text(EDITABLE)
    server = started(server_module.LiveServer(Hub(), "127.0.0.1", 0, editor=Editor(path)))
    yield server, path
    server.stop()


def post(server, body: bytes, token: str | None, origin: str | None = "own", path: str = "/api/pin") -> tuple[int, dict]:
    import json

    headers = {"Content-Type": "application/json"}
    if origin is not None:
        headers["Origin"] = f"http://127.0.0.1:{server.port}" if origin == "own" else origin
    with contextlib.closing(http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)) as connection:
        connection.request("POST", path + (f"?token={token}" if token else ""), body=body, headers=headers)
        response = connection.getresponse()
        return response.status, json.loads(response.read() or b"null")


def edit(server, token, node="gain", pin="stops", value=1.5, base=None, origin="own"):
    import json

    payload = {"node": node, "pin": pin, "value": value} | ({"base": base} if base else {})
    return post(server, json.dumps(payload).encode(), token, origin)


def test_a_pin_edit_is_written_in_place_and_checked_first(editing):
    import json

    server, path = editing
    token = server.editor.token
    assert server.url.endswith(f"/?token={token}")
    status, body = get(server, f"/api/source?token={token}")
    source = json.loads(body)
    assert status == 200 and source["text"] == EDITABLE
    status, result = edit(server, token, value=-2.25, base=source["sha256"])
    assert status == 200 and result["ok"]
    assert path.read_text() == EDITABLE.replace("stops: 0.5", "stops: -2.25")  # that value only, byte for byte
    status, result = edit(server, token, value=1e9)  # out of the pin's range: refused, the file untouched
    assert status == 400 and "stops" in result["error"] and result["problems"][0]["pin"] == "stops"
    status, result = edit(server, token, pin="stopz")
    assert status == 400 and path.read_text() == EDITABLE.replace("stops: 0.5", "stops: -2.25")
    status, result = edit(server, token, value=3.0, base=source["sha256"])  # made against the old text
    assert status == 409 and result["problems"][0]["code"] == "edit-conflict"
    assert path.read_text() == EDITABLE.replace("stops: 0.5", "stops: -2.25")


def test_writes_need_the_token_and_the_servers_own_origin(editing):
    server, path = editing
    token = server.editor.token
    assert edit(server, None)[0] == 403
    assert edit(server, token[:-1] + ("A" if token[-1] != "A" else "B"))[0] == 403
    assert edit(server, token, origin=None)[0] == 403
    assert edit(server, token, origin="http://evil.example")[0] == 403
    assert get(server, "/api/source")[0] == 403  # the source needs the token too
    assert post(server, b"x" * 20000, token)[0] == 413
    assert post(server, b"{not json", token)[0] == 400
    assert path.read_text() == EDITABLE


def test_writes_are_rate_limited(editing):
    from mre_graph.live import editor as editor_module

    server, path = editing
    server.editor.writes = editor_module.RateLimit(0.001, 3.0)
    statuses = [edit(server, server.editor.token, value=0.25 * k)[0] for k in range(5)]
    assert statuses == [200, 200, 200, 429, 429]
    assert "stops: 0.5" in path.read_text()


def test_a_thumbnail_is_the_display_view_shrunk_by_whole_pixel_blocks():
    from mre_graph.live.buffers import thumbnail
    rng = np.random.default_rng(3)
    big = rng.integers(0, 256, (300, 500, 3), dtype=np.uint8)
    small = thumbnail(big)
    assert small.shape == (300 // 6, 500 // 6, 3)  # the longer side at most 96: blocks of 6
    np.testing.assert_array_equal(small[7, 11], np.rint(big[42:48, 66:72].reshape(-1, 3).mean(axis=0)))
    assert thumbnail(big[:90, :96]).shape == (90, 96, 3)  # small enough: as it is


@pytest.mark.parametrize("fmt, size", [("rgba16f", (500, 300)), ("rgba8", (97, 301)), ("r32f", (640, 360)),
                                       ("rg16f", (193, 95)), ("depth32f", (250, 130))])
def test_previews_shrunk_on_the_gpu_are_the_cpu_box_filter(gpu, fmt, size):
    """Every format, odd sizes (a remainder left out at the right and bottom, as on the CPU): the
    GPU's block means against float64 means of the texture's own values."""
    from mre_graph.gl.shrink import shrink
    from mre_graph.gl.shaders import ShaderLibrary
    from mre_graph.gl.textures import TexturePool
    from mre_graph.live.buffers import THUMB_PIXELS, thumbnail
    from mre_graph.resources import resource_dir

    pool = TexturePool(gpu.ctx)
    tex = pool.acquire(size, fmt, "data")
    try:
        rng = np.random.default_rng(7)
        if tex.format.depth:  # a depth texture takes no uploads: cleared to a depth, read through a sampler
            from mre_graph.gl.targets import RenderTarget
            target = RenderTarget(gpu.ctx, [], tex)
            target.clear((0.0, 0.0, 0.0, 0.0), depth=float(rng.uniform(0.2, 0.9)))
            target.release()
        else:
            tex.write(rng.uniform(-2.0, 3.0, (size[1], size[0], tex.format.components)) if fmt != "rgba8"
                      else rng.uniform(0.0, 1.0, (size[1], size[0], 4)))
        values = tex.read().astype(np.float64)
        small = shrink(gpu, pool, ShaderLibrary([resource_dir("shaders")]), tex, THUMB_PIXELS)
        step = -(-max(size) // THUMB_PIXELS)
        assert small.shape == (size[1] // step, size[0] // step, tex.format.components)
        # float32 sums in another order than float64's: within 1e-6 of values of a few units
        np.testing.assert_allclose(small, thumbnail(values), rtol=1e-5, atol=1e-6)
        assert shrink(gpu, pool, ShaderLibrary([resource_dir("shaders")]),
                      pool.acquire((96, 40), fmt, "data"), THUMB_PIXELS) is None  # small enough already
    finally:
        tex.release()


def test_previews_shrunk_together_are_those_shrunk_one_by_one(gpu):
    """The live loop shrinks a frame's buffers together (every pass issued, then every read):
    each result is that texture's own shrink, in order, None where one is small enough already."""
    from mre_graph.gl.shaders import ShaderLibrary
    from mre_graph.gl.shrink import shrink, shrink_all
    from mre_graph.gl.textures import Texture, TexturePool
    from mre_graph.live.buffers import THUMB_PIXELS
    from mre_graph.resources import resource_dir

    pool, library = TexturePool(gpu.ctx), ShaderLibrary([resource_dir("shaders")])
    rng = np.random.default_rng(11)
    textures = [pool.acquire(size, fmt, "data") for size, fmt in
                (((500, 300), "rgba16f"), ((90, 40), "rgba16f"), ((301, 97), "r32f"), ((640, 360), "rgba16f"))]
    try:
        for tex in textures:
            tex.write(rng.uniform(-1.0, 4.0, (tex.height, tex.width, tex.format.components)))
        together = shrink_all(gpu, pool, library, textures, THUMB_PIXELS)
        alone = [shrink(gpu, pool, library, tex, THUMB_PIXELS) for tex in textures]
        assert [t is None for t in together] == [False, True, False, False]
        for a, b in zip(together, alone):
            if b is not None:
                np.testing.assert_array_equal(a, b)
        assert pool.live_bytes == sum(t.nbytes for t in textures)  # every small target handed back
        calls = []  # the order of passes and read-backs: every pass before the first read (one wait)
        run_pass, read = gpu.run_pass, Texture.read
        gpu.run_pass = lambda *a, **k: (calls.append("pass"), run_pass(*a, **k))[1]
        Texture.read = lambda self, *a, **k: (calls.append("read"), read(self, *a, **k))[1]
        try:
            shrink_all(gpu, pool, library, textures, THUMB_PIXELS)
        finally:
            del gpu.run_pass
            Texture.read = read
        assert calls == ["pass"] * 3 + ["read"] * 3
    finally:
        for tex in textures:
            tex.release()


def test_value_previews_are_short_texts_of_plain_values():
    from mre_graph.live.buffers import value_text
    assert [value_text(v) for v in (0.123456, 3, True, (1, 2.5, 3), "a" * 30, object(), [1] * 5)] == \
        ["0.1235", "3", "true", "(1, 2.5, 3)", "a" * 23 + "\u2026", None, None]


def test_a_frame_request_needs_the_token_and_origin_and_reaches_the_loop(editing):
    server, _ = editing
    token, frames = server.editor.token, server.hub.frames
    assert post(server, b'{"frame": 12}', None, path="/api/frame")[0] == 403
    assert post(server, b'{"frame": 12}', token, origin="http://evil.example", path="/api/frame")[0] == 403
    assert frames.take() is None and not frames.wake.is_set()
    for body in (b'{"frame": -1}', b'{"frame": 1.5}', b'{"frame": true}', b'{"frame": "3"}', b"[]", b"{"):
        status, result = post(server, body, token, path="/api/frame")
        assert status == 400 and "whole number" in result["error"], body
    assert post(server, b'{"frame": 12}', token, path="/api/frame") == (202, {"ok": True, "frame": 12})
    assert post(server, b'{"frame": 30}', token, path="/api/frame")[0] == 202
    assert frames.wake.is_set() and frames.take() == 30 and not frames.wake.is_set()  # the latest wins


def test_the_graph_of_a_module_node_is_its_inner_patch(tmp_path):
    import json

    from mre_graph.live.editor import Editor
    path = tmp_path / "p.yaml"
    path.write_text("mre: 1\nnodes:\n  pat: {type: Pattern}\n  tm: {type: ToneMapping}\n"
                    "links: [pat.output -> tm.input]\noutputs: {image: tm.output}\n")
    server = started(server_module.LiveServer(Hub(), "127.0.0.1", 0, editor=Editor(path)))
    try:
        token = server.editor.token
        status, body = get(server, f"/api/graph?token={token}&module=tm")
        inner = json.loads(body)
        assert status == 200 and inner["module"] == "tm" and inner["file"] == "ToneMapping.yaml"
        assert [n["id"] for n in inner["nodes"]] == ["average", "pipet", "split", "adapt", "last", "tone"]
        top = json.loads(get(server, f"/api/graph?token={token}")[1])
        assert inner["sha256"] == top["sha256"] and [n["module"] for n in top["nodes"]] == [False, True]
        status, body = get(server, f"/api/graph?token={token}&module=pat")
        assert status == 409 and "not a module node" in json.loads(body)["error"]
        assert get(server, "/api/graph?module=tm")[0] == 403  # the token, as for every read of the file
    finally:
        server.stop()


def patch_edit(server, token, origin="own", **fields):
    import json

    return post(server, json.dumps(fields).encode(), token, origin, path="/api/edit")


def test_patching_edits_are_checked_written_in_place_and_guarded(editing):
    """POST /api/edit adds, links, renames and removes; each is the engine's to check before the
    file is written (a link of the wrong type refused with its message); writes need the token
    and Origin as pin edits do; /api/types lists what can be added, plugins' types marked."""
    import json

    server, path = editing
    token = server.editor.token
    assert not server.hub.frames.wake.is_set()
    status, result = patch_edit(server, token, op="add_node", node="v", type="Value", at=[10, 20])
    assert server.hub.frames.wake.is_set()  # the loop is roused to look at the file now, not when the watcher says
    server.hub.frames.take()
    assert status == 200 and path.read_text() == EDITABLE.replace(
        "  gain: {type: Exposure, stops: 0.5}\n", "  gain: {type: Exposure, stops: 0.5}\n  v: {type: Value, at: [10.0, 20.0]}\n")
    status, result = patch_edit(server, token, op="add_link", src="v", src_pin="output", dst="gain", dst_pin="input")
    assert status == 400 and "type mismatch" in result["error"] and "v: {type: Value" in path.read_text()
    assert not server.hub.frames.wake.is_set()  # nothing written, nothing to look at
    assert "v.output -> gain.input" not in path.read_text()  # refused: the file as it was
    status, _ = patch_edit(server, token, op="add_link", src="v", src_pin="output", dst="gain", dst_pin="stops")
    assert status == 200 and "links: [tex.output -> gain.input, v.output -> gain.stops]\n" in path.read_text()
    status, _ = patch_edit(server, token, op="rename_node", node="v", name="knob")
    assert status == 200 and "knob.output -> gain.stops" in path.read_text() and "v." not in path.read_text()
    status, _ = patch_edit(server, token, op="remove_node", node="knob")
    assert status == 200 and path.read_text() == EDITABLE
    assert patch_edit(server, token, op="explode")[0] == 400
    assert patch_edit(server, None, op="remove_node", node="gain")[0] == 403
    assert patch_edit(server, token, origin="http://evil.example", op="remove_node", node="gain")[0] == 403
    stale = patch_edit(server, token, op="remove_node", node="gain", base="0" * 64)
    assert stale[0] == 409 and path.read_text() == EDITABLE
    status, body = get(server, f"/api/types?token={token}")
    types = {t["type"]: t for t in json.loads(body)["types"]}
    assert status == 200 and {"Blur", "Value", "Exposure"} <= set(types) and types["Blur"]["doc"]
    assert any(t["plugin"] for t in types.values()) == ("Vignette" in types)  # an installed plugin's, marked
    assert "texture" in json.loads(body)["accepts"]["texture"]


def test_play_and_held_values_need_the_token_and_reach_the_loop(editing):
    import json

    server, path = editing
    token, frames = server.editor.token, server.hub.frames
    assert post(server, json.dumps({"on": True}).encode(), token, path="/api/play")[0] == 202 and frames.realtime
    assert post(server, json.dumps({"on": "yes"}).encode(), token, path="/api/play")[0] == 400
    assert post(server, json.dumps({"on": False}).encode(), None, path="/api/play")[0] == 403 and frames.realtime
    assert post(server, json.dumps({"on": False}).encode(), token, origin="http://evil.example", path="/api/play")[0] == 403
    status, _ = post(server, json.dumps({"node": "gain", "pin": "stops", "value": 2}).encode(), token, path="/api/hold")
    assert status == 202 and frames.take_held() == {("gain", "stops"): 2}
    assert post(server, json.dumps({"node": "gain"}).encode(), token, path="/api/hold")[0] == 400
    assert post(server, b"[1, 2]", token, path="/api/hold")[0] == 400
    assert path.read_text() == EDITABLE  # held values never reach the file
