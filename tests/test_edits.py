"""Pin edits written back into a patch file in place: only the value's characters change, the
result is what the loader reads as the new value, and a refused edit leaves the file untouched."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mre_graph.edits import set_pin_text, text_digest, value_text, write_pin
from mre_graph.errors import MreError, PatchError
from mre_graph.patch import load_patch_text

PATCH = """\
# a patch with comments, both mapping styles and quoting
mre: 1
settings: {size: [64, 36]}   # small
nodes:
  tex: {type: Pattern, kind: noise, color_a: [0, 0, 0, 1], seed: 3}
  blur:
    type: Blur   # the blur
    radius: 2.0  # px
    technique: 'gaussian'
  gain: {type: Exposure}
links:
  - tex.output -> blur.input
  - blur.output -> gain.input
outputs: {image: gain.output}
"""


def pins_of(text: str, node: str) -> dict:
    spec = load_patch_text(text)
    return spec.nodes[node].values


def changed_span(a: str, b: str) -> tuple[str, str]:
    """What differs between two texts: the removed and the inserted characters."""
    start = 0
    while start < min(len(a), len(b)) and a[start] == b[start]:
        start += 1
    end = 0
    while end < min(len(a), len(b)) - start and a[-1 - end] == b[-1 - end]:
        end += 1
    return a[start:len(a) - end], b[start:len(b) - end]


def test_a_set_value_changes_only_its_own_characters():
    new = set_pin_text(PATCH, "blur", "radius", 3.5)
    assert changed_span(PATCH, new) == ("2", "3.5") or changed_span(PATCH, new) == ("2.0", "3.5")
    assert "radius: 3.5  # px" in new and pins_of(new, "blur")["radius"] == 3.5
    new = set_pin_text(PATCH, "blur", "technique", "box")
    assert changed_span(PATCH, new) == ("'gaussian'", "box") and "technique: box\n" in new
    new = set_pin_text(PATCH, "tex", "color_a", [0.25, 0.5, 1, 1])
    assert "tex: {type: Pattern, kind: noise, color_a: [0.25, 0.5, 1, 1], seed: 3}" in new


def test_a_pin_the_node_does_not_set_is_added_in_the_nodes_own_style():
    flow = set_pin_text(PATCH, "gain", "stops", -1.25)
    assert changed_span(PATCH, flow) == ("", ", stops: -1.25")
    assert pins_of(flow, "gain")["stops"] == -1.25
    block = set_pin_text(PATCH, "blur", "passes", 2)
    assert "    type: Blur   # the blur\n    passes: 2\n    radius: 2.0  # px\n" in block
    assert changed_span(PATCH, block)[0] == "" and pins_of(block, "blur")["passes"] == 2
    empty = set_pin_text(PATCH.replace("gain: {type: Exposure}", "gain: {}"), "gain", "stops", 1)
    assert "gain: {stops: 1}" in empty


def test_refused_edits_name_the_node_and_pin():
    with pytest.raises(MreError, match="no node 'nope'"):
        set_pin_text(PATCH, "nope", "x", 1)
    with pytest.raises(MreError, match="module's own file"):
        set_pin_text(PATCH, "group/inner", "x", 1)
    aliased = PATCH.replace("radius: 2.0  # px", "radius: *r").replace("settings:", "r0: &r 2.0\nsettings:")
    with pytest.raises(MreError, match="is an alias"):
        set_pin_text(aliased, "blur", "radius", 1.0)
    with pytest.raises(ValueError):
        value_text(float("nan"))


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=64), st.integers(-10**12, 10**12),
                 st.booleans(), st.text(max_size=12),
                 st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=4)))
def test_values_read_back_as_written(value):
    """Any finite number, integer, bool, string or vector: the loader reads the edited patch back as
    exactly that value, and nothing outside the value changed."""
    new = set_pin_text(PATCH, "gain", "note", value)
    got = pins_of(new, "gain")["note"]
    if isinstance(value, list):
        np.testing.assert_array_equal(got, value)
    else:
        assert got == value and type(got) is type(value)
    again = set_pin_text(new, "gain", "note", 7)
    assert pins_of(again, "gain")["note"] == 7 and again.replace(", note: 7", "") == PATCH


def test_write_pin_checks_as_validate_does_and_refuses_without_touching_the_file(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(PATCH)
    with pytest.raises(PatchError, match="radius"):
        write_pin(path, "blur", "radius", -5.0)  # out of the pin's range
    with pytest.raises(PatchError, match="no pin 'radiuss'|radiuss"):
        write_pin(path, "blur", "radiuss", 1.0)
    assert path.read_text() == PATCH
    with pytest.raises(MreError, match="changed since") as conflict:
        write_pin(path, "blur", "radius", 3.0, base=text_digest(PATCH.replace("2.0", "2.5")))
    assert conflict.value.diagnostics[0].code == "edit-conflict" and path.read_text() == PATCH
    new = write_pin(path, "blur", "radius", 3.0, base=text_digest(PATCH))
    assert path.read_text() == new and pins_of(new, "blur")["radius"] == 3.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]  # no temporary left


def test_an_edited_patch_validates(tmp_path, mre):
    path = tmp_path / "p.yaml"
    path.write_text(PATCH)
    write_pin(path, "gain", "stops", 0.5)
    res = mre("validate", "p.yaml")
    assert res.returncode == 0, res.stderr
