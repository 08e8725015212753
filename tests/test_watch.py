"""``mre watch``: a real subprocess edited under its feet — a pin, a shader, a linked image, a
module — re-runs exactly the nodes that depend on the change; broken saves print their
problems (file:line, one line each) and keep the last good output; the render loop's store
of buffers, the display views, and the web server's answers (what it serves, and refuses)."""
from __future__ import annotations

import contextlib
import http.client
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mre_graph.imageio import read_image, write_exr
from mre_graph.view import KNEE, display_view, shoulder
from mre_graph.registry import build_registry
from mre_graph.session import Session
from watching import WatchProcess, edit, save, without

W, H = 12, 7  # small, odd and non-square
PLUGIN = '''
from mre_graph import Input, Node, Output

class Tint(Node):
    """Multiplies colour by a gain (its pass is tint.glsl beside this file)."""
    input = Input("texture", doc="image")
    gain = Input("float", 1.0, min=0.0, max=100.0, doc="gain")
    output = Output("texture")

    def declare(self, env, input, **pins):
        return {"output": env.like(input)}  # the input's size and format

    def evaluate(self, ctx, input, gain):
        out = ctx.texture(input.size, input.format, input.encoding)
        ctx.run_pass("tint.glsl", out, inputs={"src": input}, uniforms={"gain": gain})
        return out
'''
SHADER = """uniform sampler2D src;
uniform float gain;

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = texelFetch(src, pixel, 0);
    return vec4(c.rgb * gain, c.a);
}
"""
PATCH = f"""
mre: 1
settings: {{size: [{W}, {H}]}}
nodes:
  checker: {{type: Pattern, kind: checker, cells: 3, color_a: [0.1, 0.2, 0.3], color_b: [0.7, 0.6, 0.5]}}
  bright: {{type: Exposure, stops: 1}}
  img: {{type: LoadImage, path: pictures/img.exr}}
  tint: {{type: Tint, gain: 2}}
  mix: {{type: Blend, mode: add, amount: 1}}
links:
  - checker.output -> bright.input
  - img.output -> tint.input
  - bright.output -> mix.a
  - tint.output -> mix.b
outputs:
  image: mix.output
"""


def _exr(path: Path) -> np.ndarray:
    return read_image(path)[0]


def _picture(seed: int) -> np.ndarray:
    pixels = np.random.default_rng(seed).uniform(0.0, 0.4, (H, W, 4)).astype(np.float32)
    pixels[..., 3] = 1.0
    return pixels


@pytest.fixture
def project(tmp_path):
    """A patch, a plugin folder with a node and its shader, and a linked EXR image."""
    (tmp_path / "plug").mkdir()
    (tmp_path / "plug" / "tint.py").write_text(PLUGIN)
    (tmp_path / "plug" / "tint.glsl").write_text(SHADER)
    (tmp_path / "pictures").mkdir()
    write_exr(tmp_path / "pictures" / "img.exr", _picture(1), half=False)
    (tmp_path / "patch.yaml").write_text(textwrap.dedent(PATCH).lstrip())
    return tmp_path


@pytest.fixture
def watch(project):
    started: list[WatchProcess] = []

    def start(*args, env: dict[str, str] | None = None) -> WatchProcess:
        process = WatchProcess(list(args), project, env)
        started.append(process)
        return process
    yield start
    for process in started:
        process.kill()


def expected(project: Path, registry, output: str = "image") -> np.ndarray:
    """What an independent session of the patch as it is on disk renders."""
    with Session.open(project / "patch.yaml", registry=registry) as s:
        return s.render(output)


def test_each_edit_reruns_exactly_what_depends_on_it(project, watch, gpu):
    registry = build_registry([project / "plug"])
    out = project / "out.exr"
    w = watch("patch.yaml", "--plugins", "plug", "-o", "out.exr", "--dump", "dump")
    first = w.render()
    assert sorted(first.ran) == ["bright", "checker", "img", "mix", "tint"], first
    w.until(r"^mre: watching patch\.yaml and \d+ file")
    np.testing.assert_allclose(_exr(out)[..., :4], expected(project, registry), rtol=1e-3, atol=1e-4)
    dumped = {p.name: p.stat().st_mtime_ns for p in (project / "dump").iterdir()}
    assert {"checker.output.exr", "bright.output.png", "tint.output.exr", "contact_sheet.png"} <= set(dumped)

    edit(project / "patch.yaml", "stops: 1", "stops: 2.5")  # a pin
    r = w.render()
    assert sorted(r.ran) == ["bright", "mix"], r
    np.testing.assert_allclose(_exr(out)[..., :4], expected(project, registry), rtol=1e-3, atol=1e-4)
    assert (project / "dump" / "checker.output.exr").stat().st_mtime_ns == dumped["checker.output.exr"]
    assert (project / "dump" / "bright.output.exr").stat().st_mtime_ns != dumped["bright.output.exr"]
    bright = _exr(project / "dump" / "bright.output.exr")
    checker = _exr(project / "dump" / "checker.output.exr")
    np.testing.assert_allclose(bright[..., :3], checker[..., :3] * 2 ** 2.5, rtol=2e-3)

    edit(project / "plug" / "tint.glsl", "c.rgb * gain", "c.rgb * gain * 0.25")  # a shader
    r = w.render()
    assert sorted(r.ran) == ["mix", "tint"], r
    want = expected(project, registry)
    np.testing.assert_allclose(_exr(out)[..., :4], want, rtol=1e-3, atol=1e-4)
    picture = _picture(2)
    write_exr(project / "pictures" / "img.exr", picture, half=False)  # a linked image
    r = w.render()
    assert sorted(r.ran) == ["img", "mix", "tint"], r
    want = expected(project, registry)
    np.testing.assert_allclose(_exr(out)[..., :4], want, rtol=1e-3, atol=1e-4)
    checker = _exr(project / "dump" / "checker.output.exr")  # independent of the engine: the formula
    np.testing.assert_allclose(want[..., :3], checker[..., :3] * 2 ** 2.5 + picture[..., :3] * 2 * 0.25,
                               rtol=2e-3, atol=1e-4)

    good = out.read_bytes()
    stamp = out.stat().st_mtime_ns
    edit(project / "patch.yaml", "stops: 2.5", "stops: bright")  # a broken save of the patch
    r = w.render()
    assert r.failed and "kept the last good output" in r.line, r
    assert len(r.errors) == 1, r
    assert r.errors[0].startswith("mre: error: patch.yaml:5:") and "'bright' pin 'stops'" in r.errors[0], r
    assert out.read_bytes() == good and out.stat().st_mtime_ns == stamp

    edit(project / "patch.yaml", "stops: bright", "stops: 2.5")  # fixed: nothing it computed had changed
    r = w.render()
    assert not r.failed and r.ran == [] and "nothing to re-run" in r.line, r
    edit(project / "plug" / "tint.glsl", "return vec4", "return vec5")  # a broken shader
    r = w.render()
    assert r.failed and r.errors, r  # the driver's problems, each a line naming the file and line
    assert all(e.startswith(f"mre: error: {Path('plug', 'tint.glsl')}:6: node 'tint': GLSL error") for e in r.errors), r
    assert out.read_bytes() == good

    edit(project / "plug" / "tint.glsl", "return vec5", "return vec4")
    r = w.render()
    assert sorted(r.ran) == ["mix", "tint"], r
    np.testing.assert_allclose(_exr(out)[..., :4], want, rtol=1e-3, atol=1e-4)
    assert w.quiet(1.5) == []  # no spurious renders: writing the outputs wakes nothing
    rc, rest = w.stop(signal.SIGINT)
    assert rc == 0 and rest[-1] == "mre: stopped", rest


def test_module_edit_and_a_missing_file_that_appears(project, watch, gpu):
    (project / "mods").mkdir()
    (project / "mods" / "glow.yaml").write_text(textwrap.dedent("""
        mre: 1
        inputs: {input: up.input}
        nodes:
          up: {type: Exposure, stops: 1}
          soft: {type: Blur, radius: 1}
        links: [up.output -> soft.input]
        outputs: {output: soft.output}
        """).lstrip())
    save(project / "patch.yaml", textwrap.dedent(f"""
        mre: 1
        settings: {{size: [{W}, {H}]}}
        nodes:
          base: {{type: Pattern, kind: gradient}}
          glow: {{type: mods/glow.yaml}}
          pic: {{type: LoadImage, path: later.exr}}
        links: [base.output -> glow.input]
        outputs: {{image: glow.output, pic: pic.output}}
        """).lstrip())
    w = watch("patch.yaml", "-o", "out.exr")
    assert sorted(w.render().ran) == ["base", "glow/soft", "glow/up"]
    edit(project / "mods" / "glow.yaml", "radius: 1", "radius: 2")  # an inner pin of a module
    r = w.render()
    assert r.ran == ["glow/soft"], r

    edit(project / "patch.yaml", "image: glow.output, pic", "pic: pic.output, image")  # first output: pic
    r = w.render()
    assert r.failed and len(r.errors) == 1 and "later.exr" in r.errors[0], r
    assert r.errors[0].startswith("mre: error: patch.yaml:6:"), r
    assert "nothing rendered yet" not in r.line
    write_exr(project / "later.exr", _picture(3), half=False)  # the missing image appears
    r = w.render()
    assert r.ran == ["pic"], r
    np.testing.assert_allclose(_exr(project / "out.exr")[..., :4], _picture(3), rtol=1e-3)
    rc, rest = w.stop(signal.SIGTERM)
    assert rc == 0 and rest[-1] == "mre: stopped", rest


def test_a_patch_broken_from_the_start_is_watched_until_fixed(project, watch, gpu):
    edit(project / "patch.yaml", "type: Blend", "type: Blnd")
    w = watch("patch.yaml", "--plugins", "plug", "-o", "out.png")
    r = w.render()
    assert r.failed and "nothing rendered yet" in r.line, r
    assert len(r.errors) == 1 and r.errors[0].startswith("mre: error: patch.yaml:8:") \
        and "did you mean 'Blend'" in r.errors[0], r
    assert not (project / "out.png").exists()
    edit(project / "patch.yaml", "type: Blnd", "type: Blend")
    r = w.render()
    assert sorted(r.ran) == ["bright", "checker", "img", "mix", "tint"], r
    assert (project / "out.png").is_file()
    w.stop()


def test_without_watchfiles_it_polls_the_stamps(project, watch, gpu):
    """The default install has no watchfiles: the real command, with watchfiles unimportable,
    re-renders a save within a poll or two, a save written in two steps once, and a broken save
    prints its one-line problem and keeps watching."""
    env = without(project.parent / f"{project.name}-shim", "watchfiles")
    probe = subprocess.run([sys.executable, "-c", "import watchfiles"], env=dict(os.environ, **env),
                           capture_output=True, text=True)
    assert probe.returncode != 0 and "test shim" in probe.stderr, probe  # the shim works
    registry = build_registry([project / "plug"])
    out = project / "out.exr"
    w = watch("patch.yaml", "--plugins", "plug", "-o", "out.exr", env=env)
    assert sorted(w.render().ran) == ["bright", "checker", "img", "mix", "tint"]
    w.until(r"^mre: watching patch\.yaml and \d+ file")
    first = out.read_bytes()

    edit(project / "patch.yaml", "stops: 1", "stops: 2.5")  # an atomic save
    started = time.monotonic()
    r = w.render(timeout=5.0)
    assert sorted(r.ran) == ["bright", "mix"] and time.monotonic() - started < 5.0, r
    assert out.read_bytes() != first
    np.testing.assert_allclose(_exr(out)[..., :4], expected(project, registry), rtol=1e-3, atol=1e-4)

    shader = project / "plug" / "tint.glsl"
    text = SHADER.replace("c.rgb * gain", "c.rgb * gain * 0.25")
    second = out.read_bytes()
    with open(shader, "w") as f:  # a save in two steps: truncated and half written, then the rest
        f.write(text[:20])
        f.flush()
        time.sleep(0.05)
        f.write(text[20:])
    r = w.render(timeout=5.0)
    assert sorted(r.ran) == ["mix", "tint"] and not r.before, r
    assert out.read_bytes() != second
    np.testing.assert_allclose(_exr(out)[..., :4], expected(project, registry), rtol=1e-3, atol=1e-4)
    assert w.quiet(1.0) == []  # one render for the two steps, none for the output written

    good = out.read_bytes()
    edit(project / "patch.yaml", "stops: 2.5", "stops: bright")  # a broken save
    r = w.render(timeout=5.0)
    assert r.failed and "kept the last good output" in r.line, r
    assert len(r.errors) == 1 and r.errors[0].startswith("mre: error: patch.yaml:5:"), r
    assert out.read_bytes() == good
    assert w.quiet(1.0) == []  # the problem is printed once
    edit(project / "patch.yaml", "stops: bright", "stops: 0")  # still watching
    r = w.render(timeout=5.0)
    assert sorted(r.ran) == ["bright", "mix"], r
    assert out.read_bytes() != good
    rc, rest = w.stop(signal.SIGINT)
    assert rc == 0 and rest[-1] == "mre: stopped", rest


def test_serve_without_its_extra_names_the_readme_install(project, mre):
    """``--serve`` needs starlette and uvicorn: without them, one line naming them and the
    install command the README gives for the extra."""
    from helpers import assert_one_line_error
    env = without(project.parent / f"{project.name}-shim", "watchfiles", "starlette", "uvicorn")
    err = assert_one_line_error(mre("watch", "patch.yaml", "--serve", "0", cwd=project, env=env),
                                "--serve", "starlette", "uvicorn")
    command = "pip install '.[serve]'"
    assert command in err and "mre-graph[" not in err, err
    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    section = (root / "docs" / "cli.md").read_text().split("## Live patching: mre watch", 1)[1].split("\n## ", 1)[0]
    assert command in section
    assert "pip install ." in readme.split("## Set-up", 1)[1].split("\n## ", 1)[0]  # from the checkout


def test_bad_arguments_are_one_line_errors(project, mre):
    from helpers import assert_one_line_error
    assert_one_line_error(mre("watch", "nope.yaml", cwd=project), "nope.yaml", "no such patch")
    assert_one_line_error(mre("watch", "patch.yaml", "-o", "x.jpg", cwd=project), "cannot write '.jpg'")
    assert_one_line_error(mre("watch", "patch.yaml", "--serve", "host:port", cwd=project), "[HOST:]PORT")
    assert_one_line_error(mre("watch", "patch.yaml", "--serve", "70000", cwd=project), "[HOST:]PORT")


def test_the_buffer_store_keeps_what_ran_before_a_failure(project, gpu):
    """A save that changes a pin and breaks a shader: the pin's node runs (and is cached) before
    the shader fails; once the shader is fixed it does not run again, yet its new buffer shows."""
    from mre_graph.live.hub import Hub
    from mre_graph.live.loop import LivePatch, WatchOptions

    hub = Hub()
    lines: list[str] = []
    with contextlib.closing(LivePatch(WatchOptions(project / "patch.yaml", [], None),
                                      build_registry([project / "plug"]),
                                      publish=hub.publish, echo=lines.append, report=lines.append)) as live:
        assert live.update(reload=False)
        first = {b.name: b for b in hub.snapshot.buffers}
        assert set(first) == {"checker.output", "bright.output", "img.output", "tint.output", "mix.output"}
        edit(project / "patch.yaml", "stops: 1", "stops: -1")
        edit(project / "plug" / "tint.glsl", "return vec4", "return vec5")
        live.on_change()
        assert lines[-1].startswith("render 2: failed") and hub.snapshot.error
        assert hub.snapshot.buffers == tuple(first.values())  # the page keeps the last good render
        count = len(lines)
        live.update(reload=True)  # the same problems again (a save seen half-written): not repeated
        assert len(lines) == count + 1 and lines[-1].startswith("render 3: failed (the same "), lines
        edit(project / "plug" / "tint.glsl", "return vec5", "return vec4")
        live.on_change()
        assert lines[-1].startswith("render 4: ran tint, mix"), lines
        now = {b.name: b for b in hub.snapshot.buffers}
        assert now["checker.output"] is first["checker.output"] and now["img.output"] is first["img.output"]
        for name in ("bright.output", "tint.output", "mix.output"):
            assert now[name].serial > first[name].serial
            np.testing.assert_array_equal(now[name].pixels, live.session.value(name)[0].read())
        np.testing.assert_allclose(now["bright.output"].pixels[..., :3], first["checker.output"].pixels[..., :3] / 2,
                                   rtol=2e-3)
        assert hub.snapshot.image == "mix.output" and not hub.snapshot.error
        ran = {n.id for n in hub.snapshot.nodes if n.ran}
        assert ran == {"tint", "mix"} and all(n.ms is not None for n in hub.snapshot.nodes if n.ran)


# -- the display view -----------------------------------------------------------------------------
def test_display_view_of_hdr_colour_data_and_grey():
    x = np.linspace(0.0, 1e4, 2000001)
    y = shoulder(x)
    assert np.all(np.diff(y) >= 0) and y.max() <= 1.0 and np.all(np.diff(y) > 0)
    np.testing.assert_array_equal(y[x <= KNEE], x[x <= KNEE])
    above = shoulder(np.array([KNEE + 1e-6]))[0]
    assert abs((above - KNEE) / 1e-6 - 1.0) < 1e-3  # no kink at the knee

    hdr = np.zeros((1, 4, 4), np.float32)
    hdr[0, :, 0] = [0.5, 1.0, 2.0, 40.0]  # highlights keep their order instead of clipping to one value
    red = display_view(hdr, "linear")[0, :, 0]
    assert red[0] == round(255 * (1.055 * 0.5 ** (1 / 2.4) - 0.055)) and red[1] < red[2] < red[3] <= 255

    normals = np.zeros((2, 2, 4), np.float32)
    normals[0, 0, :3] = [-1, -1, -1]
    normals[1, 1, :3] = [1, 1, 1]
    view = display_view(normals, "data")
    assert tuple(view[0, 0]) == (0, 0, 0) and tuple(view[1, 1]) == (255, 255, 255)
    assert tuple(view[0, 1]) == (128, 128, 128)  # 0 is the middle of [-1, 1]

    grey = display_view(np.array([[[0.0], [0.25], [1.0]]], np.float32), "data")
    assert np.all(grey[..., 0] == grey[..., 1]) and np.all(grey[..., 1] == grey[..., 2])

    bad = np.full((3, 3, 4), 0.5, np.float32)
    bad[1, 1, 0], bad[0, 2, 1], bad[2, 0, 2] = np.nan, np.inf, -np.inf
    for encoding in ("linear", "display", "data"):
        v = display_view(bad, encoding)
        assert tuple(v[1, 1]) == tuple(v[0, 2]) == tuple(v[2, 0]) == (255, 0, 255)
        assert tuple(v[0, 0]) != (255, 0, 255)


def test_the_linear_view_by_table_equals_the_float64_formula_for_every_kind_of_float32():
    """The view of linear colour is read from a table over float32 bit patterns; on random values
    of every magnitude, negatives, subnormals, the float32 extremes and each step's first value
    with its neighbours one ulp either side, it equals the formula evaluated in float64."""
    from mre_graph.view import _linear_table

    def formula(x):
        u = np.clip(shoulder(x.astype(np.float64)), 0.0, 1.0)
        return np.rint(255.0 * np.where(u <= 0.0031308, 12.92 * u, 1.055 * u ** (1 / 2.4) - 0.055)).astype(np.uint8)

    rng = np.random.default_rng(11)
    table = _linear_table()
    assert table is not None  # every bucket spans at most one step: the fast path is the one taken
    steps = np.unique(table[1][np.isfinite(table[1])])
    assert len(steps) == 255
    x = np.concatenate([
        rng.random(200_000) * 2, rng.random(50_000) * 1e4, -rng.random(10_000) * 10, rng.random(50_000) ** 12,
        steps, np.nextafter(steps, np.float32(-1)), np.nextafter(steps, np.float32(np.inf)),
        [0.0, -0.0, 1e-45, -1e-45, KNEE, 1.0, np.finfo(np.float32).max, -np.finfo(np.float32).max],
    ]).astype(np.float32)
    pixels = np.zeros((1, len(x), 3), np.float32)
    pixels[0, :, 0], pixels[0, :, 1], pixels[0, :, 2] = x, x[::-1], np.roll(x, 7)
    shown = display_view(pixels, "linear")
    for c in range(3):
        np.testing.assert_array_equal(shown[0, :, c], formula(pixels[0, :, c]))


# -- the web server -------------------------------------------------------------------------------
def _server(buffers):
    pytest.importorskip("starlette", reason="mre watch --serve needs the serve extra")
    pytest.importorskip("uvicorn", reason="mre watch --serve needs the serve extra")
    from mre_graph.live.hub import Hub, NodeTime, Snapshot
    from mre_graph.live.server import LiveServer

    hub = Hub()
    hub.publish(Snapshot(1, 1, "p.yaml", buffers[0].name, tuple(buffers), (NodeTime("a", True, 1.5),), 2.0))
    server = LiveServer(hub, "127.0.0.1", 0)
    server.start()
    return hub, server


def _get(server, path: str, host: str | None = None, read: bool = True):
    """GET ``path``: (response, body, connection). With ``read`` the body is read and the connection
    closed (status and headers stay readable); without it the caller closes the connection."""
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    with contextlib.ExitStack() as opened:
        opened.callback(connection.close)
        connection.request("GET", path, headers={"Host": host} if host else {})
        response = connection.getresponse()
        if not read:
            opened.pop_all()  # left open for the caller (a stream it reads)
            return response, None, connection
        return response, response.read(), connection


def test_server_serves_only_the_snapshot_buffers():
    from mre_graph.live.buffers import Buffer

    rng = np.random.default_rng(5)
    colour = rng.normal(0, 10, (5, 3, 4)).astype(np.float32)
    colour[2, 1, 0] = np.nan
    depth = rng.random((4, 6, 1)).astype(np.float32)
    buffers = [Buffer("front.color", "front", "color", colour, "linear", "rgba16f"),
               Buffer("m/inner.out[1]", "m/inner", "out", depth, "data", "r32f")]
    hub, server = _server(buffers)
    try:
        response, body, _ = _get(server, "/api/state")
        state = json.loads(body)
        assert response.status == 200 and state["image"] == "front.color"
        assert [b["name"] for b in state["buffers"]] == ["front.color", "m/inner.out[1]"]
        assert state["buffers"][1] | {"serial": 0} == {"name": "m/inner.out[1]", "node": "m/inner", "pin": "out",
                                                       "width": 6, "height": 4, "channels": 1, "format": "r32f",
                                                       "encoding": "data", "serial": 0}
        for b, pixels in zip(buffers, (colour, depth)):
            response, body, _ = _get(server, "/api/buffer.f32?name=" + b.name.replace("/", "%2F").replace("[", "%5B")
                                     .replace("]", "%5D"))
            assert response.status == 200 and response.getheader("X-MRE-Width") == str(pixels.shape[1])
            assert response.getheader("X-MRE-Channels") == str(pixels.shape[2])
            np.testing.assert_array_equal(np.frombuffer(body, "<f4").reshape(pixels.shape), pixels)
        response, body, _ = _get(server, "/api/buffer.png?name=front.color")
        assert response.status == 200 and body[:8] == b"\x89PNG\r\n\x1a\n"
        response, body, _ = _get(server, "/")
        assert response.status == 200 and b"/page.js" in body
        assert "script-src 'self'" in response.getheader("Content-Security-Policy")
        for icon in ("/favicon.ico", "/favicon.svg"):  # no 404 in the browser's console
            response, body, _ = _get(server, icon)
            assert response.status == 200 and body.startswith(b"<svg") and "svg" in response.getheader("Content-Type")
        for path in ("/api/buffer.png?name=../patch.yaml", "/api/buffer.f32?name=%2Fetc%2Fpasswd",
                     "/api/buffer.png", "/page.html", "/../README.md", "/static/page.js", "/mre_graph/live/page.js"):
            response, _, _ = _get(server, path)
            assert response.status == 404, path
        for host in ("evil.example", "192.168.1.5:8040", "127.0.0.1.evil.example"):
            response, _, _ = _get(server, "/api/state", host=host)
            assert response.status == 421, host
        for host in ("localhost:1234", "127.0.0.1", "[::1]:80"):
            assert _get(server, "/api/state", host=host)[0].status == 200, host
    finally:
        server.stop()
    assert not server.thread.is_alive()


def test_server_sent_events_announce_each_snapshot():
    from mre_graph.live.buffers import Buffer
    from mre_graph.live.hub import Snapshot

    buffers = [Buffer("a.output", "a", "output", np.zeros((2, 2, 4), np.float32), "linear", "rgba16f")]
    hub, server = _server(buffers)
    with contextlib.ExitStack() as client:  # the connection closes after the server has stopped
        try:
            response, _, connection = _get(server, "/events", read=False)
            client.enter_context(contextlib.closing(connection))
            assert response.getheader("Content-Type").startswith("text/event-stream")
            events: list[dict] = []

            def read():
                try:
                    for line in response:
                        if line.startswith(b"data: "):
                            events.append(json.loads(line[6:]))
                except Exception:  # the test closed the connection
                    pass
            threading.Thread(target=read, daemon=True).start()
            deadline = time.monotonic() + 30
            while not events and time.monotonic() < deadline:
                time.sleep(0.02)
            assert events and events[0]["version"] == 1  # the current state, at once
            hub.publish(Snapshot(2, 2, "p.yaml", None, (), (), 0.0, ("p.yaml:3: broken",)))
            while len(events) < 2 and time.monotonic() < deadline:
                time.sleep(0.02)
            assert events[1]["version"] == 2 and events[1]["error"] == ["p.yaml:3: broken"]
        finally:
            server.stop()  # with the stream still open: stopping ends it (closing the client first would
            # block until the next keep-alive, 15 s, in http.client's reader)
    assert not server.thread.is_alive()


REALTIME = """\
mre: 1
settings: {size: [16, 8], fps: 30}
nodes:
  t: {type: Time}
  cam: {type: Camera, position: [3, 2, 4], target: [0, 0, 0]}
  scene: {type: Scene, objects: [{primitive: box}]}
  front: {type: FillFront, shader: Constant_MRT}
  e: {type: Exposure}
links: [t.seconds -> e.stops, scene.scene -> front.scene, cam.camera -> front.camera, front.color -> e.input]
outputs: {image: e.output}
"""


def test_realtime_play_renders_frame_after_frame_and_writes_where_it_stops(tmp_path, gpu):
    """Realtime play renders the next frame each time the loop comes round, without being asked
    frame by frame; it writes no output while it plays and writes the frame it stops on; a value
    held for the render (a camera being orbited) renders without touching the patch file."""
    from mre_graph.live.hub import Hub
    from mre_graph.live.loop import LivePatch, WatchOptions

    (tmp_path / "patch.yaml").write_text(REALTIME)
    hub, lines = Hub(), []
    out = tmp_path / "out.png"
    with contextlib.closing(LivePatch(WatchOptions(tmp_path / "patch.yaml", [], out), build_registry([]),
                                      publish=hub.publish, echo=lines.append, report=lines.append,
                                      frames=hub.frames)) as live:
        assert live.update(reload=False) and hub.snapshot.animated and not hub.snapshot.realtime
        written = out.stat().st_mtime_ns
        hub.frames.play(True)
        for expected in (1, 2, 3, 4):
            assert hub.frames.wake.is_set()  # the loop is asked round again at once
            if expected == 3:  # a camera orbited while it plays: held for the frames from here on
                hub.frames.hold("cam", "position", [4.0, 2.0, -3.0])
            live.on_frame()
            assert hub.snapshot.frame == expected and hub.snapshot.realtime
        held = live.session.scheduler.states["cam"].g.values["position"]
        assert [list(v) for v in held] == [[4.0, 2.0, -3.0]], held
        assert hub.snapshot.rate > 0 and out.stat().st_mtime_ns == written  # nothing written while playing
        hub.frames.play(False)
        live.on_frame()
        assert not hub.snapshot.realtime and not hub.frames.wake.is_set()
        assert out.stat().st_mtime_ns != written  # the frame play stopped on is written
        text = (tmp_path / "patch.yaml").read_text()
        image = lambda: {b.name: b for b in hub.snapshot.buffers}["front.color"].pixels  # noqa: E731
        old = image().copy()
        hub.frames.hold("cam", "position", [0.5, 4.0, 0.5])
        live.on_frame()
        assert not np.array_equal(image(), old) and (tmp_path / "patch.yaml").read_text() == text
        hub.frames.hold("cam", "position", "far away")  # a bad value from a page: said, the render kept
        live.on_frame()
        assert any("cam" in line and "position" in line for line in lines[-2:]), lines[-2:]


def test_a_save_within_the_stamps_tick_is_seen(project, gpu):
    """A save of the same size landing within the modification time's tick of the last one (its
    stamp the same: mtime and size) is still seen, by its content; a file untouched is not."""
    from mre_graph.live.hub import Hub
    from mre_graph.live.loop import LivePatch, WatchOptions

    path = project / "patch.yaml"
    hub, lines = Hub(), []
    with contextlib.closing(LivePatch(WatchOptions(path, [], None), build_registry([project / "plug"]),
                                      publish=hub.publish, echo=lines.append, report=lines.append)) as live:
        assert live.update(reload=False) and live.changed() == []
        stat = path.stat()
        edit(path, "stops: 1", "stops: 2")  # the same size, and the same mtime as the tick gives it
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        assert path.stat().st_size == stat.st_size and live.changed() == [path.resolve()]
        live.on_change()
        assert lines[-1].startswith("render 2: ran"), lines
        assert live.changed() == []  # seen once: the new content is what the update read
