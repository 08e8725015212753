"""Vignette, as installed: found through its entry point, its GLSL shipped as package data, the
pixels equal to a float64 NumPy evaluation of the formula in both pass modes on random images
and awkward sizes, the edge cases (amount 0, range edges, NaN/Inf pixels), and its help patch."""
from __future__ import annotations

import math
from importlib.resources import files

import numpy as np
import pytest

import mre_vignette
from mre_graph.errors import PatchError
from mre_graph.imageio import write_exr
from mre_graph.registry import build_registry
from mre_graph.session import Session

MODES = ["fragment", "compute"]


def reference(image: np.ndarray, amount: float, radius: float, softness: float, roundness: float,
              color) -> np.ndarray:
    """The vignette in float64: r from the pixel centres, GLSL's smoothstep and mix."""
    h, w = image.shape[:2]
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    ox, oy = x + 0.5 - w / 2, y + 0.5 - h / 2  # symmetric about the centre: row order does not matter
    short = min(w, h) / 2
    qx = (1 - roundness) * ox / (w / 2) + roundness * ox / short
    qy = (1 - roundness) * oy / (h / 2) + roundness * oy / short
    t = np.clip((np.hypot(qx, qy) - radius) / softness, 0.0, 1.0)
    weight = amount * t * t * (3 - 2 * t)
    out = image.astype(np.float64).copy()
    out[..., :3] = image[..., :3] * (1 - weight[..., None]) + np.asarray(color[:3], np.float64) * weight[..., None]
    return out


def patch(image_file: str, **pins) -> str:
    values = ", ".join(f"{k}: {v}" for k, v in pins.items())
    return f"""
mre: 1
nodes:
  img: {{type: LoadImage, path: {image_file}, colorspace: linear, format: rgba32f}}
  vig: {{type: Vignette{', ' + values if values else ''}}}
links: [img.output -> vig.input]
outputs: {{image: vig.output}}
"""


def render(open_text, tmp_path, pixels: np.ndarray, mode: str, **pins) -> np.ndarray:
    write_exr(tmp_path / "in.exr", pixels, half=False)
    h, w = pixels.shape[:2]
    s = open_text(patch("in.exr", **pins), size=(w, h), pass_mode=mode)
    return s.render("image")


def test_found_through_its_entry_point_with_its_shader_as_package_data():
    registry = build_registry()
    cls = registry.get("Vignette")
    assert cls is not None and "entry point 'vignette = mre_vignette'" in cls.source
    assert (files("mre_vignette") / "shaders" / "vignette.glsl").is_file()
    assert mre_vignette.help_patch().is_file()
    assert cls.doc().startswith("Darkens (or tints) an image towards its edges")
    for name, decl in cls.pins.inputs.items():
        assert decl.doc, name
        if decl.type.name == "float":
            assert decl.min is not None and decl.max is not None, name


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("size", [(1, 1), (1, 7), (9, 1), (13, 5), (31, 17), (40, 40)])
def test_matches_the_numpy_reference(open_text, tmp_path, mode, size):
    rng = np.random.default_rng(size[0] * 100 + size[1])
    w, h = size
    for trial in range(3):
        pixels = rng.uniform(-0.5, 8.0, (h, w, 4)).astype(np.float32)
        pins = dict(amount=float(rng.uniform(0.05, 1)), radius=float(rng.uniform(0, 1.5)),
                    softness=float(rng.uniform(1e-3, 2)), roundness=float(rng.choice([0.0, 1.0, rng.uniform()])),
                    color=[float(c) for c in rng.uniform(0, 3, 3)])
        got = render(open_text, tmp_path, pixels, mode, **pins)
        want = reference(pixels, **pins)
        np.testing.assert_allclose(got, want, rtol=2e-5, atol=2e-5, err_msg=str(pins))


@pytest.mark.parametrize("mode", MODES)
def test_circle_and_ellipse_against_ground_truth(open_text, tmp_path, mode):
    """On white, 1 - output is the weight: radially symmetric in pixels for roundness 1 (equal
    at equal pixel distance whatever the direction), and for roundness 0 reaching the same value
    at the middle of the long and of the short edge."""
    w, h = 61, 31
    white = np.ones((h, w, 4), np.float32)
    circle = 1 - render(open_text, tmp_path, white, mode, amount=1, radius=0.2, softness=1.5, roundness=1)[..., 0]
    cy, cx = h // 2, w // 2  # the centre pixel (odd sizes)
    assert circle[cy, cx] == 0.0
    for d in (5, 10, 15):
        np.testing.assert_allclose([circle[cy, cx + d], circle[cy, cx - d], circle[cy + d, cx], circle[cy - d, cx]],
                                   circle[cy, cx + d], atol=1e-6)
        t = min(max((d / (h / 2) - 0.2) / 1.5, 0), 1)
        assert math.isclose(circle[cy, cx + d], t * t * (3 - 2 * t), abs_tol=1e-5)
    assert np.all(np.diff(circle[cy, cx:]) >= 0) and np.all(np.diff(circle[cy:, cx]) >= 0)
    ellipse = 1 - render(open_text, tmp_path, white, mode, amount=1, radius=0.2, softness=1.5, roundness=0)[..., 0]
    edge = lambda n: ((n - 0.5) / n - 0.2) / 1.5  # noqa: E731  r at the last pixel centre of a half-axis
    for got, t in ((ellipse[cy, w - 1], edge(w / 2)), (ellipse[h - 1, cx], edge(h / 2))):
        assert math.isclose(got, t * t * (3 - 2 * t), abs_tol=1e-5)


@pytest.mark.parametrize("mode", MODES)
def test_edge_cases(open_text, tmp_path, mode):
    rng = np.random.default_rng(7)
    pixels = rng.uniform(0, 1e4, (11, 19, 4)).astype(np.float32)
    pixels[0, 0] = [6e4, 1e-8, 0, 1]
    same = render(open_text, tmp_path, pixels, mode, amount=0)
    np.testing.assert_array_equal(same, pixels)  # amount 0 hands on the input
    for pins in (dict(amount=1, radius=0, softness=1e-3), dict(amount=1, radius=4, softness=8),
                 dict(amount=1, radius=0, softness=8, roundness=0), dict(amount=1e-6, color=[1e4, 0, 0])):
        got = render(open_text, tmp_path, pixels, mode, **pins)
        assert np.all(np.isfinite(got)), pins
        np.testing.assert_allclose(got, reference(pixels, **{"radius": 0.7, "softness": 0.8, "roundness": 1.0,
                                                             "color": [0, 0, 0], **pins}), rtol=2e-5, atol=1e-3)
    black = render(open_text, tmp_path, np.zeros((5, 3, 4), np.float32), mode, amount=1, radius=0, softness=1e-3)
    assert np.all(black == 0)


@pytest.mark.parametrize("mode", MODES)
def test_non_finite_pixels_stay_in_their_pixel(open_text, tmp_path, mode):
    pixels = np.full((9, 14, 4), 0.5, np.float32)
    bad = [(2, 3), (4, 7), (8, 13)]
    for (y, x), value in zip(bad, (np.nan, np.inf, -np.inf)):
        pixels[y, x, :3] = value
    got = render(open_text, tmp_path, pixels, mode, amount=0.9, radius=0.1, softness=0.5)
    finite = np.all(np.isfinite(got), axis=2)
    assert {(int(y), int(x)) for y, x in zip(*np.nonzero(~finite))} <= set(bad)
    clean = pixels.copy()
    for y, x in bad:
        clean[y, x, :3] = 0.5
    want = reference(clean, amount=0.9, radius=0.1, softness=0.5, roundness=1.0, color=[0, 0, 0])
    np.testing.assert_allclose(got[finite], want[finite], rtol=2e-5, atol=2e-6)


def test_out_of_range_pins_are_refused(open_text, tmp_path):
    write_exr(tmp_path / "in.exr", np.ones((2, 2, 4), np.float32))
    for pins, needle in ((dict(amount=1.5), "amount"), (dict(softness=0), "softness"), (dict(roundness=-1), "roundness")):
        with pytest.raises(PatchError, match=needle):
            open_text(patch("in.exr", **pins))


@pytest.mark.parametrize("mode", MODES)
def test_help_patch_renders(gpu, mode):
    with Session.open(mre_vignette.help_patch(), pass_mode=mode) as s:
        image = s.render("image")
        assert image.shape == (180, 320, 4) and np.all(np.isfinite(image))
        front = s.value("front.color")[0].read()
    corner = image[:12, :12, :3].mean()
    assert corner < 0.5 * front[:12, :12, :3].mean()  # the corners are pulled towards the dark tint
    np.testing.assert_allclose(image[90, 160], front[90, 160], rtol=1e-3)  # the centre is untouched
