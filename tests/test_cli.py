"""The `mre` command: every command and every error path, run by the CLI's main in this process;
the process boundary (exit statuses, --version and --debug, an internal error's exit 2, a
terminal's progress bar) through real subprocesses."""
from __future__ import annotations

import json
import shutil
import textwrap

import numpy as np
import pytest
from PIL import Image

from mre_graph.errors import MreError
from mre_graph.imageio import read_exr

from helpers import assert_one_line_error


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

SIMPLE = """\
mre: 1
settings: {size: [24, 16]}
nodes:
  pat: {type: Pattern, kind: solid, color_a: [0.25, 0.5, 1.0]}
  exp: {type: Exposure, stops: 1}
  lfo: {type: LFO, period: 1}
links:
  - pat.output -> exp.input
outputs:
  image: exp.output
  raw: pat.output
  wave: lfo.output
"""


@pytest.fixture
def simple(tmp_path):
    path = tmp_path / "simple.yaml"
    path.write_text(SIMPLE)
    return path


def test_render_default_patch(mre, tmp_path):
    r = mre("render")
    assert r.returncode == 0, r.stderr
    img = Image.open(tmp_path / "mre.png")
    assert img.size[0] > 0 and img.mode in ("RGB", "RGBA")


def test_render_png_and_exr_with_size_set_and_output(mre, simple, tmp_path):
    r = mre("render", simple, "-o", "a.png")
    assert r.returncode == 0, r.stderr
    png = np.asarray(Image.open(tmp_path / "a.png"), dtype=np.float64) / 255
    assert png.shape == (16, 24, 3)
    # linear 0.5 -> sRGB 0.7354 (dithered by at most one step)
    assert abs(png[..., 0].mean() - 0.7354) < 1.5 / 255
    r = mre("render", simple, "-o", "b.exr", "--size", "10x6", "--set", "exp.stops=2", "--output", "image")
    assert r.returncode == 0, r.stderr
    exr = read_exr(tmp_path / "b.exr")
    assert exr.shape == (6, 10, 4)
    np.testing.assert_allclose(exr[..., :3], np.broadcast_to([1.0, 2.0, 4.0], (6, 10, 3)), rtol=1e-3)


def test_render_several_outputs(mre, simple, tmp_path):
    r = mre("render", simple, "-o", "o.exr", "--output", "image", "--output", "raw")
    assert r.returncode == 0, r.stderr
    assert [p.name for p in tmp_path.glob("o*.exr")] == ["o.exr"]  # one multi-layer file, a pass an output
    np.testing.assert_allclose(read_exr(tmp_path / "o.exr", "ViewLayer.Raw")[0, 0, :3], [0.25, 0.5, 1.0], rtol=1e-3)
    np.testing.assert_allclose(read_exr(tmp_path / "o.exr", "ViewLayer.Image")[0, 0, :3], [0.5, 1.0, 2.0], rtol=1e-3)
    r = mre("render", simple, "-o", "o.png", "--output", "image", "--output", "raw")  # PNGs: a file an output
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.glob("o_*.png")) == ["o_image.png", "o_raw.png"]


def test_render_sequence_with_stats(mre, simple, tmp_path):
    r = mre("render", simple, "-o", "seq.png", "--frames", "3:5", "--stats")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.glob("seq_*.png")) == ["seq_0003.png", "seq_0004.png", "seq_0005.png"]
    lines = [json.loads(line) for line in r.stdout.splitlines()]
    assert [s["frame"] for s in lines] == [3, 4, 5]
    assert lines[0]["ran"] == ["pat", "exp"] and lines[1]["ran"] == []
    assert lines[0]["texture_bytes"]["live"] > 0
    r = mre("render", simple, "-o", "f_###.exr", "--frames", "2")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.glob("f_*.exr")) == ["f_000.exr", "f_001.exr"]


def test_render_dump(mre, simple, tmp_path):
    r = mre("render", simple, "-o", "x.png", "--dump", "dump")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / "dump").iterdir())
    assert names == ["000_pat.output.exr", "000_pat.output.png", "001_exp.output.exr", "001_exp.output.png",
                     "contact_sheet.png", "steps.png"]
    np.testing.assert_allclose(read_exr(tmp_path / "dump" / "001_exp.output.exr")[0, 0, :3], [0.5, 1, 2], rtol=1e-3)
    assert Image.open(tmp_path / "dump" / "contact_sheet.png").size[0] > 256


def test_a_dump_of_one_output_has_no_steps_sheet(mre, write_patch, tmp_path):
    write_patch("mre: 1\nsettings: {size: [8, 8]}\nnodes: {p: {type: Pattern}}\noutputs: {x: p.output}\n")
    r = mre("render", "patch.yaml", "-o", "x.png", "--dump", "dump")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "dump").iterdir()) == ["000_p.output.exr", "000_p.output.png",
                                                                     "contact_sheet.png"]


def test_value_output_cannot_be_written(mre, simple, tmp_path):
    r = mre("render", simple, "--output", "wave", "-o", "out.png")  # 'image' is a texture, 'wave' is not
    assert_one_line_error(r, "output 'wave' gives a float, not an image")
    assert list(tmp_path.glob("out*")) == []  # checked before anything was written
    r = mre("render", simple, "--output", "all", "-o", "out.png")  # every output that gives images
    assert r.returncode == 0 and sorted(p.name for p in tmp_path.glob("out*")) == ["out_image.png", "out_raw.png"]


def test_output_all_on_the_default_patch_writes_its_images(mre, tmp_path):
    r = mre("render", "--output", "all", "--size", "32x18", "-o", "x.png")
    assert r.returncode == 0, r.stderr
    written = sorted(p.name for p in tmp_path.glob("x_*.png"))
    assert len(written) == 10 and "x_image.png" in written and "x_normal.png" in written
    assert not any("luminance" in n for n in written)  # a float: no file to go to
    assert "x_position.png" not in written and "left out position" in r.stderr  # unbounded: EXR only
    r = mre("render", "--output", "all", "--size", "32x18", "-o", "x.exr")  # one file, a pass an output
    assert r.returncode == 0, r.stderr
    import OpenEXR
    with OpenEXR.File(str(tmp_path / "x.exr"), separate_channels=True) as f:
        parts = [(part.name(), {name.split(".")[1] for name in part.channels}) for part in f.parts]
    passes = set().union(*(p for _, p in parts))
    assert len(passes) == 11 and {"Image", "Position", "Normal"} <= passes and "Luminance" not in passes
    # the shadow map's size is not the frame's: a part of its own
    assert [name for name, _ in parts] == ["ViewLayer", "Shadow_map"] and parts[1][1] == {"Shadow_map"}


def test_validate_nodes_graph_schema(mre, simple, tmp_path):
    r = mre("validate", simple)
    assert r.returncode == 0 and "ok (3 nodes" in r.stdout
    r = mre("nodes")
    assert r.returncode == 0 and "Exposure" in r.stdout and "FrameDelay" in r.stdout
    r = mre("nodes", "Exposure")
    assert r.returncode == 0 and "stops" in r.stdout and "[-64.0, 64.0]" in r.stdout
    info = json.loads(mre("nodes", "Exposure", "--json").stdout)
    assert info["inputs"][1] == {"name": "stops", "type": "float", "doc": "exposure change in stops",
                                 "spread": False, "required": False, "default": 0.0, "min": -64.0,
                                 "max": 64.0, "link_only": False}
    r = mre("graph", simple, "-o", "g.dot")
    assert r.returncode == 0, r.stderr
    dot = (tmp_path / "g.dot").read_text()
    assert '"pat":o_output -> "exp":i_input' in dot and "digraph" in dot
    r = mre("schema")
    schema = json.loads(r.stdout)
    variants = schema["properties"]["nodes"]["additionalProperties"]["oneOf"]
    exposure = next(v for v in variants if v["title"] == "Exposure")
    assert exposure["properties"]["stops"]["anyOf"][0]["maximum"] == 64.0


def test_schema_accepts_shipped_patches_and_rejects_bad_ones(mre, simple):
    jsonschema = pytest.importorskip("jsonschema")
    import yaml

    schema = json.loads(mre("schema").stdout)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)  # once: jsonschema.validate() would check the large schema again per patch
    validator = cls(schema)
    validator.validate(yaml.safe_load(SIMPLE))
    from mre_graph.resources import resource_dir
    for patch in resource_dir("patches").glob("*.yaml"):
        validator.validate(yaml.safe_load(patch.read_text()))
    bad = yaml.safe_load(SIMPLE.replace("stops: 1", "stops: loud"))
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(bad)
    unset = yaml.safe_load(SIMPLE)
    unset["nodes"]["m"] = {"type": "Mesh", "file": None}  # null: an optional pin left unset, as validate takes it
    validator.validate(unset)
    unset["nodes"]["m"] = {"type": "Mesh", "primitive": None}  # a pin whose default is a value: refused
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(unset)


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")
def test_graph_svg(mre, simple, tmp_path):
    assert mre("graph", simple, "-o", "g.svg").returncode == 0
    assert "<svg" in (tmp_path / "g.svg").read_text()


@pytest.mark.skipif(shutil.which("dot") is not None, reason="Graphviz is installed")
def test_graph_svg_without_graphviz_is_a_clear_error(mre, simple, tmp_path):
    assert_one_line_error(mre("graph", simple, "-o", "g.svg"), "Graphviz")
    assert not (tmp_path / "g.svg").exists()


def test_bench(mre, simple, tmp_path):
    r = mre("bench", simple, "--size", "16x8", "--size", "32x16", "--frames", "3", "--warmup", "1",
            "-o", "report")
    assert r.returncode == 0, r.stderr
    assert "| exp | Exposure |" in r.stdout and "32x16" in r.stdout
    report = json.loads((tmp_path / "report" / "bench.json").read_text())
    assert report["machine"]["gl_renderer"] and len(report["tables"]) == 2
    r = mre("bench", simple, "--frames", "2", "--warmup", "0", "--json")
    data = json.loads(r.stdout)
    assert data["results"][0]["nodes"]["exp"]["n"] == 2


# -- errors: one line, exit 1, no traceback, no output file --------------------------------------------

ERRORS = {
    "broken_yaml": ("mre: 1\nnodes: {a: {type: Value\n", ["bad.yaml:3", "YAML syntax error"]),
    "unknown_node": (SIMPLE.replace("type: Exposure", "type: Exposur"), ["bad.yaml:5:", "node 'exp'",
                                                                       "unknown node type 'Exposur'"]),
    "unknown_pin": (SIMPLE.replace("stops: 1", "stop: 1"), ["bad.yaml:5:", "node 'exp' pin 'stop'"]),
    "wrong_type": (SIMPLE.replace("stops: 1", "stops: [1, 2, x]"), ["bad.yaml:5:", "pin 'stops'", "finite number"]),
    "nan_parameter": (SIMPLE.replace("stops: 1", "stops: .nan"), ["bad.yaml:5:", "pin 'stops'", "finite"]),
    "type_mismatch": (SIMPLE.replace("pat.output -> exp.input", "lfo.output -> exp.input"),
                      ["bad.yaml:8:", "type mismatch", "float", "texture"]),
    "cycle": ("mre: 1\nnodes:\n  a: {type: Math}\n  b: {type: Math}\nlinks: [a.output -> b.a, b.output -> a.a]\n"
              "outputs: {x: a.output}\n", ["bad.yaml:5:", "cycle", "FrameDelay"]),
    "missing_image": ("mre: 1\nnodes:\n  img: {type: LoadImage, path: nowhere.exr}\noutputs: {x: img.output}\n",
                      ["bad.yaml:3:", "node 'img' pin 'path'", "file not found", "nowhere.exr"]),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_patch_errors(mre, tmp_path, case):
    text, needles = ERRORS[case]
    (tmp_path / "bad.yaml").write_text(text)
    (tmp_path / "out.png").write_bytes(b"previous render")
    err = assert_one_line_error(mre("render", "bad.yaml", "-o", "out.png"), *needles)
    assert len(err.splitlines()) == 1, err
    assert (tmp_path / "out.png").read_bytes() == b"previous render"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "out.png"]
    assert_one_line_error(mre("validate", "bad.yaml"), *needles)  # a missing file too: validate needs no GL


@pytest.mark.parametrize("case", ["broken_yaml", "cycle", "missing_image"])
def test_patch_errors_from_a_real_process(mre_process, tmp_path, case):
    """The same one-line errors and exit 1 from the installed command in a process of its own."""
    text, needles = ERRORS[case]
    (tmp_path / "bad.yaml").write_text(text)
    err = assert_one_line_error(mre_process("render", "bad.yaml", "-o", "out.png"), *needles)
    assert len(err.splitlines()) == 1 and not (tmp_path / "out.png").exists(), err


def test_several_errors_one_line_each(mre, tmp_path):
    (tmp_path / "bad.yaml").write_text(SIMPLE.replace("stops: 1", "stops: x").replace("period: 1", "period: -1"))
    r = mre("validate", "bad.yaml")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2 and all(ln.startswith("mre: error: bad.yaml:") for ln in lines)


@pytest.mark.parametrize("args, needles", [
    (["render", "missing.yaml"], ["missing.yaml", "file not found"]),
    (["render", "{p}", "--set", "exp.stops=.nan"], ["--set exp.stops=.nan", "finite"]),
    (["render", "{p}", "--set", "exp.stops"], ["NODE.PIN=VALUE"]),
    (["render", "{p}", "--set", "nope.stops=1"], ["no node 'nope'"]),
    (["render", "{p}", "--set", "exp.stop=1"], ["no input pin 'stop'"]),
    (["render", "{p}", "--set", "exp.stops=[1, "], ["not valid: YAML syntax error"]),
    (["render", "{p}", "--size", "0x10"], ["bad size '0x10'"]),
    (["render", "{p}", "--size", "big"], ["bad size 'big'"]),
    (["render", "{p}", "--frames", "5:2"], ["bad frames"]),
    (["render", "{p}", "-o", "nodir/x.png"], ["does not exist"]),
    (["render", "{p}", "-o", "x.jpg"], ["use .png or .exr"]),
    (["render", "{p}", "--output", "nope"], ["no output 'nope'"]),
    (["render", "{p}", "--plugins", "nodir"], ["plugin folder not found"]),
    (["render", "{p}", "--backend", "vulkan"], ["invalid choice"]),
    (["frobnicate"], ["invalid choice"]),
    (["nodes", "Exposur"], ["unknown node type 'Exposur'", "Exposure"]),
    (["graph", "{p}", "-o", "g.txt"], ["use .dot"]),
])
def test_argument_errors(mre, simple, tmp_path, args, needles):
    args = [a.replace("{p}", str(simple)) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert_one_line_error(mre(*args), *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_debug_shows_the_traceback(mre, tmp_path):
    (tmp_path / "bad.yaml").write_text(ERRORS["missing_image"][0])
    r = mre("--debug", "render", "bad.yaml")
    assert r.returncode == 1 and "Traceback" in r.stderr


def test_failed_frame_of_a_sequence_leaves_no_partial_file(mre, tmp_path):
    (tmp_path / "seq.yaml").write_text(textwrap.dedent("""\
        mre: 1
        settings: {size: [8, 8]}
        nodes:
          img: {type: LoadImage, path: frame.exr}
        outputs: {x: img.output}
        """))
    r = mre("render", "seq.yaml", "-o", "s.png", "--frames", "2")
    assert_one_line_error(r, "frame.exr")
    assert not list(tmp_path.glob("s_*")) and not list(tmp_path.glob(".s*"))


def _shipped_patches():
    from mre_graph.resources import resource_dir
    return sorted(p.name for p in resource_dir("patches").glob("*.yaml"))


@pytest.mark.parametrize("name", _shipped_patches())
def test_every_shipped_patch_renders(mre, tmp_path, name):
    from mre_graph.resources import resource_dir
    patch = resource_dir("patches") / name
    assert mre("validate", patch).returncode == 0
    r = mre("render", patch, "-o", "out.exr", "--size", "64x36")
    assert r.returncode == 0, r.stderr
    image = read_exr(tmp_path / "out.exr")
    assert image.shape[:2] == (36, 64) and np.all(np.isfinite(image)) and image[..., :3].max() > 0


def test_sequence_progress_bar_on_a_terminal(tmp_path, simple):
    import os
    import pty
    import subprocess

    from helpers import mre_command

    master, slave = pty.openpty()
    try:
        r = subprocess.run(mre_command() + ["render", str(simple), "-o", "p.png", "--frames", "3"], cwd=tmp_path,
                           stdout=subprocess.PIPE, stderr=slave, timeout=120)
        os.close(slave)
        slave = None
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
    finally:
        if slave is not None:
            os.close(slave)
        os.close(master)
    text = b"".join(chunks).decode()
    assert r.returncode == 0
    assert "3/3 frames" in text and "[" in text and "#" in text
    assert sorted(p.name for p in tmp_path.glob("p_*.png")) == ["p_0000.png", "p_0001.png", "p_0002.png"]


def test_version_and_debug_in_either_place(mre_process, simple):
    mre = mre_process
    r = mre("--version")
    assert r.returncode == 0 and r.stdout.startswith("mre ")
    for args in (["--debug", "render", simple, "--size", "0x1"], ["render", simple, "--size", "0x1", "--debug"]):
        r = mre(*args)
        assert r.returncode == 1 and "unrecognized" not in r.stderr and "bad size '0x1'" in r.stderr
    r = mre("render", simple, "--size", "-5x10")  # a value that looks like an option
    assert_one_line_error(r, "bad size '-5x10'")


def test_an_exception_in_a_plugin_node_names_node_and_line_and_exits_2(mre_process, tmp_path):
    mre = mre_process
    plugin = tmp_path / "plug"
    plugin.mkdir()
    (plugin / "boom.py").write_text(
        "from mre_graph import Node, Output\n\n\nclass Boom(Node):\n    output = Output('float')\n\n"
        "    def evaluate(self, ctx):\n        return 1 / 0\n")
    (tmp_path / "p.yaml").write_text("mre: 1\nnodes: {b: {type: Boom}, p: {type: Pattern}}\n"
                                     "outputs: {x: p.output, v: b.output}\n")
    r = mre("render", "p.yaml", "--plugins", plugin, "--output", "x", "--set", "b.nothing=1")
    assert r.returncode == 1  # a bad --set is the user's error
    (tmp_path / "p2.yaml").write_text("mre: 1\nnodes: {b: {type: Boom}, e: {type: Exposure}, p: {type: Pattern}}\n"
                                      "links: [b.output -> e.stops, p.output -> e.input]\noutputs: {x: e.output}\n")
    r = mre("render", "p2.yaml", "--plugins", plugin)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert err.count("\n") == 0 and "node 'b'" in err and "boom.py:8" in err and "ZeroDivisionError" in err
    assert "--debug" in err and "Traceback" not in err
    r = mre("render", "p2.yaml", "--plugins", plugin, "--debug")
    assert r.returncode == 2 and "Traceback" in r.stderr and "1 / 0" in r.stderr


def test_unknown_names_suggest_the_closest_everywhere(open_text, mre, tmp_path):
    s = open_text("mre: 1\nnodes: {bright: {type: Exposure}, p: {type: Pattern}}\n"
                  "links: [p.output -> bright.input]\noutputs: {x: bright.output}\n")
    with pytest.raises(MreError, match="did you mean 'stops'"):
        s.set("bright.stop", 1.0)
    with pytest.raises(MreError, match="did you mean 'bright'"):
        s.set("brigth.stops", 1.0)
    (tmp_path / "m.yaml").write_text("mre: 1\nnodes: {a: {type: modules/nothere.yaml}}\noutputs: {x: a.y}\n")
    assert_one_line_error(mre("validate", "m.yaml"), "module file not found: modules/nothere.yaml")


@pytest.mark.parametrize("command", [["render", "-o", "x.png"], ["bench", "--frames", "1", "--warmup", "0"]])
def test_commands_close_their_session(tmp_path, mre, write_patch, command):
    """`mre render` and `mre bench` run in this process (as a host calling main() does) leave no
    session open: none is garbage-collected later with a warning."""
    import gc
    import warnings

    patch = write_patch("mre: 1\nsettings: {size: [8, 8]}\nnodes: {p: {type: Pattern}}\noutputs: {image: p.output}\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert mre(command[0], str(patch), *command[1:]).returncode == 0
        gc.collect()
    assert [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)] == []
