"""Plugins: folders of Python files with their own GLSL, installed entry points, clashes."""
from __future__ import annotations

import json
import os
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mre_graph.errors import MreError, ShaderError
from mre_graph.registry import build_registry

PLUGINS = Path(__file__).parent / "plugins"

INVERT_PATCH = """
mre: 1
settings: {size: [6, 4]}
nodes:
  p: {type: Pattern, kind: solid, color_a: [0.25, 0.5, 0.75, 1]}
  inv: {type: Invert}
links: [p.output -> inv.input]
outputs: {image: inv.output}
"""


def test_plugin_folder_node_with_its_own_shader(sessions, tmp_path, gpu):
    registry = build_registry([PLUGINS / "invert"])
    assert "Invert" in registry and "plugin file" in registry.get("Invert").source
    s = sessions.text(INVERT_PATCH, base_dir=tmp_path, registry=registry)
    img = s.render("image")
    np.testing.assert_allclose(img[..., :3], np.broadcast_to([0.75, 0.5, 0.25], (4, 6, 3)), rtol=1e-3)


def test_plugin_shader_edit_reruns_the_node(sessions, tmp_path, gpu):
    folder = tmp_path / "myplugin"
    folder.mkdir()
    for f in (PLUGINS / "invert").iterdir():
        if f.is_file():
            (folder / f.name).write_text(f.read_text())
    s = sessions.text(INVERT_PATCH, base_dir=tmp_path, plugins=[folder])
    s.render()
    s.render()
    assert s.stats.ran == []
    common = folder / "invert_common.glsl"
    common.write_text("vec3 invert_rgb(vec3 c) { return vec3(2.0) - c; }\n")
    os.utime(common, ns=(os.stat(common).st_mtime_ns + 10**9,) * 2)
    img = s.render("image")
    assert s.stats.ran == ["inv"]  # an included file changed: only its node re-runs
    np.testing.assert_allclose(img[0, 0, :3], [1.75, 1.5, 1.25], rtol=1e-3)


def test_shader_compile_error_names_file_line_and_node(sessions, tmp_path, gpu):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "invert.py").write_text((PLUGINS / "invert" / "invert.py").read_text())
    (folder / "invert.glsl").write_text(textwrap.dedent("""\
        uniform sampler2D src;

        vec4 mre_pixel(ivec2 pixel) {
            return undefined_thing(pixel);
        }
        """))
    s = sessions.text(INVERT_PATCH, base_dir=tmp_path, plugins=[folder])
    with pytest.raises(ShaderError) as info:
        s.render()
    d = info.value.diagnostics[0]
    assert d.node == "inv" and d.location.file.endswith("invert.glsl") and d.location.line == 4
    assert "undefined_thing" in d.message


def test_name_clash_names_both_sources():
    with pytest.raises(MreError) as info:
        build_registry([PLUGINS / "clash"])
    text = str(info.value)
    assert "'Exposure' is defined twice" in text and "exposure_again.py" in text and "mre_graph.nodes" in text


def test_broken_plugin_file_reports_file_and_line():
    with pytest.raises(MreError) as info:
        build_registry([PLUGINS / "broken"])
    d = info.value.diagnostics[0]
    assert d.location.file.endswith("bad.py") and d.location.line == 3 and "syntax error" in d.message


def test_missing_plugin_folder(tmp_path):
    with pytest.raises(MreError, match="plugin folder not found"):
        build_registry([tmp_path / "nope"])


def _fake_distribution(root: Path) -> None:
    """An installed distribution as pip leaves it: a module plus .dist-info with entry_points.txt."""
    (root / "mre_demo_plugin.py").write_text(textwrap.dedent('''
        from mre_graph import Input, Node, Output

        class Halve(Node):
            """Multiplies a number by 0.5."""
            value = Input("float", 1.0)
            output = Output("float")

            def evaluate(self, ctx, value):
                return value * 0.5
        '''))
    info = root / "mre_demo_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mre-demo-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[mre_graph.nodes]\ndemo = mre_demo_plugin\n")
    (info / "RECORD").write_text("")


def test_installed_entry_point_plugin(tmp_path, mre):
    site = tmp_path / "site"
    site.mkdir()
    _fake_distribution(site)
    env = {"PYTHONPATH": os.pathsep.join([str(site)] + sys.path)}
    listed = mre("nodes", "Halve", "--json", env=env)
    assert listed.returncode == 0, listed.stderr
    info = json.loads(listed.stdout)
    assert info["type"] == "Halve" and "entry point 'demo = mre_demo_plugin'" in info["source"]
    assert info["plugin"] == "mre_demo_plugin"
    # the listing marks what plugins brought, and only that
    lines = mre("nodes", "--plugins", PLUGINS / "invert", env=env).stdout.splitlines()
    marked = {line.split()[0]: line for line in lines if line.startswith("  ")}
    assert "[plugin mre_demo_plugin]" in marked["Halve"] and "[plugin invert/]" in marked["Invert"]
    assert not any("[plugin" in marked[name] for name in ("FillFront", "SSAO", "ToneMapping", "DemoScene"))
    patch = tmp_path / "halve.yaml"
    patch.write_text("mre: 1\nnodes: {h: {type: Halve, value: 3}}\noutputs: {x: h.output}\n")
    assert mre("validate", patch, env=env).returncode == 0
    assert mre("validate", patch).returncode == 1  # without the distribution the type is unknown
