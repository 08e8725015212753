"""`mre validate` checks what a patch names without GL: files exist, shaders are on the shader path."""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from helpers import assert_one_line_error
from mre_graph.imageio import write_png8
from mre_graph.resources import resource_dir


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

ABSOLUTE = re.compile(r"(^|[\s(:'\"])/[A-Za-z]")  # a POSIX absolute path in a message

FRONT = """
mre: 1
nodes:
  scene: {{type: Mesh{mesh}}}
  cam: {{type: Camera}}
  sun: {{type: DirectionalLight}}
  front: {{type: FillFront, shader: {shader}}}
links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light]
outputs: {{image: front.color}}
"""

TRIANGLE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"


def front(mesh: str = "", shader: str = "PhongDirectional_MRT") -> str:
    return FRONT.format(mesh=mesh, shader=shader)


def one_line(result, *needles: str) -> str:
    err = assert_one_line_error(result, *needles)
    assert len(err.splitlines()) == 1, err
    return err


def test_missing_mesh_file(mre, write_patch):
    write_patch(front(", file: models/bunny.glb"))
    one_line(mre("validate", "patch.yaml"), "patch.yaml:3:", "node 'scene' pin 'file'", "file not found",
             "models/bunny.glb")


def test_missing_mesh_texture(mre, write_patch):
    write_patch(front(", primitive: sphere, texture: wood.png"))
    one_line(mre("validate", "patch.yaml"), "patch.yaml:3:", "node 'scene' pin 'texture'", "file not found",
             "wood.png")


def test_missing_texture_of_a_scene_object(mre, write_patch):
    patch = write_patch("""
        mre: 1
        nodes:
          scene:
            type: Scene
            objects:
              - {primitive: plane}
              - {primitive: box, texture: textures/brick.png}
        outputs: {s: scene.scene}
        """)
    err = one_line(mre("validate", "patch.yaml"), "patch.yaml:7:", "node 'scene' pin 'objects'", "'texture'",
                   "file not found", "textures/brick.png")
    column = int(err.split("patch.yaml:7:")[1].split(":")[0])
    line = patch.read_text().splitlines()[6]
    assert column == line.index("textures/brick.png") + 1, err  # at the key's value, not the list


def test_missing_load_image_path(mre, write_patch):
    write_patch("mre: 1\nnodes:\n  img: {type: LoadImage, path: photos/nowhere.exr}\noutputs: {x: img.output}\n")
    one_line(mre("validate", "patch.yaml"), "patch.yaml:3:", "node 'img' pin 'path'", "file not found",
             "photos/nowhere.exr")


def test_misspelt_fill_front_shader(mre, write_patch):
    write_patch(front(shader="PhongDirectinal_MRT"))
    err = one_line(mre("validate", "patch.yaml"), "patch.yaml:6:", "node 'front' pin 'shader'",
                   "no MRT shader 'PhongDirectinal_MRT'", "did you mean 'PhongDirectional_MRT'")
    assert not ABSOLUTE.search(err) and "site-packages" not in err, err


def test_misspelt_object_shader(mre, write_patch):
    write_patch("mre: 1\nnodes:\n  scene:\n    type: Scene\n    objects:\n"
                "      - {primitive: sphere, shader: Constant_MTR}\noutputs: {s: scene.scene}\n")
    err = one_line(mre("validate", "patch.yaml"), "patch.yaml:6:", "node 'scene' pin 'objects'",
                   "no MRT shader 'Constant_MTR'", "did you mean 'Constant_MRT'")
    assert not ABSOLUTE.search(err), err


def test_render_time_shader_error_suggests_and_hides_paths(mre, write_patch):
    write_patch(front(shader="PhongDirectinal_MRT"))
    err = one_line(mre("render", "patch.yaml", "-o", "out.png", "--size", "16x16"), "patch.yaml:6:",
                   "node 'front' pin 'shader'", "did you mean 'PhongDirectional_MRT'")
    assert not ABSOLUTE.search(err) and "site-packages" not in err, err


def test_a_correct_patch_validates_until_its_files_go(mre, write_patch, tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "tri.obj").write_text(TRIANGLE_OBJ)
    write_png8(tmp_path / "wood.png", np.full((2, 2, 3), 128, np.uint8))
    write_patch(front(", file: models/tri.obj, texture: wood.png", shader="PhongDirectional_MRT_VSM"))
    ok = mre("validate", "patch.yaml")
    assert ok.returncode == 0 and ": ok (" in ok.stdout, ok.stderr
    (tmp_path / "wood.png").unlink()
    one_line(mre("validate", "patch.yaml"), "pin 'texture'", "file not found", "wood.png")


def _shipped() -> list[str]:
    return sorted(p.name for p in resource_dir("patches").glob("*.yaml"))


@pytest.mark.parametrize("name", _shipped())
def test_shipped_patches_validate_and_a_misspelt_shader_in_them_does_not(mre, tmp_path, name):
    shipped = resource_dir("patches")
    ok = mre("validate", shipped / name)
    assert ok.returncode == 0, ok.stderr
    copy = tmp_path / "patches"
    shutil.copytree(shipped, copy, ignore=shutil.ignore_patterns("__pycache__"))
    for patch in copy.glob("*.yaml"):
        patch.write_text(patch.read_text().replace("_MRT", "_MTR"))
    err = assert_one_line_error(mre("validate", copy / name), "pin 'shader'", "no MRT shader", "did you mean '")
    assert not ABSOLUTE.search(err), err
