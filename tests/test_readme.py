"""Every code block of the README and of the reference pages in docs/ that is meant to run, runs,
verbatim.

- ``sh`` blocks: each command, in order, in a scratch folder holding the tutorial's
  ``hello.yaml`` (and ``patches/`` of this checkout), must exit 0;
- ``python`` blocks run in that folder; the plugin example's files are loaded as a plugin;
- ``yaml`` blocks that are whole patches (``mre: 1``) validate; the MRT shader example compiles
  and renders.
A block preceded by ``<!-- readme-test: skip (reason) -->`` is not run (the two set-up
commands are what CI itself runs).
"""
from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from helpers import mre_command, reclaim_current_context

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"(<!-- readme-test: skip[^>]*-->\s*\n)?```(\w+)\n(.*?)```", re.S)


def blocks(lang: str, runnable: bool = True) -> list[str]:
    found = []
    for skip, fence, body in (b for page in PAGES for b in _BLOCK.findall(page.read_text())):
        if fence == lang and not (runnable and skip):
            found.append(body)
    return found


def block_starting(lang: str, first_line: str) -> str:
    found = [b for b in blocks(lang, runnable=False) if b.startswith(first_line)]
    assert found, f"no {lang} block starting with {first_line!r} in the README or docs/"
    return found[0]


@pytest.fixture
def workspace(tmp_path):
    (tmp_path / "hello.yaml").write_text(tutorial_patch())
    (tmp_path / "patches").symlink_to(ROOT / "patches")
    (tmp_path / "frames").mkdir()
    return tmp_path


def tutorial_patch() -> str:
    return next(b for b in blocks("yaml") if "checker: {type: Pattern" in b)


def commands() -> list[str]:
    lines = []
    for block in blocks("sh"):
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def test_the_readme_has_commands_to_run():
    assert len(commands()) >= 8 and any("--set" in c for c in commands())


@pytest.mark.parametrize("command", commands())
def test_readme_command_runs(workspace, command):
    if any(f".{kind}" in command for kind in ("mp4", "webm", "mov")):
        pytest.importorskip("av", reason="the video commands need PyAV (the video extra)")
    env = dict(os.environ, PATH=f"{Path(mre_command()[0]).parent}{os.pathsep}{os.environ['PATH']}")
    r = subprocess.run(command, shell=True, cwd=workspace, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, (command, r.stdout[-2000:], r.stderr[-2000:])


def test_tutorial_steps_show_what_they_say(sessions, workspace):
    """The --set step changes the image, and frame 1 re-runs only the animated nodes."""
    s = sessions.open(workspace / "hello.yaml", size=(32, 18))
    base = s.render("image", frame=0)
    assert s.value("wave.output") == [pytest.approx(0.5)]
    s.set("depth.b", -4.0)
    darker = s.render("image", frame=0)
    assert np.all(darker[..., :3] < base[..., :3] * 0.3)
    s.render("image", frame=1)
    assert s.stats.ran == ["wave", "depth", "bright"]
    with pytest.raises(Exception, match="linked"):
        s.set("bright.stops", 1.0)


@pytest.mark.parametrize("index", range(len(blocks("python"))))
def test_readme_python_runs(workspace, index, monkeypatch):
    code = blocks("python")[index]
    if code.startswith("# my_nodes/"):
        pytest.skip("a plugin file: loaded as a plugin by test_plugin_example")
    monkeypatch.chdir(workspace)
    if "moderngl_window" in code:  # the host-application example: the test extra installs it
        pytest.importorskip("moderngl_window", reason="moderngl-window is not installed (pip install moderngl-window)")
    try:
        exec(compile(code, f"README python block {index}", "exec"), {"__name__": "readme"})
    finally:  # a block that opens a context of its own (the host-application example) leaves it current
        reclaim_current_context()


def test_whole_yaml_patches_validate(workspace, mre):
    patches = [b for b in blocks("yaml") if b.startswith("mre: 1")]
    assert patches
    for i, text in enumerate(patches):
        (workspace / f"readme_{i}.yaml").write_text(text)
        r = mre("validate", workspace / f"readme_{i}.yaml")
        assert r.returncode == 0, (text, r.stderr)


def test_plugin_example(sessions, tmp_path, gpu):
    folder = tmp_path / "my_nodes"
    folder.mkdir()
    (folder / "invert.py").write_text(block_starting("python", "# my_nodes/invert.py"))
    (folder / "invert.glsl").write_text(block_starting("glsl", "// my_nodes/invert.glsl"))
    s = sessions.text("""
mre: 1
settings: {size: [4, 4]}
nodes:
  p: {type: Pattern, kind: solid, color_a: [0.25, 0.5, 1.0]}
  inv: {type: Invert, amount: 0.5}
links: [p.output -> inv.input]
outputs: {x: inv.output}
""", base_dir=tmp_path, plugins=[folder])
    np.testing.assert_allclose(s.render("x")[0, 0, :3], [0.5, 0.5, 0.5], rtol=1e-3)


def test_mrt_shader_example(sessions, tmp_path, gpu):
    folder = tmp_path / "shaders"
    folder.mkdir()
    (folder / "Toon_MRT.glsl").write_text(block_starting("glsl", "// Toon_MRT.glsl"))
    s = sessions.text("""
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


def test_material_parameters_example(sessions, tmp_path, gpu):
    folder = tmp_path / "shaders"
    folder.mkdir()
    (folder / "Bands_MRT.glsl").write_text(block_starting("glsl", "// Bands_MRT.glsl"))
    text = """
mre: 1
settings: {size: [32, 32]}
nodes:
  cam: {type: Camera, position: [0, 3, 0.001], target: [0, 0, 0]}
  sun: {type: DirectionalLight, direction: [0.8, -0.6, 0], intensity: 1, ambient: [0, 0, 0]}
  bands: {type: Bands_MRT, bands: 2}
  scene: {type: Mesh, primitive: plane, size: [9, 0, 9], color: [0.5, 0.5, 0.5]}
  front: {type: FillFront}
links: [bands.material -> scene.material, scene.scene -> front.scene, cam.camera -> front.camera,
        sun.light -> front.light]
outputs: {color: front.color}
"""
    s = sessions.text(text, base_dir=tmp_path, plugins=[folder])
    # the light's cosine on the plane is 0.6: in 2 bands a tone of 0.5, in 3 of 2/3 (both away from
    # a band's edge, where the last bit of a driver's arithmetic would pick the band)
    np.testing.assert_allclose(s.render("color")[16, 16, :3], 0.5 * 0.5, rtol=2e-3)
    s.set("bands.bands", 3)
    np.testing.assert_allclose(s.render("color")[16, 16, :3], 0.5 * 2 / 3, rtol=2e-3)
    s.set("bands.rimWidth", 1.0)  # every pixel in the rim: its colour added
    np.testing.assert_allclose(s.render("color")[16, 16, :3], 0.5 * 2 / 3 + np.array([1.0, 0.8, 0.5]), rtol=2e-3)
