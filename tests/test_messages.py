"""User-reported weak messages, run through the real `mre` command: each says what is wrong,
where (file:line:col), and what to do, in one line."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from helpers import assert_one_line_error


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

LINKED = """
mre: 1
settings: {size: [16, 16]}
nodes:
  pat: {type: Pattern}
  exp: {type: Exposure%s}
links:
  - pat.output %s exp.input
outputs:
  image: exp.output
"""


def test_entry_point_plugin_help_patch_is_found(mre):
    pytest.importorskip("mre_vignette", reason="the example plugin is not installed (pip install ./examples/plugin)")
    result = mre("nodes", "Vignette", "--json")
    assert result.returncode == 0, result.stderr
    help_patch = json.loads(result.stdout)["help_patch"]
    assert help_patch and Path(help_patch).is_file() and Path(help_patch).name == "Vignette.yaml"
    text = mre("nodes", "Vignette")
    assert f"Help patch: {help_patch}" in text.stdout


def test_unknown_type_defined_in_an_unloaded_plugin(mre, write_patch, tmp_path):
    (tmp_path / "plugins").mkdir()
    (tmp_path / "plugins" / "sparkle.py").write_text(
        "from mre_graph import Node\n\n\nclass Sparkle(Node):\n    pass\n")
    patch = write_patch("""
        mre: 1
        nodes:
          s: {type: Sparkle}
        outputs:
          image: s.output
        """)
    err = assert_one_line_error(mre("validate", patch), "patch.yaml:3:13:", "unknown node type 'Sparkle'",
                                "(defined in plugins/sparkle.py: load it with --plugins plugins)")
    assert "did you mean" not in err


def test_unknown_type_elsewhere_keeps_did_you_mean(mre, write_patch):
    patch = write_patch("""
        mre: 1
        nodes:
          e: {type: Exposur}
        outputs:
          image: e.output
        """)
    err = assert_one_line_error(mre("validate", patch), "unknown node type 'Exposur'", "did you mean 'Exposure'")
    assert "defined in" not in err


def test_tab_in_indentation(mre, write_patch):
    patch = write_patch("mre: 1\nnodes:\n\tv: {type: Value}\noutputs: {x: v.output}\n")
    err = assert_one_line_error(mre("validate", patch),
                                "patch.yaml:3:1: a tab in the indentation: YAML indents with spaces")
    assert "token" not in err


def test_control_character_has_line_and_column(mre, write_patch):
    patch = write_patch('mre: 1\ndescription: "é\x01"\nnodes: {}\n')
    err = assert_one_line_error(mre("validate", patch), "patch.yaml:2:16:", "#x0001", "control characters")
    assert "position" not in err


def test_invalid_utf8_has_line_and_column(mre, tmp_path):
    patch = tmp_path / "patch.yaml"
    patch.write_bytes(b'mre: 1\ndescription: "\xc3\xa9\xff"\nnodes: {}\n')
    assert_one_line_error(mre("validate", patch), "patch.yaml:2:16:", "not UTF-8 text")


@pytest.mark.parametrize("arrow", ["=>", "-->", ">"])
def test_wrong_link_arrow_is_one_error(mre, write_patch, arrow):
    patch = write_patch(LINKED % ("", arrow))
    err = assert_one_line_error(mre("validate", patch), "patch.yaml:7:5:", f"not '{arrow}'",
                                "write 'pat.output -> exp.input'")
    assert "\n" not in err  # no follow-on "required input has no value"


def test_wrong_link_arrow_still_checks_the_link(mre, write_patch):
    patch = write_patch(LINKED.replace("pat.output %s", "pat.outptu %s") % ("", "=>"))
    result = mre("validate", patch)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert any("the arrow is '->'" in ln for ln in lines) and any("outptu" in ln and "no output" in ln
                                                                   for ln in lines), lines


def test_empty_spread_output_names_its_entry(mre, write_patch, tmp_path):
    patch = write_patch(LINKED % (", stops: []", "->"))
    assert_one_line_error(mre("render", patch, "-o", tmp_path / "out.png"),
                          "patch.yaml:9:10: output 'image' is an empty spread")
    assert not (tmp_path / "out.png").exists()
