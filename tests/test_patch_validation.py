"""Patch loading and validation: every error kind names file, line, column, node and pin."""
from __future__ import annotations

import textwrap

import pytest

from mre_graph.errors import PatchError
from mre_graph.graph import build_graph
from mre_graph.patch import load_patch_file, load_patch_text
from mre_graph.registry import build_registry

REGISTRY = build_registry()


def errors_of(text: str, file: str = "p.yaml"):
    with pytest.raises(PatchError) as info:
        build_graph(load_patch_text(textwrap.dedent(text).lstrip("\n"), file), REGISTRY)
    return info.value.diagnostics


def only(text: str):
    diags = errors_of(text)
    assert len(diags) == 1, [str(d) for d in diags]
    return diags[0]


def build(text: str):
    return build_graph(load_patch_text(textwrap.dedent(text).lstrip("\n"), "p.yaml"), REGISTRY)


GOOD = """
mre: 1
nodes:
  pat: {type: Pattern, kind: checker}
  exp: {type: Exposure, stops: 1.0}
links:
  - pat.output -> exp.input
outputs:
  image: exp.output
"""


def test_good_patch_builds():
    graph = build(GOOD)
    assert set(graph.nodes) == {"pat", "exp"}
    assert graph.nodes["exp"].values["stops"] == [1.0]
    assert graph.nodes["exp"].sources["input"] == ("pat", "output")
    assert graph.outputs == {"image": ("exp", "output")}


def test_yaml_syntax_error_has_line_and_column():
    d = only("""
        mre: 1
        nodes:
          a: {type: Value, value: [1, 2}
        outputs: {x: a.output}
        """)
    assert d.code == "yaml-syntax"
    assert d.location.file == "p.yaml" and d.location.line == 3 and d.location.col is not None


def test_missing_version():
    d = only("""
        nodes: {a: {type: Value}}
        outputs: {x: a.output}
        """)
    assert d.code == "format-version" and "mre: 1" in d.message


def test_unknown_top_level_key():
    d = only("""
        mre: 1
        nodse: {}
        outputs: {}
        """)
    assert d.code == "unknown-key" and "'nodse'" in d.message and d.location.line == 2


def test_unknown_node_type_with_suggestion():
    d = only("""
        mre: 1
        nodes:
          a: {type: Valeu}
        outputs: {x: a.output}
        """)
    assert d.code == "unknown-node-type" and d.node == "a" and "did you mean 'Value'" in d.message
    assert d.location.line == 3


def test_unknown_pin():
    diags = errors_of("""
        mre: 1
        nodes:
          p: {type: Pattern}
          a:
            type: Exposure
            stop: 2
        links: [p.output -> a.input]
        outputs: {x: a.output}
        """)
    assert len(diags) == 1
    d = diags[0]
    assert (d.node, d.pin, d.location.line, d.location.col) == ("a", "stop", 6, 5)
    assert d.code == "unknown-pin" and "did you mean 'stops'" in d.message


@pytest.mark.parametrize("value, needle", [
    ("'bright'", "expected a finite number"),
    (".nan", "finite"),
    (".inf", "finite"),
    ("true", "expected a finite number"),
    ("100", "in [-64.0, 64.0]"),
])
def test_bad_float_values(value, needle):
    d = only(f"""
        mre: 1
        nodes:
          p: {{type: Pattern}}
          e: {{type: Exposure, stops: {value}}}
        links: [p.output -> e.input]
        outputs: {{x: e.output}}
        """)
    assert (d.node, d.pin, d.location.line) == ("e", "stops", 4)
    assert d.code == "bad-value" and needle in d.message


def test_bad_enum_and_vector():
    diags = errors_of("""
        mre: 1
        nodes:
          p: {type: Pattern, kind: stripes}
          px: {type: Pipet, pixels: [1, 2, 3]}
        links: [p.output -> px.input]
        outputs: {x: px.color}
        """)
    by_pin = {d.pin: d for d in diags}
    assert {d.code for d in diags} == {"bad-value"}
    assert "one of 'checker'" in by_pin["kind"].message and by_pin["kind"].location.line == 3
    assert "2 finite numbers" in by_pin["pixels"].message and by_pin["pixels"].location.line == 4


def test_link_errors():
    diags = errors_of("""
        mre: 1
        nodes:
          p: {type: Pattern}
          e: {type: Exposure}
        links:
          - q.output -> e.input
          - p.outptu -> e.input
          - p.output -> e.stops2
          - p.kind -> e.input
          - not a link
        outputs: {x: e.output}
        """)
    found = sorted((d.location.line, d.code) for d in diags)
    assert found == [(4, "missing-input"), (6, "unknown-node"), (7, "unknown-pin"), (8, "unknown-pin"),
                     (9, "unknown-pin"), (10, "bad-link")], found  # e.input ends up without a valid link
    assert all(d.location.file == "p.yaml" and d.location.col == 5 for d in diags if d.location.line > 4)
    assert "that is an input pin" in next(d.message for d in diags if d.location.line == 9)


def test_type_mismatch_across_link():
    d = only("""
        mre: 1
        nodes:
          v: {type: Value, value: 2}
          e: {type: Exposure}
        links: [v.output -> e.input]
        outputs: {x: e.output}
        """)
    assert d.code == "type-mismatch" and "float" in d.message and "texture" in d.message
    assert (d.node, d.pin, d.location.line) == ("e", "input", 5)


def test_int_links_into_float_and_converts():
    graph = build("""
        mre: 1
        nodes:
          t: {type: Time}
          v: {type: Value}
        links: [t.frame -> v.value]
        outputs: {x: v.output}
        """)
    assert graph.nodes["v"].converters["value"](3) == 3.0


def test_duplicate_node_id():
    d = only("""
        mre: 1
        nodes:
          a: {type: Value}
          a: {type: Value}
        outputs: {x: a.output}
        """)
    assert d.code == "duplicate-key" and d.location.line == 4 and "line 3" in d.message


def test_output_naming_nothing():
    diags = errors_of("""
        mre: 1
        nodes:
          a: {type: Value}
        outputs:
          x: b.output
          y: a.nothing
          z: nodot
        """)
    found = sorted((d.location.line, d.code) for d in diags)
    assert found == [(5, "unknown-node"), (6, "unknown-pin"), (7, "bad-pin-ref")], found


def test_no_outputs():
    assert only("mre: 1\nnodes: {a: {type: Value}}\n").code == "no-outputs"


def test_cycle_is_an_error():
    d = only("""
        mre: 1
        nodes:
          p: {type: Pattern}
          a: {type: Blend}
          b: {type: Blend}
        links:
          - p.output -> a.a
          - b.output -> a.b
          - a.output -> b.a
          - p.output -> b.b
        outputs: {x: b.output}
        """)
    assert d.code == "cycle" and "FrameDelay" in d.message
    assert d.location.line in (8, 9)  # one of the two links that close the loop


def test_cycle_through_frame_delay_is_allowed():
    graph = build("""
        mre: 1
        nodes:
          p: {type: Pattern}
          mix: {type: Blend, amount: 0.5}
          fd: {type: FrameDelay}
        links:
          - p.output -> mix.a
          - fd.output -> mix.b
          - mix.output -> fd.input
        outputs: {x: mix.output}
        """)
    assert graph.output_type("fd", "output").name == "texture"


def test_input_linked_twice():
    d = only("""
        mre: 1
        nodes:
          p: {type: Pattern}
          q: {type: Pattern}
          e: {type: Exposure}
        links: [p.output -> e.input, q.output -> e.input]
        outputs: {x: e.output}
        """)
    assert d.code == "linked-twice" and d.node == "e" and d.pin == "input"


def test_required_input_missing():
    d = only("""
        mre: 1
        nodes:
          e: {type: Exposure}
        outputs: {x: e.output}
        """)
    assert (d.node, d.pin, d.code) == ("e", "input", "missing-input")


def test_texture_pin_takes_no_literal():
    diags = errors_of("""
        mre: 1
        nodes:
          e: {type: Exposure, input: 3}
        outputs: {x: e.output}
        """)
    assert any(d.pin == "input" and d.code == "bad-value" and "links only" in d.message for d in diags)


def test_link_wins_over_value():
    graph = build("""
        mre: 1
        nodes:
          v: {type: Value, value: 5}
          w: {type: Value, value: 1}
        links: [v.output -> w.value]
        outputs: {x: w.output}
        """)
    assert graph.nodes["w"].sources["value"] == ("v", "output")


def test_bad_node_id():
    diags = errors_of("""
        mre: 1
        nodes:
          "a.b": {type: Value}
        outputs: {}
        """)
    assert any(d.code == "bad-node-id" and d.location.line == 3 for d in diags)


def test_all_errors_reported_together():
    diags = errors_of("""
        mre: 1
        nodes:
          a: {type: Valeu}
          b: {type: Value, value: oops}
          c: {type: Value, valeu: 1}
        outputs: {x: b.output}
        """)
    assert [d.location.line for d in diags] == [3, 4, 5]


def test_spread_literals():
    graph = build("""
        mre: 1
        nodes:
          v: {type: Value, value: [1, 2, 3]}
          px:
            type: Pipet
            pixels: [[0, 0], [1, 2]]
          p: {type: Pattern, color_a: [[1, 0, 0], "#00ff00"]}
        links: [p.output -> px.input]
        outputs: {x: px.color, y: v.output}
        """)
    assert graph.nodes["v"].values["value"] == [1.0, 2.0, 3.0]
    assert graph.nodes["px"].values["pixels"] == [(0.0, 0.0), (1.0, 2.0)]
    assert graph.nodes["p"].values["color_a"] == [(1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0)]


def test_module_errors_name_the_module_file(write_patch):
    write_patch("""
        mre: 1
        nodes:
          e: {type: Exposure, stops: lots}
        inputs: {image: e.input}
        outputs: {image: e.output}
        """, "mods/brighten.yaml")
    main = write_patch("""
        mre: 1
        nodes:
          p: {type: Pattern}
          b: {type: mods/brighten.yaml}
        links: [p.output -> b.image]
        outputs: {x: b.image}
        """)
    with pytest.raises(PatchError) as info:
        build_graph(load_patch_file(main), REGISTRY)
    d = info.value.diagnostics[0]
    assert d.location.file.endswith("brighten.yaml") and d.location.line == 3 and d.pin == "stops"


def test_module_instance_errors(write_patch):
    write_patch("""
        mre: 1
        nodes:
          e: {type: Exposure}
        inputs: {image: e.input, stops: e.stops}
        outputs: {image: e.output}
        """, "brighten.yaml")
    main = write_patch("""
        mre: 1
        nodes:
          p: {type: Pattern}
          b: {type: brighten.yaml, stop: 2, stops: huge}
        links: [p.output -> b.image, p.output -> b.nothere]
        outputs: {x: b.image}
        """)
    with pytest.raises(PatchError) as info:
        build_graph(load_patch_file(main), REGISTRY)
    text = [str(d) for d in info.value.diagnostics]
    assert any("no exposed input 'stop'" in t and "patch.yaml:4" in t for t in text), text
    assert any("'stops'" in t and "finite number" in t and "patch.yaml:4" in t for t in text), text
    assert any("no exposed input 'nothere'" in t and "patch.yaml:5" in t for t in text), text
    assert len(text) == 3


def test_module_including_itself(write_patch):
    path = write_patch("""
        mre: 1
        nodes:
          me: {type: loop.yaml}
        outputs: {x: me.x}
        """, "loop.yaml")
    with pytest.raises(PatchError) as info:
        build_graph(load_patch_file(path), REGISTRY)
    assert "module-recursion" in info.value.codes


def test_missing_patch_file(tmp_path):
    with pytest.raises(PatchError) as info:
        load_patch_file(tmp_path / "nope.yaml")
    assert info.value.codes == ["file-not-found"] and "nope.yaml" in str(info.value)
