"""A glTF file's camera as the specification places it: on any node of the hierarchy (its
parents' transforms applied, a scale on them taken out), the perspective camera that node names
(its own yfov, znear and zfar; aspectRatio is optional and the render size decides the aspect),
and a one-line error for a file without one or with an orthographic one.

Each camera is checked against the Camera node given the same pose by position/target: the same
G-buffer, so the file's camera is where the specification puts it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import assert_one_line_error
from mre_graph.session import Session
from test_gltf import gltf_document, write_glb, write_gltf
from test_gltf_reader import quaternion


@pytest.fixture
def mre(mre_here):
    return mre_here


def patch(camera: str) -> str:
    return f"""
mre: 1
settings: {{size: [64, 48]}}
nodes:
  cam: {{type: Camera, {camera}}}
  scene: {{type: Scene, objects: [{{file: quad.gltf}}]}}
  front: {{type: FillFront, shader: Constant_MRT}}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
outputs: {{image: front.color, position: front.position}}
"""


def with_cameras(nodes: list[dict], cameras: list[dict], roots: list[int]) -> dict:
    """The quad document of tests/test_gltf.py with ``nodes`` after its quad node (index 0) and
    ``cameras``; the scene's roots are the quad and ``roots``."""
    doc = gltf_document()
    doc["nodes"] += nodes
    doc["cameras"] = cameras
    doc["scenes"] = [{"nodes": [0, *roots]}]
    return doc


def render(folder, camera: str) -> tuple[np.ndarray, object]:
    """The position buffer under the patch's Camera pins ``camera``, and the camera value."""
    with Session.from_text(patch(camera), base_dir=folder) as session:
        position = np.asarray(session.render("position"), np.float64)
        return position, session.value("cam.camera")[0]


def perspective(yfov: float, znear: float, zfar: float | None = None, **extra) -> dict:
    lens = {"yfov": yfov, "znear": znear, **extra}
    if zfar is not None:
        lens["zfar"] = zfar
    return {"type": "perspective", "perspective": lens}


def assert_same_view(folder, file_camera: str, pins: str) -> np.ndarray:
    """The file's camera draws the G-buffer of the Camera node posed by ``pins``."""
    got, _ = render(folder, file_camera)
    want, _ = render(folder, pins)
    assert (want[..., 3] == 1).sum() > 200
    np.testing.assert_array_equal(got[..., 3], want[..., 3])
    np.testing.assert_allclose(got, want, atol=1e-5)
    return got


def test_a_camera_on_a_child_node_is_placed_by_its_parents(tmp_path):
    """Parent: translation (1.25, 0, 6), rotation 20 degrees about +y, scale 2; child: a
    translation (0, 0, -2) in the parent's frame (4 world units, the scale applied to the
    position) and the camera. The camera sits at parent + R (0, 0, -4) and looks down the
    parent's -z; the parent's scale does not shrink the view."""
    angle = math.radians(20)
    nodes = [{"translation": [1.25, 0, 6], "rotation": quaternion((0, 1, 0), angle), "scale": [2, 2, 2],
              "children": [2]},
             {"translation": [0, 0, -2], "camera": 0}]
    write_gltf(tmp_path, with_cameras(nodes, [perspective(1.0, 0.1, 100)], [1]), "quad.gltf")
    eye = np.array([1.25 - 4 * math.sin(angle), 0, 6 - 4 * math.cos(angle)])
    forward = np.array([-math.sin(angle), 0, -math.cos(angle)])
    target = eye + forward
    pins = (f"position: [{float(eye[0])!r}, 0, {float(eye[2])!r}], "
            f"target: [{float(target[0])!r}, 0, {float(target[2])!r}], "
            f"fov: {math.degrees(1.0)!r}, near: 0.1, far: 100")
    assert_same_view(tmp_path, "file: quad.gltf", pins)


def test_no_aspect_ratio_and_no_zfar_are_the_specs_defaults(tmp_path):
    """aspectRatio is optional (the render's aspect is used whatever it says); no zfar is an
    infinite far plane, drawn with the far plane at 1000 (well past znear)."""
    nodes = [{"translation": [1.25, 0, 3], "camera": 0}]
    write_gltf(tmp_path, with_cameras(nodes, [perspective(0.9, 0.05)], [1]), "quad.gltf")
    _, camera = render(tmp_path, "file: quad.gltf")
    assert camera.near == pytest.approx(0.05) and camera.far == pytest.approx(1000)
    assert camera.fov == pytest.approx(math.degrees(0.9))
    assert_same_view(tmp_path, "file: quad.gltf",
                     f"position: [1.25, 0, 3], target: [1.25, 0, 2], fov: {math.degrees(0.9)!r}, near: 0.05, far: 1000")
    write_gltf(tmp_path, with_cameras(nodes, [perspective(0.9, 0.05, aspectRatio=0.2)], [1]), "quad.gltf")
    assert_same_view(tmp_path, "file: quad.gltf",
                     f"position: [1.25, 0, 3], target: [1.25, 0, 2], fov: {math.degrees(0.9)!r}, near: 0.05, far: 1000")


def test_the_node_s_own_camera_gives_the_clip_planes(tmp_path):
    """Two cameras: the first (zfar 1.5) names no node; the node's camera is the second (zfar
    100), whose planes are used, so the quad 3 units away is drawn."""
    nodes = [{"translation": [1.25, 0, 3], "camera": 1}]
    cameras = [perspective(0.5, 0.2, 1.5), perspective(1.0, 0.1, 100)]
    write_gltf(tmp_path, with_cameras(nodes, cameras, [1]), "quad.gltf")
    _, camera = render(tmp_path, "file: quad.gltf")
    assert (camera.near, camera.far) == (pytest.approx(0.1), pytest.approx(100))
    assert_same_view(tmp_path, "file: quad.gltf",
                     f"position: [1.25, 0, 3], target: [1.25, 0, 2], fov: {math.degrees(1.0)!r}, near: 0.1, far: 100")


def test_the_first_camera_in_scene_order_and_glb_alike(tmp_path):
    """Two camera nodes: the first one the scene reaches depth first is used, in .glb as in .gltf."""
    nodes = [{"children": [2]}, {"translation": [1.25, 0, 3], "camera": 0}, {"translation": [9, 9, 9], "camera": 0}]
    doc = with_cameras(nodes, [perspective(1.0, 0.1, 100)], [1, 3])
    write_glb(tmp_path, doc, "cam.glb")
    write_gltf(tmp_path, doc, "quad.gltf")
    pins = f"position: [1.25, 0, 3], target: [1.25, 0, 2], fov: {math.degrees(1.0)!r}, near: 0.1, far: 100"
    assert_same_view(tmp_path, "file: cam.glb", pins)
    assert_same_view(tmp_path, "file: quad.gltf", pins)


@pytest.mark.parametrize("case, needle", [
    ("none", "the file has no camera"),
    ("unplaced", "no node of its scene holds a camera"),
    ("orthographic", "only perspective cameras are drawn"),
    ("flat", "do not make a frustum"),
])
def test_a_file_without_a_usable_camera_is_a_one_line_error_in_validate_and_render(tmp_path, mre, case, needle):
    cameras = {"none": [], "unplaced": [perspective(1.0, 0.1)],
               "orthographic": [{"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1,
                                                                         "zfar": 10}}],
               "flat": [perspective(0.0, 0.1)]}[case]
    nodes = [] if case in ("none", "unplaced") else [{"translation": [1.25, 0, 3], "camera": 0}]
    doc = with_cameras(nodes, cameras, [1] if nodes else [])
    if case == "none":
        del doc["cameras"]
    write_gltf(tmp_path, doc, "quad.gltf")
    (tmp_path / "p.yaml").write_text(patch("file: quad.gltf"))
    assert_one_line_error(mre("validate", "p.yaml"), "quad.gltf", needle, "'cam'", "'file'")
    assert_one_line_error(mre("render", "p.yaml", "-o", "out.png"), "quad.gltf", needle, "'cam'", "'file'")
    assert not (tmp_path / "out.png").exists()
