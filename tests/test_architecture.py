"""The engine's seams: planning needs no GL, staleness is one decision, pin types own their
behaviour, nodes reach the GPU only through EvalContext, misspelled uniforms are errors."""
from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import moderngl
import pytest

from mre_graph.cache import stale_reason
from mre_graph.errors import NodeError
from mre_graph.graph import build_graph
from mre_graph.patch import load_patch_text
from mre_graph.pins import TYPES, Input
from mre_graph.plan import make_plan
from mre_graph.registry import build_registry
from mre_graph.resources import resource_dir
from mre_graph.spreads import evaluate_spread, slice_count

REGISTRY = build_registry()

PATCH = """
mre: 1
nodes:
  lfo: {type: LFO}
  pat: {type: Pattern}
  e1: {type: Exposure}
  e2: {type: Exposure}
  spare: {type: Exposure}
  delay: {type: FrameDelay, initial: 0}
  math: {type: Math}
links:
  - pat.output -> e1.input
  - lfo.output -> e1.stops
  - e1.output -> e2.input
  - pat.output -> spare.input
  - math.output -> delay.input
  - delay.output -> math.a
outputs:
  image: e2.output
  value: math.output
"""


@pytest.fixture
def no_gl(monkeypatch):
    """Any attempt to create a GL context fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("planning must not create a GL context")
    monkeypatch.setattr(moderngl, "create_standalone_context", refuse)


def graph_of(text: str):
    return build_graph(load_patch_text(textwrap.dedent(text), "p.yaml"), REGISTRY)


def test_planning_needs_no_gl(no_gl):
    graph = graph_of(PATCH)
    plan = make_plan(graph, ("image",))
    # 'spare' and the value branch are not needed; e1's inputs come in pin order, each just before it
    assert plan.order == ("pat", "lfo", "e1", "e2")
    assert plan.inputs["e1"] == [("input", "pat", "output"), ("stops", "lfo", "output")]
    assert plan.readers == {"lfo": 1, "pat": 1, "e1": 1, "e2": 0}
    assert plan.wanted["pat"] == {"output"} and plan.wanted["e2"] == {"output"}
    assert plan.volatile == {"lfo", "e1", "e2"}  # time-dependent and downstream
    assert plan.held == {"e2"}
    assert plan.linked_types["e1"] == {"input": "texture", "stops": "float"}


def test_planning_a_feedback_loop(no_gl):
    plan = make_plan(graph_of(PATCH), ("value",))
    assert set(plan.order) == {"delay", "math"} and plan.order.index("delay") < plan.order.index("math")
    assert plan.delayed["delay"] == [("input", "math", "output")]
    assert "math" in plan.held  # read by the FrameDelay after the frame
    assert plan.readers["math"] == 0  # the delayed link is not an in-frame reader


def test_planning_lazy_inputs(no_gl):
    plan = make_plan(graph_of("""
        mre: 1
        nodes:
          scene: {type: Mesh}
          cam: {type: Camera}
          sun: {type: DirectionalLight}
          map: {type: VSMShadowMap}
          front: {type: FillFront}
        links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light,
                scene.scene -> map.scene, sun.light -> map.light, map.moments -> front.shadow]
        outputs: {color: front.color}
        """), ("color",))
    assert plan.lazy["front"] == [("shadow", "map", "moments")]
    assert ("shadow", "map", "moments") not in plan.inputs["front"]


def test_stale_reason_is_one_decision(tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("a")
    from mre_graph.cache import FrameStamps, file_stamp
    fresh = dict(has_outputs=True, edited=False, time_dependent=False, lazy_changed=False, new_outputs_wanted=False,
                 upstream_changed=False, files={f: file_stamp(f)}, stamps=FrameStamps())
    assert stale_reason(**fresh) is None
    for key, value, reason in [("has_outputs", False, "not evaluated yet"), ("edited", True, "a pin changed"),
                               ("time_dependent", True, "depends on time"),
                               ("lazy_changed", True, "reads other lazy inputs"),
                               ("new_outputs_wanted", True, "an output is newly wanted"),
                               ("upstream_changed", True, "an input changed")]:
        assert stale_reason(**dict(fresh, **{key: value})) == reason
    f.write_text("changed")
    assert stale_reason(**fresh) is None  # stamps are taken once a frame: this frame's still holds
    assert stale_reason(**dict(fresh, stamps=FrameStamps())) == "a file changed"  # the next frame looks again


def test_spread_slicing():
    decls = {"a": Input("float", 0.0), "b": Input("float", 0.0), "all": Input("float", [0.0], spread=True)}
    args = {"a": [1.0, 2.0, 3.0], "b": [10.0], "all": [7.0, 8.0]}
    assert slice_count(args, decls) == 3
    from mre_graph.pins import Output
    out = evaluate_spread(lambda a, b, all: a + b + len(all), args, decls, {"x": Output("float")})
    assert out == ({"x": [13.0, 14.0, 15.0]}, 3)
    assert slice_count(dict(args, b=[]), decls) == 0  # an empty spread gives empty outputs


def test_pin_types_own_paths_and_spread_detection(tmp_path):
    path = TYPES["path"]
    assert path.resolve("a/b.png", tmp_path) == str((tmp_path / "a/b.png").resolve())
    assert list(path.watched_files(str(tmp_path / "x"))) == [tmp_path / "x"]
    assert TYPES["vec3"].is_single([1, 2, 3]) and not TYPES["vec3"].is_single([[1, 2, 3], [4, 5, 6]])
    assert TYPES["mat4"].is_single([[1, 0, 0, 0]] * 4) and TYPES["mat4"].is_single([0.0] * 16)
    assert not TYPES["float"].is_single([1.0, 2.0])
    decl = Input("path", None)
    assert decl.validate_literal(["x.png", "y.png"], tmp_path) == [str(tmp_path / "x.png"), str(tmp_path / "y.png")]


def test_engine_code_outside_pins_does_not_test_type_names():
    root = Path(__file__).resolve().parents[1]
    offenders = [str(p.relative_to(root)) for p in (root / "mre_graph").rglob("*.py")
                 if p.name != "pins.py" and re.search(r"type\.name == [\"'](path|mat4)", p.read_text())]
    assert offenders == []


def test_built_in_nodes_reach_the_gpu_only_through_the_context():
    offenders = [f"{p.name}:{i + 1}" for p in resource_dir("nodes").glob("*.py")
                 for i, line in enumerate(p.read_text().splitlines()) if re.search(r"ctx\.(gl|gpu)\b", line)]
    assert offenders == []


def test_tests_and_benchmarks_are_not_importable_as_package_modules():
    assert importlib.util.find_spec("mre_graph.tests") is None
    assert importlib.util.find_spec("mre_graph.benchmarks") is None


PLUGIN = '''
from mre_graph import Input, Node, Output

class Tint(Node):
    """Multiplies by a gain."""
    input = Input("texture")
    gain = Input("float", 2.0)
    uniform_name = Input("string", "gain")
    output = Output("texture")

    def declare(self, env, input, **pins):
        return {"output": env.like(input)}  # the input's size and format

    def evaluate(self, ctx, input, gain, uniform_name):
        out = ctx.texture(input.size, input.format)
        ctx.run_pass("tint.glsl", out, inputs={"src": input}, uniforms={uniform_name: gain})
        return out
'''
SHADER = """
uniform sampler2D src;
uniform float gain;
uniform float unused_but_declared;
vec4 mre_pixel(ivec2 p) { return texelFetch(src, p, 0) * gain; }
"""


@pytest.mark.parametrize("mode", ["fragment", "compute"])
def test_a_misspelled_uniform_is_an_error_naming_node_and_name(sessions, tmp_path, gpu, mode):
    (tmp_path / "tint.py").write_text(PLUGIN)
    (tmp_path / "tint.glsl").write_text(SHADER)
    text = """
mre: 1
settings: {size: [4, 4]}
nodes:
  p: {type: Pattern, kind: solid, color_a: [0.25, 0.25, 0.25]}
  t: {type: Tint, uniform_name: NAME}
links: [p.output -> t.input]
outputs: {x: t.output}
"""
    good = sessions.text(text.replace("NAME", "gain"), base_dir=tmp_path, plugins=[tmp_path], pass_mode=mode)
    assert good.render("x")[0, 0, 0] == pytest.approx(0.5, rel=1e-3)
    # declared but optimised away by the driver: allowed
    unused = sessions.text(text.replace("NAME", "unused_but_declared"), base_dir=tmp_path, plugins=[tmp_path],
                               pass_mode=mode)
    unused.render("x")
    bad = sessions.text(text.replace("NAME", "gian"), base_dir=tmp_path, plugins=[tmp_path], pass_mode=mode)
    with pytest.raises(NodeError) as info:
        bad.render("x")
    d = info.value.diagnostics[0]
    assert (d.node, d.code) == ("t", "undeclared-uniform") and "'gian'" in d.message and "gain" in d.message


def test_validate_json_gives_codes(tmp_path, mre):
    (tmp_path / "p.yaml").write_text("mre: 1\nnodes:\n  a: {type: Valeu}\n  e: {type: Exposure, stops: x}\n"
                                     "outputs: {x: a.output}\n")
    r = mre("validate", "p.yaml", "--json")
    assert r.returncode == 1
    report = json.loads(r.stdout)
    assert not report["ok"]
    assert sorted((p["code"], p["node"], p["line"]) for p in report["problems"]) == [
        ("bad-value", "e", 4), ("missing-input", "e", 4), ("unknown-node-type", "a", 3)]
    (tmp_path / "ok.yaml").write_text("mre: 1\nnodes: {a: {type: Value}}\noutputs: {x: a.output}\n")
    r = mre("validate", "ok.yaml", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["ok"] is True


def test_a_source_checkout_first_on_the_path_still_finds_its_nodes(tmp_path):
    """Ray's workers put the driver's working folder first on sys.path: run in a checkout,
    they import its mre_graph/, whose nodes, shaders and patches sit beside it, not inside."""
    checkout = Path(__file__).resolve().parents[1]
    probe = ("import mre_graph, mre_graph.nodes.luminance as lum, mre_graph.resources as r, importlib.util as u;"
             "print(mre_graph.__file__); print(lum.__file__); print(r.resource_dir('shaders'));"
             "print(r.default_patch().is_file(), u.find_spec('mre_graph.tests') is None)")
    out = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env={**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(checkout), os.environ.get("PYTHONPATH")]))}, capture_output=True, text=True, check=True).stdout.split("\n")
    assert Path(out[0]) == checkout / "mre_graph" / "__init__.py"
    assert Path(out[1]) == checkout / "nodes" / "luminance.py"
    assert Path(out[2]) == checkout / "shaders"
    assert out[3] == "True True"


def test_every_diagnostic_code_is_one_registered_and_documented_code():
    from mre_graph.errors import CODE_DOCS, Code, Diagnostic

    root = Path(__file__).resolve().parents[1]
    table = re.findall(r"^\| `([a-z0-9-]+)` \|", (root / "docs" / "errors.md").read_text(), re.M)
    assert table == [c.value for c in Code] and set(CODE_DOCS) == set(Code)
    free = [f"{p.relative_to(root)}:{i + 1}" for p in [*(root / "mre_graph").rglob("*.py"), *(root / "nodes").glob("*.py")]
            for i, line in enumerate(p.read_text().splitlines()) if re.search(r"\bcode=[\"']", line)]
    assert free == []  # call sites name Code members, not strings
    assert Diagnostic("x", code="cycle").code is Code.CYCLE and f"{Code.CYCLE}" == "cycle"
    with pytest.raises(ValueError):
        Diagnostic("x", code="no-such-code")
