"""Files for compositors, read back with OpenImageIO (a reader nobody here wrote)."""
from __future__ import annotations

import numpy as np
import pytest

from mre_graph.session import Session

oiio = pytest.importorskip("OpenImageIO", reason="the compositing checks read files with OpenImageIO (test extra)")

PATCH = """
mre: 1
settings: {size: [96, 64]}
nodes:
  cam: {type: Camera, position: [3, 2.5, 6], target: [0, 0.5, 0], fov: 45, near: 0.1, far: 200}
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [10, 0, 10]}
      - {primitive: sphere, radius: 0.8, translate: [0, 0.8, 0]}
  front: {type: FillFront, shader: Constant_MRT}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
outputs: {depth: front.depth, position: front.position}
"""


@pytest.mark.parametrize("camera", ["fov: 45", "fov: 20, near: 2, far: 50"])
def test_depth_is_float_z_distance(tmp_path, mre, camera):
    """``-o x.exr`` of a depth output: one float32 channel named Z holding the distance along the
    view axis (what Blender's Depth.Z and Nuke's depth.Z hold), the background far away; equal to
    the position buffer's -z to float precision."""
    text = PATCH.replace("fov: 45, near: 0.1, far: 200", camera)
    (tmp_path / "p.yaml").write_text(text)
    res = mre("render", "p.yaml", "--output", "depth", "-o", "d.exr")
    assert res.returncode == 0, res.stderr
    image = oiio.ImageInput.open(str(tmp_path / "d.exr"))
    spec = image.spec()
    assert list(spec.channelnames) == ["Z"] and spec.format == oiio.FLOAT, (spec.channelnames, spec.format)
    z = image.read_image(format=oiio.FLOAT)[..., 0]
    image.close()
    with Session.from_text(text, base_dir=tmp_path) as s:
        position = s.render("position")
    drawn = position[..., 3] == 1
    assert drawn.mean() > 0.5 and (~drawn).sum() > 50
    np.testing.assert_allclose(z[drawn], -position[..., 2][drawn], rtol=2e-4)
    assert np.all(z[~drawn] >= 1e9)


def attributes(path) -> dict:
    image = oiio.ImageInput.open(str(path))
    out = {a.name: a.value for a in image.spec().extra_attribs}
    pixels = image.read_image(format=oiio.FLOAT)
    image.close()
    return out, pixels


def test_buffers_carry_their_camera_and_rebuild_the_world(tmp_path, mre):
    """Position EXRs say where they were seen from: worldToCamera turns the view-space positions
    back into world space (the ground at y = 0, the ball's surface 0.8 from its centre), and
    worldToNDC sends those points to their own pixels. Colour says its primaries, every file
    the software, the frame rate and the frame."""
    (tmp_path / "p.yaml").write_text(PATCH.replace("outputs: {depth: front.depth, position: front.position}",
                                                   "outputs: {depth: front.depth, position: front.position, "
                                                   "color: front.color}"))
    res = mre("render", "p.yaml", "--output", "position", "--output", "color", "-o", "x.exr", "--frames", "3:3")
    assert res.returncode == 0, res.stderr
    found = sorted(p.name for p in tmp_path.glob("x_*.exr"))
    assert len(found) == 2, found
    position_file = next(p for p in tmp_path.glob("x_position*.exr"))
    color_file = next(p for p in tmp_path.glob("x_color*.exr"))
    attrs, position = attributes(position_file)
    assert attrs["software"].startswith("MRE ") and attrs["framesPerSecond"] == (30, 1) and attrs["mre:frame"] == 3
    assert "chromaticities" not in attrs  # positions are data, not colour
    w2c = np.array(attrs["worldToCamera"], np.float64).reshape(4, 4)
    w2ndc = np.array(attrs["worldToNDC"], np.float64).reshape(4, 4)
    drawn = position[..., 3] == 1
    camera_space = position[..., :3][drawn].astype(np.float64) * [1, 1, -1]  # OpenEXR's camera looks down +z
    world = (np.c_[camera_space, np.ones(len(camera_space))] @ np.linalg.inv(w2c))[:, :3]
    on_ground = np.abs(world[:, 1]) < 1e-4
    on_ball = np.abs(np.linalg.norm(world - [0, 0.8, 0], axis=1) - 0.8) < 0.015  # the default sphere's facets
    assert on_ground.sum() > 1000 and on_ball.sum() > 200
    assert np.all(on_ground | on_ball)  # every pixel back on the surface it shows
    ndc = np.c_[world, np.ones(len(world))] @ w2ndc
    uv = ndc[:, :2] / ndc[:, 3:4]
    rows, cols = np.nonzero(drawn)
    h, w = drawn.shape
    np.testing.assert_allclose(uv[:, 0], (cols + 0.5) / w, atol=1e-4)
    np.testing.assert_allclose(uv[:, 1], (rows + 0.5) / h, atol=1e-4)
    colour, _ = attributes(color_file)
    np.testing.assert_allclose(colour["chromaticities"], [0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290],
                               atol=1e-6)


def test_colour_pngs_say_srgb_and_data_pngs_do_not(tmp_path, mre):
    """Colour PNGs carry the sRGB chunk (with gAMA and cHRM for older readers); data such as
    positions does not pretend to be colour. Read by Pillow and by OpenImageIO."""
    from PIL import Image as PILImage

    (tmp_path / "p.yaml").write_text(PATCH.replace("outputs: {depth: front.depth, position: front.position}",
                                                   "outputs: {color: front.color, position: front.position}"))
    for encode in ("gpu", "cpu"):
        res = mre("render", "p.yaml", "--output", "all", "-o", f"{encode}.png", "--encode", encode)
        assert res.returncode == 0, res.stderr
        colour, data = tmp_path / f"{encode}_color.png", tmp_path / f"{encode}_position.png"
        with PILImage.open(colour) as image:
            assert image.info.get("srgb") == 0 and abs(image.info.get("gamma", 0) - 0.45455) < 1e-5
        with PILImage.open(data) as image:
            assert "srgb" not in image.info and "gamma" not in image.info
        spec = oiio.ImageInput.open(str(colour)).spec()
        assert spec.get_string_attribute("oiio:ColorSpace").lower().startswith("srgb")
