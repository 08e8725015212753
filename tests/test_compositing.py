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
