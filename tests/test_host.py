"""MRE inside a host application: its own GL contexts, threads, a context handed in, sessions
dropped without close(), bad arguments, and the node API's uploads."""
from __future__ import annotations

import gc
import threading
from pathlib import Path

import moderngl
import numpy as np
import pytest

from helpers import reclaim_current_context
import mre_graph as mre
from mre_graph.errors import MreError
from mre_graph.session import Session

PATCH = Path(__file__).resolve().parents[1] / "patches" / "help" / "Pattern.yaml"
SIZE = (48, 24)


def user_context() -> moderngl.Context:
    return moderngl.create_standalone_context(backend="egl")


@pytest.fixture(scope="module")
def reference():
    with mre.open_patch(PATCH, size=SIZE) as s:
        return s.render("image")


def test_the_host_context_stays_current_and_intact(reference, gpu):
    """A host application's texture reads back its own bytes after MRE renders; a context the host
    creates later does not turn MRE's renders black; rendering inside ``with host:`` is right."""
    host = user_context()
    texture = host.texture((2, 2), 4, data=bytes(range(16)))
    with mre.open_patch(PATCH, size=SIZE) as s:
        assert np.array_equal(s.render("image"), reference)
        assert texture.read() == bytes(range(16))
        later = user_context()
        assert np.array_equal(s.render("image"), reference)
        with host:
            assert np.array_equal(s.render("image"), reference)
            assert texture.read() == bytes(range(16))
        later.release()
    host.release()


def test_rendering_into_the_host_context(reference, gpu):
    """``open_patch(..., context=ctx)``: the same pixels, drawn in the host's context, whose own
    objects survive."""
    host = user_context()
    buffer = host.buffer(b"keep")
    with mre.open_patch(PATCH, size=SIZE, context=host) as s:
        assert s.gpu.ctx is host
        assert np.array_equal(s.render("image"), reference)
    assert buffer.read() == b"keep"
    with pytest.raises(MreError, match="either a context or a backend"):
        mre.open_patch(PATCH, context=host, device=0)
    host.release()


def test_sessions_on_threads(reference, gpu):
    """A session opened on a worker thread renders there, two threads at once render alike, and a
    session used from a thread that did not open it says so instead of returning black."""
    results = {}

    def work(key):
        try:
            with mre.open_patch(PATCH, size=SIZE) as s:
                results[key] = s.render("image")
        except Exception as exc:  # noqa: BLE001  (reported below)
            results[key] = exc

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for key in range(2):
        assert isinstance(results[key], np.ndarray), results[key]
        assert np.array_equal(results[key], reference)
    with mre.open_patch(PATCH, size=SIZE) as main:

        def foreign():
            try:
                main.render("image")
                results["foreign"] = "rendered"
            except MreError as exc:
                results["foreign"] = str(exc)
        t = threading.Thread(target=foreign)
        t.start()
        t.join()
        assert "thread that opened it" in results["foreign"]
        assert np.array_equal(main.render("image"), reference)  # still fine on its own thread


def test_a_dropped_session_frees_its_textures_and_warns(gpu):
    s = mre.open_patch(PATCH, size=SIZE)
    s.render("image")
    scheduler = s.scheduler
    assert scheduler.states and scheduler.pool.allocated_bytes > 0
    with pytest.warns(ResourceWarning, match=f"the session of {Path(PATCH).name} was not closed"):
        del s
        gc.collect()
    assert not scheduler.states and scheduler.pool.allocated_bytes == 0


def test_a_closed_session_does_not_warn(gpu):
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResourceWarning)
        with mre.open_patch(PATCH, size=SIZE) as s:
            s.render("image")
        del s
        gc.collect()


@pytest.mark.parametrize("size", [(0, 0), (10,), "big", (True, 4), (16385, 8), (2.5, 4)])
def test_bad_sizes_are_clear_errors(size, gpu):
    with pytest.raises(MreError, match="size must be"):
        mre.open_patch(PATCH, size=size)


@pytest.mark.parametrize("frame", ["3", 2.5, None, True])
def test_bad_frames_are_clear_errors(frame, gpu):
    with mre.open_patch(PATCH, size=SIZE) as s:
        with pytest.raises(MreError, match="frame must be a whole number"):
            s.render("image", frame=frame)
        with pytest.raises(MreError, match="seconds must be"):
            s.render("image", seconds=float("nan"))
        assert s.render("image", frame=np.int64(3)).shape == (SIZE[1], SIZE[0], 4)


def test_uploads_normalise_integers_and_refuse_to_cut_channels(tmp_path, gpu):
    from mre_graph import Node, Output, TextureSpec

    seen = {}

    class Upload(Node):
        """Uploads what the test gives it."""
        output = Output("texture")

        def declare(self, env):
            return {"output": TextureSpec(None, seen["format"])}  # sized by the data

        def evaluate(self, ctx):
            image = ctx.upload(seen["pixels"], seen["format"])
            return image

    from mre_graph.registry import build_registry
    registry = build_registry()
    registry.register(Upload, "tests")
    text = "mre: 1\nsettings: {size: [2, 2]}\nnodes: {u: {type: Upload}}\noutputs: {image: u.output}\n"
    with Session.from_text(text, base_dir=tmp_path, registry=registry) as s:
        seen.update(pixels=np.array([[[255, 0, 51, 255]] * 2] * 2, np.uint8), format="rgba32f")
        np.testing.assert_allclose(s.render("image")[0, 0], [1.0, 0.0, 0.2, 1.0], rtol=1e-6)
        s.invalidate()
        seen.update(pixels=np.full((2, 2), 32768, np.uint16), format="r32f")
        got = s.render("image")
        assert got.shape[2] == 1 and abs(got[0, 0, 0] - 32768 / 65535) < 1e-6
        s.invalidate()
        seen.update(pixels=np.zeros((2, 2, 4), np.float32), format="r32f")
        with pytest.raises(Exception, match="channel"):
            s.render("image")


def test_an_array_edited_in_place_is_a_change(gpu):
    """An ``any`` pin keeps a snapshot of an array: setting the same array again after editing it
    in place re-runs what depends on it (before, the identical object read as unchanged)."""
    with Session.from_text("mre: 1\nnodes: {d: {type: FrameDelay}}\noutputs: {x: d.output}\n") as s:
        values = np.array([1.0, 2.0])
        assert s.set("d.initial", [values])
        assert np.array_equal(s.render("x"), [1.0, 2.0])
        values[0] = 5.0
        assert s.set("d.initial", [values])
        assert np.array_equal(s.render("x"), [5.0, 2.0])
        assert not s.set("d.initial", [values])  # unchanged now


def test_a_moderngl_window_app_samples_mres_texture(reference, gpu):
    """A moderngl-window application (its headless window: its own context and framebuffer)
    renders MRE in its context, samples ``session.texture`` into its window and reads the window
    back as MRE's picture quantised to the window's 8 bits; the application's own texture and
    framebuffer binding are as they were."""
    pytest.importorskip("moderngl_window", reason="the host-application example needs moderngl-window (test extra)")
    from moderngl_window.context.headless import Window

    window = Window(size=SIZE, backend="egl", gl_version=(4, 3))
    ctx = window.ctx
    own = ctx.texture((2, 2), 4, data=bytes(range(16)))
    blit = ctx.program(
        vertex_shader="#version 330\nvoid main() { gl_Position = vec4(vec2(gl_VertexID & 1, gl_VertexID >> 1) * 4.0 "
                      "- 1.0, 0.0, 1.0); }",
        fragment_shader="#version 330\nuniform sampler2D image; out vec4 colour;\n"
                        "void main() { colour = texelFetch(image, ivec2(gl_FragCoord.xy), 0); }")
    quad = ctx.vertex_array(blit, [])
    try:
        with mre.open_patch(PATCH, size=SIZE, context=ctx) as s:
            texture = s.texture("image")
            assert isinstance(texture, moderngl.Texture) and texture.size == SIZE
            window.use()
            texture.use(location=0)
            blit["image"] = 0
            quad.render(moderngl.TRIANGLE_STRIP, vertices=3)
            shown = np.frombuffer(window.fbo.read(components=4), np.uint8).reshape(SIZE[1], SIZE[0], 4)[::-1]
            with pytest.raises(MreError, match="not a texture|no output"):
                s.texture("nothing")
        want = np.clip(reference, 0, 1) * 255
        assert np.abs(shown[..., :3] - want[..., :3]).max() <= 0.5 + 1e-3
        assert shown[..., :3].std() > 10  # a picture, not a flat colour
        assert own.read() == bytes(range(16))
        assert ctx.fbo is not None
    finally:
        own.release()
        window.destroy()
        reclaim_current_context()  # nothing is current once the window's context is gone
