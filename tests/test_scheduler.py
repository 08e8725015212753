"""Scheduler: demand pruning, dirty propagation, time, FrameDelay, modules, spreads, reloads."""
from __future__ import annotations

import os
import time

import numpy as np
import pytest

from mre_graph.errors import MreError, NodeError
from mre_graph.imageio import write_exr

TWO_BRANCHES = """
mre: 1
settings: {size: [16, 8]}
nodes:
  pa: {type: Pattern, kind: solid, color_a: [0.5, 0.5, 0.5]}
  ea: {type: Exposure, stops: 1}
  pb: {type: Pattern, kind: noise}
  eb: {type: Exposure, stops: 2}
links:
  - pa.output -> ea.input
  - pb.output -> eb.input
outputs:
  a: ea.output
  b: eb.output
"""


def test_demand_pruning_runs_and_allocates_only_what_an_output_needs(open_text):
    s = open_text(TWO_BRANCHES)
    out = s.render("a")
    assert s.stats.ran == ["pa", "ea"]
    assert s.stats.texture_bytes["live"] == 2 * 16 * 8 * 8  # two RGBA16F textures, nothing for branch b
    np.testing.assert_allclose(out[..., :3], 1.0, rtol=1e-3)
    s.render("b")
    assert s.stats.ran == ["pb", "eb"]  # branch a stays cached, branch b runs for the first time
    s.render(["a", "b"])
    assert s.stats.ran == [] and s.stats.cached == 4


CHAIN = """
mre: 1
settings: {size: [8, 8]}
nodes:
  pat: {type: Pattern, kind: solid, color_a: [0.25, 0.25, 0.25]}
  e1: {type: Exposure, stops: 0}
  e2: {type: Exposure, stops: 1}
  side: {type: Pattern, kind: checker}
  e3: {type: Exposure, stops: 0}
links:
  - pat.output -> e1.input
  - e1.output -> e2.input
  - side.output -> e3.input
outputs:
  main: e2.output
  side: e3.output
"""


def test_setting_a_pin_reruns_exactly_that_node_and_its_descendants(open_text):
    s = open_text(CHAIN)
    s.render()
    assert sorted(s.stats.ran) == ["e1", "e2", "e3", "pat", "side"]
    assert s.set("e1.stops", 2.0) is True
    out = s.render()
    assert s.stats.ran == ["e1", "e2"]
    np.testing.assert_allclose(out["main"][..., :3], 0.25 * 8, rtol=1e-3)
    assert s.set("e1.stops", 2.0) is False  # same value: nothing is dirty
    s.render()
    assert s.stats.ran == []
    s.set("pat.color_a", [1, 1, 1])
    s.render()
    assert s.stats.ran == ["pat", "e1", "e2"]


def test_set_validates_values(open_text):
    s = open_text(CHAIN)
    with pytest.raises(MreError, match="finite number"):
        s.set("e1.stops", float("nan"))
    with pytest.raises(MreError, match="no input pin 'stop'"):
        s.set("e1.stop", 1)
    with pytest.raises(MreError, match="no node 'e9'"):
        s.set("e9.stops", 1)
    with pytest.raises(MreError, match="linked from pat.output; the link wins"):
        s.set("e1.input", 1)



def test_an_optional_pin_set_back_to_none_is_unset_again(open_text, tmp_path):
    """A mesh file set on a Mesh node and cleared again (None, YAML's null) draws the node's
    primitive as before; a pin whose default is a value still refuses None."""
    import trimesh

    trimesh.creation.icosphere(subdivisions=1, radius=0.4).export(tmp_path / "ball.glb")
    s = open_text("""
        mre: 1
        settings: {size: [48, 32]}
        nodes:
          cam: {type: Camera, position: [0, 0, 3]}
          box: {type: Mesh, primitive: box}
          sun: {type: DirectionalLight}
          front: {type: FillFront}
        links: [box.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light]
        outputs: {color: front.color}
    """)
    primitive = s.render()["color"]
    assert s.set("box.file", "ball.glb") is True
    ball = s.render()["color"]
    assert np.abs(ball - primitive).max() > 0.1  # the sphere, not the box
    assert s.set("box.file", None) is True and s.set("box.file", None) is False
    np.testing.assert_array_equal(s.render()["color"], primitive)
    s.set_from_text("box.file=ball.glb")
    s.set_from_text("box.file=null")
    np.testing.assert_array_equal(s.render()["color"], primitive)
    with pytest.raises(MreError, match="box.*primitive|primitive"):
        s.set("box.primitive", None)

TIMED = """
mre: 1
settings: {size: [8, 8], fps: 10}
nodes:
  lfo: {type: LFO, period: 1.0}
  v: {type: Value}
  gain: {type: Math, op: multiply, b: 2}
  pat: {type: Pattern}
  e: {type: Exposure}
links:
  - lfo.output -> v.value
  - v.output -> gain.a
  - pat.output -> e.input
outputs:
  value: gain.output
  image: e.output
"""


def test_time_dependent_nodes_rerun_each_frame_and_static_siblings_do_not(open_text):
    s = open_text(TIMED)
    for frame in range(5):
        out = s.render(frame=frame)
        assert out["value"] == pytest.approx(2 * (frame / 10.0))
        if frame == 0:
            assert sorted(s.stats.ran) == ["e", "gain", "lfo", "pat", "v"]
        else:
            assert s.stats.ran == ["lfo", "v", "gain"]


def test_unchanged_value_outputs_do_not_dirty_downstream(open_text):
    s = open_text("""
        mre: 1
        nodes:
          lfo: {type: LFO, period: 0.5, shape: square}
          m: {type: Math, a: 1}
        links: [lfo.output -> m.b]
        outputs: {x: m.output}
        """)
    values = []
    for frame in range(4):  # fps 30: the square wave stays 1 for the first 7 frames
        values.append(s.render(frame=frame)["x"])
        if frame > 0:
            assert s.stats.ran == ["lfo"]
    assert values == [2.0] * 4


def test_frame_delay_counter(open_text):
    s = open_text("""
        mre: 1
        nodes:
          count: {type: Math, op: add, b: 1}
          prev: {type: FrameDelay, initial: 0}
        links:
          - prev.output -> count.a
          - count.output -> prev.input
        outputs: {n: count.output}
        """)
    assert [s.render(frame=f)["n"] for f in range(5)] == [1.0, 2.0, 3.0, 4.0, 5.0]


def test_frame_delay_is_last_frames_value(open_text):
    s = open_text("""
        mre: 1
        settings: {fps: 4}
        nodes:
          t: {type: Time}
          fd: {type: FrameDelay, initial: -1}
        links: [t.seconds -> fd.input]
        outputs: {now: t.seconds, before: fd.output}
        """)
    got = [s.render(frame=f) for f in range(4)]
    assert [g["now"] for g in got] == [0.0, 0.25, 0.5, 0.75]
    assert [g["before"] for g in got] == [-1, 0.0, 0.25, 0.5]


def test_texture_feedback_converges_like_the_float64_recurrence(open_text, gpu):
    s = open_text("""
        mre: 1
        settings: {size: [5, 3]}
        nodes:
          src: {type: Pattern, kind: solid, color_a: [0.8, 0.4, 0.2, 1]}
          mix: {type: Blend, mode: mix, amount: 0.75}
          fd: {type: FrameDelay, initial: 0.1}
        links:
          - src.output -> mix.a
          - fd.output -> mix.b
          - mix.output -> fd.input
        outputs: {image: mix.output}
        """)
    target = np.array([0.8, 0.4, 0.2, 1.0])
    ref = np.full(4, 0.1)  # frame 0 mixes with the 1x1 initial texture
    live = []
    for frame in range(12):
        img = s.render(frame=frame)["image"]
        ref = 0.25 * target + 0.75 * ref
        assert img.shape == (3, 5, 4)
        np.testing.assert_allclose(img, np.broadcast_to(ref, img.shape), rtol=2e-3, atol=1e-3)
        live.append(s.scheduler.pool.live_bytes)
    assert live[-1] == live[-2]  # feedback does not leak textures


def test_spreads_slice_with_modulo(open_text):
    s = open_text("""
        mre: 1
        nodes:
          m: {type: Math, a: [1, 2, 3], b: [10, 20]}
        outputs: {x: m.output}
        """)
    assert s.render()["x"] == [11.0, 22.0, 13.0]


def test_empty_spread_gives_empty_output(open_text):
    s = open_text("""
        mre: 1
        nodes:
          m: {type: Math, a: [], b: [10, 20]}
        outputs: {x: m.output}
        """)
    assert s.render()["x"] == []


def test_texture_spreads(open_text):
    s = open_text("""
        mre: 1
        settings: {size: [4, 4]}
        nodes:
          p: {type: Pattern, kind: solid, color_a: [0.5, 0.5, 0.5]}
          e: {type: Exposure, stops: [0, 1, 2]}
        links: [p.output -> e.input]
        outputs: {x: e.output}
        """)
    images = s.render()["x"]
    assert len(images) == 3
    for k, img in enumerate(images):
        np.testing.assert_allclose(img[..., 0], 0.5 * 2 ** k, rtol=1e-3)


def test_module_by_path_and_by_name(sessions, tmp_path, write_patch, gpu):
    module = """
        mre: 1
        description: doubles an image's brightness twice over
        nodes:
          first: {type: Exposure, stops: 1}
          second: {type: Exposure, stops: 1}
        links: [first.output -> second.input]
        inputs: {image: first.input, stops: [first.stops, second.stops]}
        outputs: {image: second.output}
        """
    write_patch(module, "lib/Brighten.yaml")
    main = write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes:
          p: {type: Pattern, kind: solid, color_a: [0.1, 0.1, 0.1]}
          byname: {type: Brighten}
          bypath: {type: lib/Brighten.yaml, stops: 2}
        links:
          - p.output -> byname.image
          - p.output -> bypath.image
        outputs: {a: byname.image, b: bypath.image}
        """)
    s = sessions.open(main, plugins=[tmp_path / "lib"])
    assert {"byname/first", "byname/second", "bypath/first", "bypath/second"} <= set(s.graph.nodes)
    out = s.render()
    np.testing.assert_allclose(out["a"][..., 0], 0.4, rtol=1e-3)
    np.testing.assert_allclose(out["b"][..., 0], 1.6, rtol=1e-3)
    s.set("byname.stops", 0)  # an exposed input fans out to both inner pins
    out = s.render()
    assert sorted(s.stats.ran) == ["byname/first", "byname/second"]
    np.testing.assert_allclose(out["a"][..., 0], 0.1, rtol=1e-3)


def test_reload_reruns_only_changed_nodes(sessions, write_patch, gpu):
    path = write_patch(CHAIN)
    s = sessions.open(path)
    s.render()
    path.write_text(CHAIN.replace("e2: {type: Exposure, stops: 1}", "e2: {type: Exposure, stops: 3}"))
    s.reload()
    out = s.render()
    assert s.stats.ran == ["e2"]
    np.testing.assert_allclose(out["main"][..., 0], 0.25 * 8, rtol=1e-3)


def test_changed_input_file_reruns_its_reader(tmp_path, open_text):
    image = tmp_path / "in.exr"
    write_exr(image, np.full((2, 3, 4), 0.5, np.float32))
    s = open_text("""
        mre: 1
        nodes:
          img: {type: LoadImage, path: in.exr}
          e: {type: Exposure, stops: 1}
        links: [img.output -> e.input]
        outputs: {x: e.output}
        """)
    np.testing.assert_allclose(s.render()["x"][..., 0], 1.0, rtol=1e-3)
    s.render()
    assert s.stats.ran == []
    time.sleep(0.01)
    write_exr(image, np.full((2, 3, 4), 2.0, np.float32))
    os.utime(image, ns=(time.time_ns(), time.time_ns()))
    out = s.render()
    assert s.stats.ran == ["img", "e"]
    np.testing.assert_allclose(out["x"][..., 0], 4.0, rtol=1e-3)


def test_node_error_names_node_pin_and_file(tmp_path, open_text):
    s = open_text("""
        mre: 1
        nodes:
          img: {type: LoadImage, path: missing.png}
        outputs: {x: img.output}
        """)
    with pytest.raises(NodeError) as info:
        s.render()
    d = info.value.diagnostics[0]
    assert d.node == "img" and d.pin == "path" and "missing.png" in d.message and d.location.line == 3


def test_outputs_that_nobody_consumes_are_released(open_text, gpu):
    s = open_text("""
        mre: 1
        settings: {size: [32, 32]}
        nodes:
          img: {type: Pattern}
          lfo: {type: LFO}
          v: {type: Vector}
        links: [lfo.output -> v.x]
        outputs: {x: v.xy, image: img.output}
        """)
    assert s.render("x") == (0.0, 0.0)
    assert s.stats.texture_bytes["live"] == 0  # the pattern is not demanded, nothing allocated
