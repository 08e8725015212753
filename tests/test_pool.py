"""Texture pool: textures are reused, and peak bytes stay at the live set over many frames."""
from __future__ import annotations

import numpy as np


def _chain(n: int) -> str:
    nodes = "\n".join(f"  e{i}: {{type: Exposure, stops: 0}}" for i in range(n))
    links = "\n".join(f"  - e{i}.output -> e{i + 1}.input" for i in range(n - 1))
    stops = "\n".join(f"  - lfo.output -> e{i}.stops" for i in range(n))
    return f"""
mre: 1
settings: {{size: [64, 32]}}
nodes:
  pat: {{type: Pattern, kind: solid, color_a: [0.5, 0.5, 0.5]}}
  lfo: {{type: LFO, period: 2}}
{nodes}
links:
  - pat.output -> e0.input
{links}
{stops}
outputs: {{image: e{n - 1}.output}}
"""


def test_animated_chain_ping_pongs_two_textures_over_100_frames(open_text, gpu):
    tex_bytes = 64 * 32 * 8
    s = open_text(_chain(10))
    pool = s.scheduler.pool
    created0 = pool.created
    live_set = 3 * tex_bytes  # the cached pattern + the two textures a chain step reads and writes
    peaks = []
    for frame in range(100):
        img = s.render("image", frame=frame)
        lfo = (frame / 30.0) / 2.0 % 1.0
        np.testing.assert_allclose(img[0, 0, 0], 0.5 * 2 ** (10 * lfo), rtol=10 * 2 ** -11)  # 10 fp16 roundings
        peaks.append(s.stats.texture_bytes["peak"])
        assert s.stats.texture_bytes["live"] <= live_set
    assert max(peaks) <= live_set, peaks[:3]
    assert pool.created - created0 == 3  # all later frames reuse pooled textures
    assert s.stats.texture_bytes["pooled"] <= live_set


def test_rerunning_a_static_node_reuses_its_texture(open_text, gpu):
    s = open_text("""
        mre: 1
        settings: {size: [16, 16]}
        nodes:
          p: {type: Pattern}
          e: {type: Exposure}
        links: [p.output -> e.input]
        outputs: {x: e.output}
        """)
    s.render()
    created = s.scheduler.pool.created
    for stops in range(1, 20):
        s.set("e.stops", float(stops))
        s.render()
        assert s.stats.ran == ["e"]
    assert s.scheduler.pool.created == created
    assert s.stats.texture_bytes["new"] == 0


def test_idle_free_textures_are_destroyed_after_a_resize(open_text, gpu):
    s = open_text("""
        mre: 1
        nodes:
          p: {type: Pattern}
        outputs: {x: p.output}
        """)
    s.size = (32, 32)
    s.render()
    s.size = (8, 8)
    for _ in range(4):
        s.render()
    assert not s.scheduler.pool._free.get(((32, 32), "rgba16f"))


def test_lean_policy_frees_shapes_the_frame_asks_for_no_more(gpu):
    """Two animated blurs of different sizes: each allocates a scratch texture of its own size. Reuse keeps
    the first scratch allocated while the second blur runs; lean frees it after its last use
    (learned from the previous frame), so the peak drops by its size and the pixels stay the same."""
    from mre_graph.session import Session
    text = """
mre: 1
settings: {size: [64, 64]}
nodes:
  a: {type: Pattern, kind: noise, width: 64, height: 64}
  big: {type: Blur, radius: 2}
  c: {type: Pattern, kind: noise, width: 16, height: 16}
  small: {type: Blur, radius: 2}
  lfo: {type: LFO}
  ea: {type: Exposure}
  ec: {type: Exposure}
links: [a.output -> ea.input, ea.output -> big.input, c.output -> ec.input, ec.output -> small.input,
        lfo.output -> ea.stops, lfo.output -> ec.stops]
outputs: {x: big.output, y: small.output}
"""
    results, peaks = {}, {}
    for policy in ("reuse", "lean"):
        with Session.from_text(text, memory=policy) as s:
            for frame in range(3):
                s.invalidate()
                results[policy] = s.render(["x", "y"], frame=frame)
            peaks[policy] = s.stats.texture_bytes["peak"]
    for name in ("x", "y"):
        np.testing.assert_array_equal(results["reuse"][name], results["lean"][name])
    assert peaks["lean"] < peaks["reuse"]  # what the first branch released is freed before the second runs


def test_a_static_nodes_scratch_is_freed_and_an_animated_ones_kept(open_text, gpu):
    """Under the default policy a node that does not re-run every frame gives its scratch
    texture back to the GPU at once (its next run is an edit away); one that re-runs every frame
    keeps it pooled, so steady frames allocate nothing."""
    text = """
mre: 1
settings: {size: [64, 64]}
nodes:
  a: {type: Pattern, kind: noise, width: 64, height: 64}
  still: {type: Blur, radius: 2}
  c: {type: Pattern, kind: noise, width: 32, height: 32}
  moving: {type: Blur, radius: 2}
  lfo: {type: LFO}
  e: {type: Exposure}
links: [a.output -> still.input, c.output -> e.input, e.output -> moving.input, lfo.output -> e.stops]
outputs: {x: still.output, y: moving.output}
"""
    s = open_text(text)
    pool = s.scheduler.pool
    s.render(["x", "y"], frame=0)
    free = {key: len(v) for key, v in pool._free.items() if v}
    # the animated branch's three textures (exposure, blur output, scratch) wait for the next frame;
    # the still blur's scratch is gone: its pattern and output stay cached, nothing else of 64x64
    assert free == {((32, 32), "rgba16f"): 3}
    kernels = 2 * 5 * 4  # each blur's 5 taps, kept as a 1x5 r32f texture
    assert pool.allocated_bytes == 64 * 64 * 8 * 2 + 32 * 32 * 8 * 4 + kernels
    created = pool.created
    for frame in range(1, 6):
        s.render(["x", "y"], frame=frame)
    assert pool.created == created  # steady frames reuse the moving blur's textures
    s.set("still.radius", 3)
    s.render(["x", "y"], frame=6)
    assert pool.created == created + 2  # the edit allocates the still blur's scratch again (and its new kernel)
    assert not pool._free.get(((64, 64), "rgba16f"))



def test_a_nodes_released_scratch_serves_its_own_later_requests_then_is_freed(gpu):
    """Scratch released while a static node runs goes back to the GPU when its run ends, not at
    once: a request of the same shape later in the same run takes it again (no second texture)."""
    from mre_graph.gl.textures import TexturePool
    pool = TexturePool(gpu.ctx)
    pool.scratch = "node"
    a = pool.acquire((8, 8), "depth32f")
    a.release()
    b = pool.acquire((8, 8), "depth32f")
    assert b is a and pool.created == 1
    b.release()
    c = pool.acquire((4, 4), "rgba16f")
    c.release()
    pool.end_node()
    assert pool.allocated_bytes == 0 and pool.scratch == "pool"
    assert not any(pool._free.values())


def test_small_scratch_is_kept_in_a_steady_stream_and_dropped_when_it_ends(gpu):
    """In steady mode a released texture of at most small_bytes is kept for the node's next run and
    a larger one freed at the run's end; drop_kept frees what was kept."""
    from mre_graph.gl.textures import TexturePool
    pool = TexturePool(gpu.ctx)
    pool.scratch, pool.small_bytes = "steady", 16 * 16
    small, large = pool.acquire((4, 4), "rgba16f"), pool.acquire((16, 16), "rgba16f")
    small.release()
    large.release()
    pool.end_node()
    assert pool.allocated_bytes == small.nbytes and small.kept
    pool.end_frame()
    assert pool.acquire((4, 4), "rgba16f") is small and not small.kept
    small.release()  # released in "pool" mode: an ordinary free texture, not kept
    pool.scratch = "steady"
    pool.acquire((4, 4), "rgba16f").release()
    pool.end_node()
    pool.drop_kept()
    assert pool.allocated_bytes == 0


def _camera_stream(session, frames: int, start: int = 0) -> tuple[list, list]:
    """Camera-only frames of an orbit: the images, and the textures each frame made."""
    images, made = [], []
    for i in range(start, start + frames):
        session.set("camera.position", [7.0 + 0.05 * i, 4.5, 9.0])
        created = session.scheduler.pool.created
        images.append(session.render("image"))
        made.append(session.scheduler.pool.created - created)
    return images, made


def test_a_steady_orbit_makes_only_its_large_scratch_and_renders_the_same(gpu):
    """mre.yaml orbited: once the stream is steady, a frame makes only the scratch larger than one
    byte a pixel, a third or less of what freeing all scratch makes, and the images are the same
    bit for bit (a reused texture's old contents never show); the memory stays near the live set."""
    from mre_graph.resources import resource_dir
    from mre_graph.session import Session
    images, made, peaks = {}, {}, {}
    for keep in (True, False):
        with Session.open(resource_dir("patches") / "mre.yaml", size=(96, 54)) as s:
            s.scheduler.steady_scratch = keep
            s.render("image")
            images[keep], made[keep] = _camera_stream(s, 8)
            peaks[keep] = s.stats.texture_bytes["peak"]
    for a, b in zip(images[True], images[False]):
        np.testing.assert_array_equal(a, b)
    assert made[False][-1] > 0 and made[True][-1] <= made[False][-1] / 3, made
    assert made[True][-1] == made[True][-2]  # steady
    assert peaks[True] <= 1.1 * peaks[False]


def test_an_edit_that_re_runs_more_drops_the_kept_scratch_first(gpu):
    """After a steady orbit, moving the light re-runs the shadow map first: what the orbit kept is
    freed before it runs, so that frame's peak is no higher than with nothing ever kept."""
    from mre_graph.resources import resource_dir
    from mre_graph.session import Session
    peaks = {}
    for keep in (True, False):
        with Session.open(resource_dir("patches") / "mre.yaml", size=(96, 54)) as s:
            s.scheduler.steady_scratch = keep
            s.render("image")
            _camera_stream(s, 6)
            kept = sum(t.nbytes for free in s.scheduler.pool._free.values() for t in free if t.kept)
            assert (kept > 0) == keep
            s.invalidate()
            s.render("image")
            peaks[keep] = s.stats.texture_bytes["peak"]
    assert peaks[True] <= peaks[False]


def test_a_signal_in_the_middle_of_releasing_outputs_never_releases_a_texture_twice(open_text, gpu):
    """Ctrl-C can land between two releases of a node's outputs (an interrupted sequence does):
    closing the session afterwards must not release the first one again."""
    import pytest

    s = open_text("""
        mre: 1
        settings: {size: [8, 8]}
        nodes:
          p: {type: Pattern, kind: solid, color_a: [[1, 0, 0], [0, 1, 0]]}
          e: {type: Exposure, stops: 1}
        links: [p.output -> e.input]
        outputs: {x: e.output}
        """)
    s.render()
    pool = s.scheduler.pool
    release, calls = pool.release, []

    def interrupted(tex):
        release(tex)
        calls.append(tex)
        if len(calls) == 1:
            raise KeyboardInterrupt

    pool.release = interrupted
    with pytest.raises(KeyboardInterrupt):
        s.close()
    del pool.release
    s.close()  # the rest is released, nothing twice
    assert s.closed


def test_render_targets_over_pooled_textures_share_one_framebuffer_until_one_is_destroyed(gpu):
    """A pass drawing into the same pooled textures frame after frame makes one framebuffer; the
    viewport a draw narrowed is reset for the next user; destroying any attachment releases it
    (a kept framebuffer would keep the texture's memory alive); textures outside the pool get a
    framebuffer of their own, released with the target."""
    from mre_graph.gl.targets import RenderTarget
    from mre_graph.gl.textures import TexturePool

    pool = TexturePool(gpu.ctx)
    colour, normal, depth = (pool.acquire((40, 30), f) for f in ("rgba16f", "rgba16f", "depth32f"))
    first = RenderTarget(gpu.ctx, [colour, normal], depth)
    first.viewport = (0, 0, 10, 10)
    first.release()
    again = RenderTarget(gpu.ctx, [colour, normal], depth)
    assert again.fbo is first.fbo and again.viewport == (0, 0, 40, 30)
    again.clear((0.25, 0.5, 0.75, 1.0))
    np.testing.assert_array_equal(normal.read()[0, 0], [0.25, 0.5, 0.75, 1.0])
    assert RenderTarget(gpu.ctx, [normal, colour], depth).fbo is not first.fbo  # attachment order counts
    assert RenderTarget(gpu.ctx, [colour, normal]).fbo is not first.fbo
    normal.release()
    pool.clear()  # the free normal texture destroyed: every framebuffer it was in goes with it
    assert type(first.fbo.mglo).__name__ == "InvalidObject"  # released
    assert all(normal.serial not in key for key in pool._framebuffers)
    other = pool.acquire((40, 30), "rgba16f")
    assert RenderTarget(gpu.ctx, [colour, other], depth).fbo is not first.fbo
    assert not RenderTarget(gpu.ctx, [], depth).owned  # a single pooled attachment is shared too
    image = gpu.image_texture(np.zeros((8, 8, 4), np.uint8), mipmaps=False)  # not the pool's
    own = RenderTarget(gpu.ctx, [image])
    assert own.owned
    own.release()
    assert type(own.fbo.mglo).__name__ == "InvalidObject"
    image.release()
    for tex in (colour, other, depth):
        tex.release()


def test_a_steady_orbit_makes_its_framebuffers_once_and_closing_frees_them(gpu):
    """Camera-only frames of the default patch, rasterised in compute shaders as on NVIDIA, resolve
    into the same pooled MRT targets frame after frame: after the first frames a framebuffer is
    made only with a texture made anew (the large scratch a re-run node frees each frame), and
    closing the session leaves none behind."""
    import moderngl

    from mre_graph.resources import resource_dir
    from mre_graph.session import Session

    session = Session.open(resource_dir("patches") / "mre.yaml", size=(96, 54), context=gpu.ctx, pass_mode="compute")
    session.set("front.raster", "compute")
    pool = session.scheduler.pool
    made = []
    framebuffer = moderngl.Context.framebuffer

    def counted(ctx, *args, **kwargs):
        made.append(1)
        return framebuffer(ctx, *args, **kwargs)
    try:
        for i in range(4):
            session.set("camera.position", [7.0 + 0.1 * i, 4.5, 9.0])
            session.render("image")
        kept = len(pool._framebuffers)
        moderngl.Context.framebuffer = counted
        before = pool.created
        for i in range(4):
            session.set("camera.position", [7.5 + 0.1 * i, 4.5, 9.0])
            session.render("image")
        created = pool.created - before  # textures made anew (large scratch) bring framebuffers of their own
        assert kept > 0 and len(made) <= created
    finally:
        moderngl.Context.framebuffer = framebuffer
        session.close()
    assert pool._framebuffers == {}
