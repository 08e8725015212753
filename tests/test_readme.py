"""The README's examples work as written (tutorial patch, plugin, MRT shader)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mre_graph.session import Session

README = Path(__file__).resolve().parents[1] / "README.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def block_starting(lang: str, first_line: str) -> str:
    found = [b for b in blocks(lang) if b.startswith(first_line)]
    assert found, f"no {lang} block starting with {first_line!r} in the README"
    return found[0]


def test_tutorial_patch_renders(tmp_path, mre):
    patch = next(b for b in blocks("yaml") if "checker: {type: Pattern" in b)
    (tmp_path / "hello.yaml").write_text(patch)
    assert mre("validate", "hello.yaml").returncode == 0
    r = mre("render", "hello.yaml", "-o", "anim.png", "--frames", "2", "--stats")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "anim_0001.png").exists()


def test_plugin_example(tmp_path, gpu):
    folder = tmp_path / "my_nodes"
    folder.mkdir()
    (folder / "invert.py").write_text(block_starting("python", "# my_nodes/invert.py"))
    (folder / "invert.glsl").write_text(block_starting("glsl", "// my_nodes/invert.glsl"))
    s = Session.from_text("""
mre: 1
settings: {size: [4, 4]}
nodes:
  p: {type: Pattern, kind: solid, color_a: [0.25, 0.5, 1.0]}
  inv: {type: Invert, amount: 0.5}
links: [p.output -> inv.input]
outputs: {x: inv.output}
""", base_dir=tmp_path, plugins=[folder])
    np.testing.assert_allclose(s.render("x")[0, 0, :3], [0.5, 0.5, 0.5], rtol=1e-3)
    s.close()


def test_mrt_shader_example(tmp_path, gpu):
    folder = tmp_path / "shaders"
    folder.mkdir()
    (folder / "Toon_MRT.glsl").write_text(block_starting("glsl", "// Toon_MRT.glsl"))
    s = Session.from_text("""
mre: 1
settings: {size: [48, 48]}
nodes:
  cam: {type: Camera, position: [0, 3, 0.001], target: [0, 0, 0]}
  sun: {type: DirectionalLight, direction: [0, -1, 0], intensity: 1, ambient: [0, 0, 0]}
  scene: {type: Mesh, primitive: plane, size: [9, 0, 9], color: [0.5, 0.5, 0.5], shader: Toon_MRT}
  front: {type: FillFront}
links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light]
outputs: {color: front.color}
""", base_dir=tmp_path, plugins=[folder])
    np.testing.assert_allclose(s.render("color")[..., :3], 0.5, rtol=1e-3)  # lit band: albedo * 1
    s.close()
