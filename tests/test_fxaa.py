"""FXAA against 4x4 supersampled renders of the same scene, analytic edges, text-like patterns, hard cases."""
from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

from mre_graph.imageio import write_exr
from mre_graph.session import Session

fxaa_module = importlib.import_module("mre_graph.nodes.fxaa")

MODES = ["fragment", "compute"]
SUPERSAMPLE = 4

# Two scenes of flat-coloured objects (Constant_MRT, colours in [0, 1]: display values as they are).
# The demo scene tunes the defaults (benchmarks/bench_fxaa.py); the poles scene is held out.
SCENES = {
    "demo": """
  scene: {type: DemoScene}
  camera: {type: Camera, position: [7, 4.5, 9], target: [0, 0.8, 0], fov: 38}
  front: {type: FillFront, shader: Constant_MRT, background: [0.35, 0.5, 0.8]}""",
    "poles": """
  scene:
    type: Scene
    objects:
      - {primitive: plane, size: [30, 0, 30], color: [0.15, 0.16, 0.2]}
      - {primitive: box, size: [0.12, 3, 0.12], rotate: [0, 20, 8], color: [0.95, 0.9, 0.8],
         translate: [[-2, 1.5, 0], [-1, 1.5, -1], [0, 1.5, -2], [1, 1.5, -1], [2, 1.5, 0]]}
      - {primitive: torus, radius: 1.1, tube: 0.08, segments: 96, translate: [0, 1.2, 1], rotate: [70, 10, 0],
         color: [0.9, 0.3, 0.1]}
      - {primitive: sphere, radius: 0.5, segments: 48, translate: [[-1.5, 0.5, 2], [1.6, 0.5, 1.8]],
         color: [0.2, 0.7, 0.3]}
      - {primitive: box, size: [4, 0.05, 0.05], translate: [0, 2.6, -0.5], rotate: [0, 0, 3], color: [1, 1, 1]}
  camera: {type: Camera, position: [1.2, 2.0, 5.2], target: [0, 1.3, 0], fov: 45}
  front: {type: FillFront, shader: Constant_MRT, background: [0.4, 0.5, 0.7]}""",
}


def scene_patch(scene: str, size: tuple[int, int], fxaa_pins: str = "", tonemap: bool = False) -> str:
    """The scene's colour, optionally through ToneMap (curve none: an sRGB encode), then FXAA."""
    tone = "  tone: {type: ToneMap, curve: none, auto_exposure: false}\n" if tonemap else ""
    links = ["scene.scene -> front.scene", "camera.camera -> front.camera"]
    links += ["front.color -> tone.input", "tone.output -> aa.input"] if tonemap else ["front.color -> aa.input"]
    plain = "tone.output" if tonemap else "front.color"
    return f"""
mre: 1
settings: {{size: [{size[0]}, {size[1]}]}}
nodes:{SCENES[scene]}
{tone}  aa: {{type: FXAA{', ' + fxaa_pins if fxaa_pins else ''}}}
links: [{', '.join(links)}]
outputs: {{aa: aa.output, plain: {plain}}}
"""


def box_downsample(image: np.ndarray, k: int = SUPERSAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """The k x k box average in float64 and the mask of blocks that are not uniform (edge pixels)."""
    h, w = image.shape[0] // k, image.shape[1] // k
    blocks = image[:h * k, :w * k].astype(np.float64).reshape(h, k, w, k, -1)
    spread = (blocks.max(axis=(1, 3)) - blocks.min(axis=(1, 3))).max(axis=-1)
    return blocks.mean(axis=(1, 3)), spread > 1e-6


def dilate(mask: np.ndarray) -> np.ndarray:
    """The mask and its 4-neighbours."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def supersampled(session: Session, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Render the plain image at 4x the size and box-downsample it: (reference rgb, edge mask)."""
    session.size = (size[0] * SUPERSAMPLE, size[1] * SUPERSAMPLE)
    big = session.render("plain")[..., :3]
    session.size = size
    return box_downsample(big)


def edge_errors(image: np.ndarray, reference: np.ndarray, edge: np.ndarray) -> tuple[float, float]:
    """Mean |rgb error| on the edge pixels and on the band of edge pixels and their 4-neighbours."""
    diff = np.abs(image[..., :3].astype(np.float64) - reference).mean(axis=-1)
    return float(diff[edge].mean()), float(diff[dilate(edge)].mean())


def tent_blur(image: np.ndarray) -> np.ndarray:
    """A [1 2 1]/4 x [1 2 1]/4 blur with replicated edges: the naive anti-aliasing to beat."""
    padded = np.pad(image, [(1, 1), (1, 1)] + [(0, 0)] * (image.ndim - 2), mode="edge")
    h, w = image.shape[:2]
    rows = 0.25 * padded[:, :w] + 0.5 * padded[:, 1:w + 1] + 0.25 * padded[:, 2:]
    return 0.25 * rows[:h] + 0.5 * rows[1:h + 1] + 0.25 * rows[2:]


def scene_errors(scene: str, size=(192, 108), mode="auto", fxaa_pins="", tonemap=True) -> dict:
    with Session.from_text(scene_patch(scene, size, fxaa_pins, tonemap), pass_mode=mode) as s:
        reference, edge = supersampled(s, size)
        out = s.render(["aa", "plain"])
    plain = out["plain"][..., :3].astype(np.float64)
    return {"fxaa": edge_errors(out["aa"], reference, edge), "none": edge_errors(plain, reference, edge),
            "tent": edge_errors(tent_blur(plain), reference, edge), "edge_pixels": int(edge.sum()),
            "aa": out["aa"], "plain": plain, "edge": edge}


# -- against the 4x4 supersampled render --------------------------------------------------------------

# FXAA error / no-AA error at the defaults, measured here (192x108, through ToneMap): on edge
# pixels demo 0.53, poles 0.42; on the band of edge pixels and their 4-neighbours 0.68, 0.62.
# Straight edges (test below) measure 0.13-0.45: what is left on the scenes is corners, thin
# objects and low-contrast edges under the threshold, which FXAA leaves alone by design. The
# bounds add ~0.12 for other drivers (bilinear weights are quantised differently). A 3x3 tent
# blur scores 0.36 on edge pixels but 1.3 on the band (it smears the pixels beside every edge):
# the edge-pixel error alone cannot see smearing, so both are bounded.
EDGE_BOUND, BAND_BOUND = 0.7, 0.8


@pytest.fixture(scope="module")
def scene_results(gpu):
    return {(scene, mode): scene_errors(scene, mode=mode) for scene in SCENES for mode in MODES}


def assert_within_bounds(r: dict) -> None:
    assert r["edge_pixels"] > 500
    (fx_edge, fx_band), (no_edge, no_band) = r["fxaa"], r["none"]
    assert fx_edge <= EDGE_BOUND * no_edge, fx_edge / no_edge
    assert fx_band <= BAND_BOUND * no_band, fx_band / no_band
    assert fx_band < r["tent"][1]  # better than blurring


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("scene", list(SCENES))
def test_edge_error_against_4x4_supersampling(scene_results, scene, mode):
    assert_within_bounds(scene_results[scene, mode])


def test_fragment_and_compute_give_the_same_pixels(scene_results):
    for scene in SCENES:
        np.testing.assert_array_equal(scene_results[scene, "fragment"]["aa"], scene_results[scene, "compute"]["aa"])


def test_flat_regions_are_unchanged(scene_results):
    r = scene_results["demo", "fragment"]
    plain, aa = r["plain"], r["aa"][..., :3]
    # pixels whose 3x3 neighbourhood is one colour
    padded = np.pad(plain, [(1, 1), (1, 1), (0, 0)], mode="edge")
    h, w = plain.shape[:2]
    flat = np.ones((h, w), bool)
    for dy in range(3):
        for dx in range(3):
            flat &= np.all(padded[dy:dy + h, dx:dx + w] == plain, axis=-1)
    assert flat.mean() > 0.5
    np.testing.assert_array_equal(aa[flat], plain[flat])
    assert np.all(r["aa"][..., 3] == 1.0)


def test_luma_from_rgb_when_the_input_has_none(gpu):
    """FillFront's colour straight in (no luma in alpha): FXAA computes luma itself."""
    assert_within_bounds(scene_errors("demo", tonemap=False))


# -- straight edges: exact coverage ---------------------------------------------------------------------

def half_plane(w: int, h: int, angle: float, k: int, lo: float = 0.1, hi: float = 0.9) -> np.ndarray:
    """A half-plane edge through (near) the centre at ``angle`` degrees, box-filtered over k x k samples."""
    ys, xs = np.mgrid[0:h * k, 0:w * k]
    x, y = (xs + 0.5) / k - w / 2, (ys + 0.5) / k - h / 2
    a = np.radians(angle)
    inside = -x * np.sin(a) + y * np.cos(a) > 0.37
    return np.where(inside, hi, lo).reshape(h, k, w, k).mean(axis=(1, 3))


def run_fxaa(tmp_path, image: np.ndarray, mode="auto", **pins) -> np.ndarray:
    """FXAA of a grey (HxW) or colour (HxWx3/4) image loaded from an EXR."""
    rgba = np.ones(image.shape[:2] + (4,), np.float32)
    if image.ndim == 2:
        rgba[..., :3] = image[..., None]
    else:
        rgba[..., :image.shape[2]] = image
    write_exr(tmp_path / "in.exr", rgba, half=False)
    pin_text = "".join(f", {k}: {v}" for k, v in pins.items())
    with Session.from_text(f"""
mre: 1
nodes:
  img: {{type: LoadImage, path: in.exr, format: rgba32f}}
  aa: {{type: FXAA{pin_text}}}
links: [img.output -> aa.input]
outputs: {{x: aa.output}}
""", base_dir=tmp_path, pass_mode=mode) as s:
        image = s.images("x")["x"][0]
    assert image.encoding == "display"
    return image.pixels.astype(np.float64)


class StraightEdges:
    """Half-plane edges at many angles, loaded as a spread into one FXAA node: error / no-AA error each.
    A context manager (``with StraightEdges(folder) as edges:``) that closes its session on leaving."""

    ANGLES = (3, 8, 14, 22, 30, 38, 45, 52, 60, 68, 76, 82, 87)

    def __init__(self, folder, angles=ANGLES, size=(72, 48), mode="auto"):
        self.exact, self.aliased = [], []
        for angle in angles:
            self.exact.append(half_plane(*size, angle, 16))
            self.aliased.append(half_plane(*size, angle, 1))
            rgba = np.ones(size[::-1] + (4,), np.float32)
            rgba[..., :3] = self.aliased[-1][..., None]
            write_exr(folder / f"edge_{angle}.exr", rgba, half=False)
        paths = ", ".join(f"edge_{a}.exr" for a in angles)
        self.session = Session.from_text(f"""
mre: 1
nodes:
  img: {{type: LoadImage, path: [{paths}], format: rgba32f}}
  aa: {{type: FXAA}}
links: [img.output -> aa.input]
outputs: {{x: aa.output}}
""", base_dir=folder, pass_mode=mode)

    def ratios(self, **pins) -> list[float]:
        for pin, value in pins.items():
            self.session.set(f"aa.{pin}", value)
        out = []
        for got, exact, aliased in zip(self.session.render("x"), self.exact, self.aliased):
            edge = (exact > 0.1 + 1e-9) & (exact < 0.9 - 1e-9)
            out.append(float(np.abs(got[..., 0] - exact)[edge].mean() / np.abs(aliased - exact)[edge].mean()))
        return out

    def close(self) -> None:  # benchmarks/bench_fxaa.py calls it
        self.session.close()

    def __enter__(self) -> "StraightEdges":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# every orientation is anti-aliased: measured at the defaults 0.14 (near vertical) to 0.57 (38
# degrees); 45 degrees is the sub-pixel blend's work (0.49), without it that edge stays at 1.0.
# The tuning in bench_fxaa.py demands 0.6 here; the test adds 0.1 for other drivers.
STRAIGHT_BOUND = 0.7


@pytest.mark.parametrize("mode", MODES)
def test_straight_edges_at_every_angle_approach_their_exact_coverage(tmp_path, gpu, mode):
    with StraightEdges(tmp_path, mode=mode) as edges:
        ratios = edges.ratios()
        assert max(ratios) <= STRAIGHT_BOUND, dict(zip(edges.ANGLES, ratios))
        off = edges.ratios(subpix=0.0)
        assert off[edges.ANGLES.index(45)] > 0.9  # the edge search alone cannot place a 45-degree edge


def test_longer_searches_find_the_ends_of_shallow_edges(tmp_path, gpu):
    exact = half_plane(96, 40, 2.0, 16)  # steps ~29 pixels long
    aliased = half_plane(96, 40, 2.0, 1)
    edge = (exact > 0.1 + 1e-9) & (exact < 0.9 - 1e-9)
    errors = {p: np.abs(run_fxaa(tmp_path, aliased, preset=p)[..., 0] - exact)[edge].mean()
              for p in fxaa_module.PRESETS}
    assert errors["ultra"] < errors["high"] < errors["medium"] < errors["low"], errors


# -- what must not change ------------------------------------------------------------------------------

def text_page(w: int, h: int, seed: int = 0, ink: float = 0.05, paper: float = 0.95) -> np.ndarray:
    """Lines of random 5x7 glyphs of 1-pixel strokes, pixel-aligned (so already their own ground truth)."""
    r = np.random.default_rng(seed)
    page = np.full((h, w), paper)
    for y0 in range(2, h - 8, 10):
        for x0 in range(2, w - 6, 6):
            glyph = np.zeros((7, 5), bool)
            for _ in range(3):
                if r.random() < 0.5:
                    a, b = sorted(r.integers(0, 5, 2))
                    glyph[r.integers(0, 7), a:b + 1] = True
                else:
                    a, b = sorted(r.integers(0, 7, 2))
                    glyph[a:b + 1, r.integers(0, 5)] = True
            page[y0:y0 + 7, x0:x0 + 5][glyph] = ink
    return page


@pytest.mark.parametrize("subpix", [0.0, 0.5, 0.75, 1.0])
def test_text_like_patterns_are_not_smeared_beyond_a_bound(tmp_path, gpu, subpix):
    page = text_page(96, 64)
    change = np.abs(run_fxaa(tmp_path, page, subpix=subpix)[..., 0] - page)
    contrast = 0.9
    # a pixel moves at most half a pixel across an edge, or by subpix for sub-pixel features
    assert change.max() <= max(0.5, subpix) * contrast + 2e-3  # + bilinear weight quantisation
    # on the whole page: measured 0.19 (subpix 0) to 0.73 (subpix 1) of the tent blur's change
    assert change.mean() <= (0.3 + 0.5 * subpix) * np.abs(tent_blur(page) - page).mean()
    ink = page < 0.5
    kept = 1 - change[ink].mean() / contrast  # measured 0.83, 0.68, 0.53, 0.38
    assert kept >= 0.7 - 0.4 * subpix, kept


def test_smooth_gradients_and_low_contrast_are_untouched(tmp_path, gpu):
    x = np.linspace(0.2, 0.8, 64)
    ramp = np.broadcast_to(x, (24, 64)) + 0.02 * (np.arange(24)[:, None] % 2)  # steps under the threshold
    np.testing.assert_array_equal(run_fxaa(tmp_path, ramp)[..., 0], ramp.astype(np.float32))


def test_luma_is_read_from_alpha_when_the_input_says_so(gpu, eval_context):
    """An image with edges in rgb but a constant alpha: marked as luma, FXAA sees no edges."""
    ctx = eval_context("fragment")
    rgb = half_plane(24, 16, 20, 1)
    pixels = np.zeros((16, 24, 4), np.float32)
    pixels[..., :3] = rgb[..., None]
    pixels[..., 3] = 0.5
    node = fxaa_module.FXAA("aa")
    results = {}
    for marked in (False, True):
        tex = ctx.upload(pixels, "rgba32f", "display")
        if marked:
            tex.meta["alpha"] = "luma"
        out = node.evaluate(ctx, tex, "high", 0.125, 0.0625, 0.5)
        results[marked] = out.read()
        assert out.meta == {} and out.encoding == "display"
        tex.release()
        out.release()
    np.testing.assert_array_equal(results[True][..., :3], pixels[..., :3])
    assert np.abs(results[False][..., :3] - pixels[..., :3]).max() > 0.1  # luma from rgb: edges found


def test_coverage_in_alpha_is_blended_as_the_colour_is(gpu, eval_context):
    """Alpha holding coverage (not luma): flat areas keep it, and along edges it is blended with the
    colour's weights. With alpha = the luma of rgb (linear in rgb), the output's alpha is the luma
    of its rgb wherever FXAA blended; a luma-marked alpha gives an opaque output."""
    ctx = eval_context("fragment")
    rng = np.random.default_rng(5)
    rgb = rng.uniform(0, 1, (20, 28, 3)) * (rng.random((20, 28, 1)) < 0.5)  # hard edges everywhere
    luma = rgb @ np.array([0.2126, 0.7152, 0.0722])
    pixels = np.concatenate([rgb, luma[..., None]], axis=-1).astype(np.float32)
    node = fxaa_module.FXAA("aa")
    tex = ctx.upload(pixels, "rgba32f", "display")
    out = node.evaluate(ctx, tex, "high", 0.063, 0.0312, 0.75)
    got = out.read().astype(np.float64)
    tex.release()
    out.release()
    changed = np.abs(got[..., :3] - pixels[..., :3]).max(axis=-1) > 1e-6
    assert changed.mean() > 0.2  # FXAA blended many pixels
    np.testing.assert_allclose(got[..., 3], got[..., :3] @ np.array([0.2126, 0.7152, 0.0722]), atol=2e-6)
    np.testing.assert_allclose(got[~changed, 3], pixels[~changed, 3], atol=1e-6)
    tex = ctx.upload(pixels, "rgba32f", "display")
    tex.meta["alpha"] = "luma"
    out = node.evaluate(ctx, tex, "high", 0.063, 0.0312, 0.75)
    assert np.all(out.read()[..., 3] == 1.0)
    tex.release()
    out.release()


# -- hard cases ------------------------------------------------------------------------------------------

def test_nan_and_inf_pixels_stay_within_the_search_reach(tmp_path, gpu):
    clean = half_plane(64, 40, 14, 1)
    dirty = np.repeat(clean[..., None], 3, axis=-1).copy()
    bad = [(20, 30, np.nan), (5, 5, np.inf), (33, 50, -np.inf), (19, 12, np.nan)]
    for y, x, v in bad:
        dirty[y, x] = v
    want = run_fxaa(tmp_path, clean)
    got = run_fxaa(tmp_path, dirty)
    assert np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1
    reach = int(np.ceil(fxaa_module.search_reach("high"))) + 1
    near = np.zeros(clean.shape, bool)
    for y, x, _ in bad:
        near[max(0, y - reach):y + reach + 1, max(0, x - reach):x + reach + 1] = True
    np.testing.assert_array_equal(got[~near], want[~near])


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("size", [(1, 1), (1, 17), (17, 1), (7, 3), (2, 2)])
def test_tiny_and_odd_sizes(tmp_path, gpu, size, mode):
    w, h = size
    image = np.random.default_rng(w * 7 + h).random((h, w, 3))
    got = run_fxaa(tmp_path, image, mode)
    assert got.shape == (h, w, 4) and np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1
    assert np.all(got[..., 3] == 1.0)
    if w * h == 1:
        np.testing.assert_allclose(got[0, 0, :3], image[0, 0], atol=1e-6)


@pytest.mark.parametrize("pins", [
    {"edge_threshold": 0.0, "edge_threshold_min": 0.0, "subpix": 1.0, "preset": "ultra"},
    {"edge_threshold": 1.0, "edge_threshold_min": 1.0, "subpix": 0.0, "preset": "low"},
])
def test_thresholds_at_their_range_edges(tmp_path, gpu, pins):
    image = np.random.default_rng(3).uniform(0.1, 0.9, (20, 30, 3))
    got = run_fxaa(tmp_path, image, **pins)
    assert np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1
    if pins["edge_threshold_min"] == 1.0:  # no contrast reaches 1: nothing changes
        np.testing.assert_allclose(got[..., :3], image, atol=1e-6)


REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("patch", ["patches/help/FXAA.yaml", "patches/fxaa.yaml"])
def test_help_and_example_patches_render(gpu, patch):
    with Session.open(REPO / patch) as s:
        out = s.images()
    image, aliased = out["image"][0], out["aliased"][0]
    assert s.outputs[0] == "image" and image.encoding == "display"
    assert np.all(image.pixels[..., 3] == 1.0)
    changed = np.abs(image.pixels[..., :3] - aliased.pixels[..., :3]).max(axis=-1) > 0.01
    assert 0.001 < changed.mean() < 0.2  # the edges, not the whole frame
    if "help" in patch:
        assert image.pixels.shape == (180, 320, 4)
