"""Files for compositors, read back with OpenImageIO (a reader nobody here wrote)."""
from __future__ import annotations

import contextlib

import numpy as np
import pytest

from mre_graph.session import Session

oiio = pytest.importorskip("OpenImageIO", reason="the compositing checks read files with OpenImageIO (test extra)")


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here): the files are the
    CLI's own, what is under test is how a reader nobody here wrote sees them."""
    return mre_here


@contextlib.contextmanager
def image_input(path, config=None):
    """An OpenImageIO ``ImageInput`` on ``path`` (opened with ``config`` if given), closed on leaving."""
    image = oiio.ImageInput.open(str(path)) if config is None else oiio.ImageInput.open(str(path), config)
    assert image is not None, oiio.geterror()
    try:
        yield image
    finally:
        image.close()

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
    with image_input(tmp_path / "d.exr") as image:
        spec = image.spec()
        assert list(spec.channelnames) == ["Z"] and spec.format == oiio.FLOAT, (spec.channelnames, spec.format)
        z = image.read_image(format=oiio.FLOAT)[..., 0]
    with Session.from_text(text, base_dir=tmp_path) as s:
        position = s.render("position")
    drawn = position[..., 3] == 1
    assert drawn.mean() > 0.5 and (~drawn).sum() > 50
    np.testing.assert_allclose(z[drawn], -position[..., 2][drawn], rtol=2e-4)
    assert np.all(z[~drawn] >= 1e9)


def attributes(path) -> dict:
    with image_input(path) as image:
        out = {a.name: a.value for a in image.spec().extra_attribs}
        pixels = image.read_image(format=oiio.FLOAT)
    return out, pixels


def channels(path) -> dict[str, tuple[np.ndarray, str]]:
    """Every channel of a file as OpenImageIO reads it: name -> (pixels, its stored type)."""
    with image_input(path) as image:
        spec = image.spec()
        pixels = image.read_image(format=oiio.FLOAT)
        formats = list(spec.channelformats) or [spec.format] * spec.nchannels
    return {name: (pixels[..., i], str(formats[i])) for i, name in enumerate(spec.channelnames)}


def test_buffers_carry_their_camera_and_rebuild_the_world(tmp_path, mre):
    """Position EXRs say where they were seen from: worldToCamera turns the view-space positions
    back into world space (the ground at y = 0, the ball's surface 0.8 from its centre), and
    worldToNDC sends those points to their own pixels. Colour says its primaries, every file
    the software, the frame rate and the frame."""
    (tmp_path / "p.yaml").write_text(PATCH.replace("outputs: {depth: front.depth, position: front.position}",
                                                   "outputs: {depth: front.depth, position: front.position, "
                                                   "color: front.color}"))
    res = mre("render", "p.yaml", "--output", "position", "-o", "x.exr", "--frames", "3:3")
    assert res.returncode == 0, res.stderr
    position_file = next(p for p in tmp_path.glob("x*.exr"))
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
    res = mre("render", "p.yaml", "--output", "color", "-o", "c.exr")
    assert res.returncode == 0, res.stderr
    colour, _ = attributes(tmp_path / "c.exr")
    np.testing.assert_allclose(colour["chromaticities"], [0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290],
                               atol=1e-6)


def test_several_outputs_go_into_one_multilayer_exr(tmp_path, mre):
    """``--output all -o x.exr``: one file, a pass an output under Blender's names (the layer is
    what comes before the last dot), each in its own type: colour half, position float X Y Z W,
    the normal's GI flag a channel of its own, depth one float Z; the header's camera rebuilds
    the world from the Position pass. Read by OpenImageIO."""
    (tmp_path / "p.yaml").write_text(PATCH.replace(
        "outputs: {depth: front.depth, position: front.position}",
        "outputs: {color: front.color, position: front.position, normal: front.normal, depth: front.depth}"))
    res = mre("render", "p.yaml", "--output", "all", "-o", "x.exr")
    assert res.returncode == 0, res.stderr
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".exr"] == ["x.exr"]
    got = channels(tmp_path / "x.exr")
    assert sorted(got) == sorted(["ViewLayer.Color.R", "ViewLayer.Color.G", "ViewLayer.Color.B", "ViewLayer.Color.A",
                                  "ViewLayer.Position.X", "ViewLayer.Position.Y", "ViewLayer.Position.Z",
                                  "ViewLayer.Position.W", "ViewLayer.Normal.X", "ViewLayer.Normal.Y",
                                  "ViewLayer.Normal.Z", "ViewLayer.Normal.GI", "ViewLayer.Depth.Z"]), sorted(got)
    assert {name: kind for name, (_, kind) in got.items()} == {
        name: "float" if ".Position." in name or ".Depth." in name else "half" for name in got}
    with Session.from_text((tmp_path / "p.yaml").read_text(), base_dir=tmp_path) as s:
        want = s.render(["color", "position", "normal"])
    for layer, name, letters in (("Color", "color", "RGBA"), ("Position", "position", "XYZW"),
                                 ("Normal", "normal", "XYZ")):
        for i, letter in enumerate(letters):
            np.testing.assert_allclose(got[f"ViewLayer.{layer}.{letter}"][0], want[name][..., i], atol=1e-3)
    np.testing.assert_array_equal(got["ViewLayer.Normal.GI"][0], want["normal"][..., 3])
    drawn = want["position"][..., 3] == 1
    np.testing.assert_allclose(got["ViewLayer.Depth.Z"][0][drawn], -want["position"][..., 2][drawn], rtol=2e-4)
    attrs, _ = attributes(tmp_path / "x.exr")
    w2c = np.array(attrs["worldToCamera"], np.float64).reshape(4, 4)
    camera_space = np.stack([got[f"ViewLayer.Position.{c}"][0][drawn] for c in "XYZ"], axis=1) * [1, 1, -1]
    world = (np.c_[camera_space, np.ones(len(camera_space))] @ np.linalg.inv(w2c))[:, :3]
    on_ground = np.abs(world[:, 1]) < 1e-4
    on_ball = np.abs(np.linalg.norm(world - [0, 0.8, 0], axis=1) - 0.8) < 0.015
    assert np.all(on_ground | on_ball) and on_ground.sum() > 1000
    assert attrs["software"].startswith("MRE ") and "chromaticities" in attrs


def test_colour_pngs_say_srgb_and_data_pngs_do_not(tmp_path, mre):
    """Colour PNGs carry the sRGB chunk (with gAMA and cHRM for older readers); data such as
    normals does not pretend to be colour. Read by Pillow and by OpenImageIO."""
    from PIL import Image as PILImage

    (tmp_path / "p.yaml").write_text(PATCH.replace("outputs: {depth: front.depth, position: front.position}",
                                                   "outputs: {color: front.color, normal: front.normal}"))
    for encode in ("gpu", "cpu"):
        res = mre("render", "p.yaml", "--output", "all", "-o", f"{encode}.png", "--encode", encode)
        assert res.returncode == 0, res.stderr
        colour, data = tmp_path / f"{encode}_color.png", tmp_path / f"{encode}_normal.png"
        with PILImage.open(colour) as image:
            assert image.info.get("srgb") == 0 and abs(image.info.get("gamma", 0) - 0.45455) < 1e-5
        with PILImage.open(data) as image:
            assert "srgb" not in image.info and "gamma" not in image.info
        with image_input(colour) as image:
            assert image.spec().get_string_attribute("oiio:ColorSpace").lower().startswith("srgb")


def oiio_pixels(path) -> tuple[np.ndarray, str]:
    """A PNG's stored samples as OpenImageIO reads them (alpha left unassociated), and their type."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    with image_input(path, config) as image:
        spec = image.spec()
        pixels = image.read_image(format=spec.format)
    return pixels, str(spec.format)


def test_normal_pngs_hold_unit_vectors_mapped_to_the_byte_range(tmp_path, mre):
    """A normal buffer written to PNG is n * 0.5 + 0.5 in RGB, not clipped at 0, and its GI flag
    (not opacity) is left out; the GPU and the CPU encoders give the same bytes."""
    (tmp_path / "p.yaml").write_text(PATCH.replace("outputs: {depth: front.depth, position: front.position}",
                                                   "outputs: {normal: front.normal}"))
    with Session.from_text((tmp_path / "p.yaml").read_text(), base_dir=tmp_path) as s:
        normal = s.render("normal").astype(np.float64)
    drawn = normal[..., 3] > 0.5
    assert (normal[..., :3][drawn] < -0.3).any()  # some components are negative: clipping would show
    files = {}
    for encode in ("gpu", "cpu"):
        res = mre("render", "p.yaml", "-o", f"{encode}.png", "--encode", encode)
        assert res.returncode == 0, res.stderr
        files[encode], kind = oiio_pixels(tmp_path / f"{encode}.png")
        assert kind == "uint8" and files[encode].shape[2] == 3
    np.testing.assert_array_equal(files["gpu"], files["cpu"])
    want = (normal[..., :3] * 0.5 + 0.5) * 255
    error = files["gpu"].astype(np.float64) - want
    assert np.abs(error).max() <= 1.5 and abs(error.mean()) < 0.05  # the dither's spread, unbiased


def test_16_bit_pngs(tmp_path, mre):
    """``--png-bits 16``: 16-bit samples (OpenImageIO reads uint16), sRGB-encoded linear colour
    within half a step of the float64 reference and tagged sRGB; normals mapped as in 8 bits;
    a non-PNG output or a bit depth PNG has not is a one-line error."""
    from PIL import Image as PILImage

    (tmp_path / "p.yaml").write_text(PATCH.replace("outputs: {depth: front.depth, position: front.position}",
                                                   "outputs: {color: front.color, normal: front.normal}"))
    res = mre("render", "p.yaml", "--output", "all", "--png-bits", "16", "-o", "x.png")
    assert res.returncode == 0, res.stderr
    with Session.from_text((tmp_path / "p.yaml").read_text(), base_dir=tmp_path) as s:
        want = s.render(["color", "normal"])
    colour, kind = oiio_pixels(tmp_path / "x_color.png")
    assert kind == "uint16"
    linear = np.clip(want["color"][..., :3].astype(np.float64), 0, 1)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    assert np.abs(colour[..., :3] - srgb * 65535).max() <= 0.5 + 1e-6
    with PILImage.open(tmp_path / "x_color.png") as image:
        assert image.info.get("srgb") == 0
    normal, kind = oiio_pixels(tmp_path / "x_normal.png")
    assert kind == "uint16" and normal.shape[2] == 3
    assert np.abs(normal - (want["normal"][..., :3].astype(np.float64) * 0.5 + 0.5) * 65535).max() <= 0.5 + 1e-6
    assert len(np.unique(normal[..., :3])) > 256  # more levels than 8 bits have
    bad = mre("render", "p.yaml", "--png-bits", "16", "-o", "x.exr")
    assert bad.returncode == 1 and bad.stderr.count("\n") == 1 and "--png-bits 16 goes with PNG" in bad.stderr
    bad = mre("render", "p.yaml", "--png-bits", "12", "-o", "x.png")
    assert bad.returncode == 1 and bad.stderr.count("\n") == 1 and "--png-bits" in bad.stderr


def test_the_default_exr_is_scene_linear(tmp_path, mre):
    """``-o x.exr`` without ``--output`` writes the patch's first scene-linear output (on the
    default patch FillFront's HDR colour, not the tone-mapped image), says so, and tags what each
    file holds; the display-referred image still goes where it is asked for."""
    res = mre("render", "--size", "48x27", "-o", "x.exr")
    assert res.returncode == 0, res.stderr
    assert "holds 'color', the first scene-linear output" in res.stderr
    attrs, pixels = attributes(tmp_path / "x.exr")
    assert attrs["mre:encoding"] == "linear" and "chromaticities" in attrs
    from mre_graph.resources import resource_dir
    with Session.open(resource_dir("patches") / "mre.yaml", size=(48, 27)) as s:
        hdr = s.render("color")
    np.testing.assert_allclose(pixels[..., :3], hdr[..., :3], rtol=1e-3, atol=1e-3)
    assert hdr[..., :3].max() > 1.0  # scene-linear: values above display white survive
    res = mre("render", "--size", "48x27", "--output", "image", "-o", "y.exr")
    assert res.returncode == 0 and "note" not in res.stderr, res.stderr
    attrs, _ = attributes(tmp_path / "y.exr")
    assert attrs["mre:encoding"] == "display"


COVERAGE = """
mre: 1
settings: {size: [80, 56]}
nodes:
  cam: {type: Camera, position: [1.8, 1.6, 3.2], target: [0, 0.5, 0], fov: 40}
  scene:
    type: Scene
    objects:
      - {primitive: box, size: [1.6, 0.4, 1.6]}
      - {primitive: sphere, radius: 0.7, translate: [0.2, 1.0, 0]}
  front: {type: FillFront, shader: Constant_MRT, background: BACKGROUND}
  fog: {type: Fog, density: 0.08, fog_background: FOG_BACKGROUND}
  tone: {type: ToneMap}
  aa: {type: FXAA}
links:
  - scene.scene -> front.scene
  - cam.camera -> front.camera
  - front.color -> fog.color
  - front.position -> fog.position
  - fog.output -> tone.input
  - tone.output -> aa.input
outputs: {image: aa.output, color: front.color, fog: fog.output, position: front.position}
"""


@pytest.mark.parametrize("fog_background", [False, True])
def test_colour_outputs_carry_coverage_in_alpha(tmp_path, mre, fog_background):
    """A transparent background gives a matte: FillFront's colour alpha is 1 on geometry and 0
    elsewhere; fog composites over it (alpha' = alpha + opacity (1 - alpha): a fogged background is
    as opaque as its fog); tone mapping keeps it and FXAA blends it along edges, so the display
    PNG keeps an alpha that is 0 on the background away from the silhouettes. Read with OpenImageIO."""
    text = COVERAGE.replace("BACKGROUND", "[0, 0, 0, 0]").replace("FOG_[0, 0, 0, 0]", str(fog_background).lower())
    (tmp_path / "p.yaml").write_text(text)
    res = mre("render", "p.yaml", "--output", "color", "--output", "fog", "--output", "position", "-o", "x.exr")
    assert res.returncode == 0, res.stderr
    passes = channels(tmp_path / "x.exr")
    drawn = passes["ViewLayer.Position.W"][0] == 1
    assert 0.15 < drawn.mean() < 0.7
    np.testing.assert_array_equal(passes["ViewLayer.Color.A"][0], drawn.astype(np.float32))
    fog_alpha = passes["ViewLayer.Fog.A"][0]
    np.testing.assert_array_equal(fog_alpha[drawn], 1.0)
    if fog_background:
        np.testing.assert_allclose(fog_alpha[~drawn], 1.0, atol=1e-3)  # the sky is all fog: opaque
    else:
        np.testing.assert_array_equal(fog_alpha[~drawn], 0.0)
    res = mre("render", "p.yaml", "-o", "x.png")
    assert res.returncode == 0, res.stderr
    with image_input(tmp_path / "x.png") as image:
        assert image.spec().nchannels == (3 if fog_background else 4)  # an opaque alpha is dropped
        alpha = image.read_image(format=oiio.FLOAT)[..., -1]
    if not fog_background:
        near_silhouette = np.zeros_like(drawn)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                near_silhouette |= np.roll(drawn, (dy, dx), axis=(0, 1)) != drawn
        np.testing.assert_array_equal(alpha[drawn & ~near_silhouette], 1.0)
        np.testing.assert_array_equal(alpha[~drawn & ~near_silhouette], 0.0)
        edge = alpha[near_silhouette]
        assert ((edge > 0) & (edge < 1)).any()  # FXAA softened the matte's edge


def test_opaque_backgrounds_stay_opaque(tmp_path, mre):
    """A background of three values (the patches' usual sky) is opaque: alpha 1 everywhere, and
    the PNG has no alpha channel."""
    (tmp_path / "p.yaml").write_text(COVERAGE.replace("BACKGROUND", "[0.4, 0.5, 0.7]")
                                     .replace("FOG_[0.4, 0.5, 0.7]", "false"))
    res = mre("render", "p.yaml", "--output", "color", "--output", "image", "-o", "x.exr")
    assert res.returncode == 0, res.stderr
    passes = channels(tmp_path / "x.exr")
    assert np.all(passes["ViewLayer.Color.A"][0] == 1.0)
    res = mre("render", "p.yaml", "-o", "x.png")
    with image_input(tmp_path / "x.png") as image:
        assert res.returncode == 0 and image.spec().nchannels == 3


def test_positions_go_to_exr_only(tmp_path, mre):
    """Positions are unbounded: named for a PNG (or a video) they are refused with a hint and
    nothing is written; ``--output all`` into PNGs leaves them out with a note; an EXR takes them."""
    (tmp_path / "p.yaml").write_text(COVERAGE.replace("BACKGROUND", "[0, 0, 0, 0]").replace("FOG_[0, 0, 0, 0]", "false"))
    res = mre("render", "p.yaml", "--output", "position", "-o", "p.png")
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "'position' (front.position) holds unbounded data" in res.stderr and "EXR" in res.stderr
    assert not list(tmp_path.glob("p*.png"))
    res = mre("render", "p.yaml", "--output", "all", "-o", "a.png")
    assert res.returncode == 0, res.stderr
    assert "left out position" in res.stderr
    assert sorted(p.name for p in tmp_path.glob("a*.png")) == ["a_color.png", "a_fog.png", "a_image.png"]
    res = mre("render", "p.yaml", "--output", "position", "-o", "p.exr")
    assert res.returncode == 0 and (tmp_path / "p.exr").exists(), res.stderr
