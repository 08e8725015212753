"""ToneMap against a float64 NumPy reference: curves, exposure, colour correction, vignette, hard cases."""
from __future__ import annotations

import colorsys
import importlib
from pathlib import Path

import numpy as np
import pytest

from mre_graph.errors import NodeError
from mre_graph.imageio import write_exr
from mre_graph.session import Session

from helpers import rng

tonemap = importlib.import_module("mre_graph.nodes.tonemap")

MODES = ["fragment", "compute"]
CURVES = list(tonemap.CURVES)
LUMA = np.array(tonemap.LUMA_WEIGHTS)


# -- the float64 reference ---------------------------------------------------------------------------

def hable(x, a=0.15, b=0.50, c=0.10, d=0.20, e=0.02, f=0.30, white=11.2, bias=2.0):
    def part(v):
        return (v * (a * v + c * b) + d * e) / (v * (a * v + b) + d * f) - e / f
    return part(bias * x) / part(white)


def reinhard(x, white=4.0):
    return x * (1 + x / white ** 2) / (1 + x)


ACES_IN = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]])
ACES_OUT = np.array([[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]])


def aces(x):
    v = x @ ACES_IN.T
    fitted = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    return fitted @ ACES_OUT.T


def neutral(x):
    start, desat = 0.76, 0.15
    lowest = x.min(-1, keepdims=True)
    x = x - np.where(lowest < 0.08, lowest - 6.25 * lowest ** 2, 0.04)
    peak = x.max(-1, keepdims=True)
    d = 1 - start
    new_peak = 1 - d * d / (peak + d - start)
    g = 1 - 1 / (desat * (peak - new_peak) + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        compressed = (1 - g) * x * (new_peak / peak) + g * new_peak
    return np.where(peak < start, x, compressed)


def srgb(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def color_correct(c, hue_shift=0.0, saturation=1.0, value=1.0, contrast=1.0, levels_in_black=(0, 0, 0),
                  levels_in_white=(1, 1, 1), levels_gamma=(1, 1, 1), levels_out_black=(0, 0, 0),
                  levels_out_white=(1, 1, 1)):
    flat = c.reshape(-1, 3)
    out = np.empty_like(flat)
    for i, (r, g, b) in enumerate(flat):  # colorsys: an independent HSV
        h, s, v = colorsys.rgb_to_hsv(r, g, b)
        out[i] = colorsys.hsv_to_rgb((h + hue_shift / 360) % 1.0, min(max(s * saturation, 0), 1), v * value)
    c = np.clip(out.reshape(c.shape), 0, 1)
    c = np.clip((c - 0.5) * contrast + 0.5, 0, 1)
    black, white = np.array(levels_in_black), np.array(levels_in_white)
    x = np.clip((c - black) / np.maximum(white - black, 1e-5), 0, 1) ** (1 / np.array(levels_gamma))
    lo, hi = np.array(levels_out_black), np.array(levels_out_white)
    return np.clip(lo + (hi - lo) * x, 0, 1)


def vignette(c, amount, radius=0.6, softness=0.4, roundness=1.0, color=(0, 0, 0)):
    h, w = c.shape[:2]
    stretch = 1 + (w / h - 1) * roundness
    y, x = np.mgrid[0:h, 0:w]
    qx = ((x + 0.5) / w - 0.5) * 2 * stretch
    qy = ((y + 0.5) / h - 0.5) * 2
    d = np.hypot(qx, qy) / np.hypot(stretch, 1)
    t = np.clip((d - radius) / max(softness, 1e-6), 0, 1)
    k = (amount * t * t * (3 - 2 * t))[..., None]
    return c * (1 - k) + srgb(np.array(color[:3])) * k


def reference(img, curve="hable", exposure=1.0, pins=None, vignette_pins=None):
    """ToneMap in float64: display rgb and the input's coverage alpha, clamped (NaN 0)."""
    pins = dict(pins or {})
    hdr = np.nan_to_num(img[..., :3].astype(np.float64), nan=0.0, posinf=np.inf, neginf=0.0)
    x = np.clip(hdr * exposure, 0, 1e9)
    if curve == "hable":
        keys = {"hable_a": "a", "hable_b": "b", "hable_c": "c", "hable_d": "d", "hable_e": "e", "hable_f": "f",
                "hable_white": "white", "hable_exposure_bias": "bias"}
        y = hable(x, **{v: pins.pop(k) for k, v in keys.items() if k in pins})
    elif curve == "reinhard":
        y = reinhard(x, pins.pop("reinhard_white", 4.0))
    elif curve == "aces":
        y = aces(x)
    elif curve == "neutral":
        y = neutral(x)
    else:
        y = x
    c = srgb(np.clip(y, 0, 1))
    if pins:
        c = color_correct(c, **pins)
    if vignette_pins:
        c = vignette(c, **vignette_pins)
    alpha = np.clip(np.nan_to_num(img[..., 3].astype(np.float64), nan=0.0), 0, 1)
    return np.concatenate([c, alpha[..., None]], axis=-1)


# -- running the node --------------------------------------------------------------------------------

def _value(v):
    return "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, (tuple, list)) else repr(v)


def run_tonemap(tmp_path, img, mode="auto", extra_nodes="", extra_links="", **pins):
    write_exr(tmp_path / "in.exr", img.astype(np.float32), half=False)
    pin_text = ", ".join(f"{k}: {_value(v) if not isinstance(v, str) else v}" for k, v in pins.items())
    with Session.from_text(f"""
mre: 1
nodes:
  img: {{type: LoadImage, path: in.exr, format: rgba32f}}
  tone: {{type: ToneMap{', ' + pin_text if pin_text else ''}}}
{extra_nodes}
links: [img.output -> tone.input{extra_links}]
outputs: {{x: tone.output}}
""", base_dir=tmp_path, pass_mode=mode) as s:
        image = s.images("x")["x"][0]
        meta = s.value("tone.output")[0].meta
    return image.pixels.astype(np.float64), image.encoding, meta


def assert_within_one_lsb(got, ref, float_tol=1e-3):
    """8-bit outputs within 1 LSB (the spec), and the float values within two fp16 ulps at 1 (storage,
    which some drivers round towards zero, plus float32 maths)."""
    q_got, q_ref = np.rint(got * 255), np.rint(np.clip(ref, 0, 1) * 255)
    worst = np.abs(q_got - q_ref).max()
    assert worst <= 1, (worst, np.unravel_index(np.abs(q_got - q_ref).argmax(), got.shape))
    np.testing.assert_allclose(got, ref, atol=float_tol, rtol=0)


def hdr_image(seed, shape=(23, 37)):
    """Log-uniform colours from 1e-8 to 6e4 (each channel independently), and exact zeros; alpha
    (coverage) uniform in [0, 1] with exact 0s and 1s, and a few out of range or NaN."""
    r = rng(seed)
    img = np.ones(shape + (4,))
    img[..., :3] = 10.0 ** r.uniform(-8, np.log10(6e4), shape + (3,))
    img[r.random(shape) < 0.05, :3] = 0.0
    img[..., 3] = r.uniform(0, 1, shape)
    special = r.random(shape)
    img[special < 0.1, 3] = 0.0
    img[(special >= 0.1) & (special < 0.2), 3] = 1.0
    img[(special >= 0.2) & (special < 0.22), 3] = 3.0
    img[(special >= 0.22) & (special < 0.24), 3] = -0.5
    img[(special >= 0.24) & (special < 0.25), 3] = np.nan
    return img


# -- curves and exposure ----------------------------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("curve", CURVES)
def test_curves_match_float64_from_1e_8_to_6e4(tmp_path, gpu, curve, mode):
    img = hdr_image(CURVES.index(curve))
    got, encoding, meta = run_tonemap(tmp_path, img, mode, curve=curve, ev=-1.5, luminance=0.05)
    exposure = 0.18 / 0.05 * 2 ** -1.5
    assert encoding == "display" and "alpha" not in meta
    assert_within_one_lsb(got, reference(img, curve, exposure))


@pytest.mark.parametrize("curve", ["hable", "reinhard"])
def test_curve_constants_are_pins(tmp_path, gpu, curve):
    img = hdr_image(11)
    pins = {"hable": {"hable_a": 0.22, "hable_b": 0.3, "hable_c": 0.1, "hable_d": 0.2, "hable_e": 0.01,
                      "hable_f": 0.3, "hable_white": 6.0, "hable_exposure_bias": 1.3},
            "reinhard": {"reinhard_white": 1.7}}[curve]
    got, _, _ = run_tonemap(tmp_path, img, curve=curve, **pins)
    assert_within_one_lsb(got, reference(img, curve, 1.0, dict(pins)))


def test_hable_defaults_are_the_published_constants():
    x = np.array([0.0, 0.18, 1.0, 5.6])  # 5.6 * bias 2 = 11.2 = the white point
    np.testing.assert_allclose(hable(x)[[0, 3]], [0.0, 1.0], atol=1e-12)
    assert tonemap.HABLE_DEFAULTS == {"a": 0.15, "b": 0.50, "c": 0.10, "d": 0.20, "e": 0.02, "f": 0.30}
    assert (tonemap.HABLE_WHITE, tonemap.HABLE_EXPOSURE_BIAS) == (11.2, 2.0)


def test_exposure_maps_the_adapted_luminance_to_key(tmp_path, gpu):
    # a flat image of luminance L, adapted to L: the curve sees key * 2^ev
    img = np.full((3, 5, 4), 7.5)
    for ev in (0.0, 1.0):
        got, _, _ = run_tonemap(tmp_path, img, curve="none", luminance=7.5, key=0.25, ev=ev)
        np.testing.assert_allclose(got[..., :3], srgb(0.25 * 2 ** ev), atol=1e-3)
    got, _, _ = run_tonemap(tmp_path, img * 0.01, curve="none")  # defaults: luminance = key, exposure 1
    np.testing.assert_allclose(got[..., :3], srgb(0.075), atol=1e-3)
    got, _, _ = run_tonemap(tmp_path, img * 0.01, curve="none", luminance=100.0, auto_exposure=False, ev=-1.0)
    np.testing.assert_allclose(got[..., :3], srgb(0.0375), atol=1e-3)


LUMINANCE_TEXTURE = "  lum: {type: Pattern, kind: solid, color_a: [LUM, 0, 0, 1], width: 1, height: 1, format: rgba32f}"


@pytest.mark.parametrize("mode", MODES)
def test_luminance_texture_is_read_in_the_pass_and_wins(tmp_path, gpu, mode):
    img = hdr_image(3)
    common = dict(curve="aces", key=0.2, ev=0.5)
    by_value, _, _ = run_tonemap(tmp_path, img, mode, luminance=0.75, **common)
    by_texture, _, _ = run_tonemap(tmp_path, img, mode, luminance=0.01, **common,
                                   extra_nodes=LUMINANCE_TEXTURE.replace("LUM", "0.75"),
                                   extra_links=", lum.output -> tone.luminance_texture")
    np.testing.assert_allclose(by_texture, by_value, atol=1e-6)
    assert_within_one_lsb(by_texture, reference(img, "aces", 0.2 / 0.75 * 2 ** 0.5))
    ignored, _, _ = run_tonemap(tmp_path, img, mode, auto_exposure=False, **common,
                                extra_nodes=LUMINANCE_TEXTURE.replace("LUM", "0.75"),
                                extra_links=", lum.output -> tone.luminance_texture")
    assert_within_one_lsb(ignored, reference(img, "aces", 2 ** 0.5))


def test_luminance_texture_must_be_1x1(tmp_path, gpu):
    nodes = "  lum: {type: Pattern, kind: solid, width: 2, height: 1}"
    with pytest.raises(NodeError, match="1x1"):
        run_tonemap(tmp_path, np.ones((2, 2, 4)), extra_nodes=nodes,
                    extra_links=", lum.output -> tone.luminance_texture")


# -- colour correction and vignette ----------------------------------------------------------------

GRADES = [
    {"hue_shift": 37.0},
    {"contrast": 2.5},
    {"levels_gamma": (0.5, 1.0, 2.0)},
    {"hue_shift": -150.0, "saturation": 1.7, "value": 0.8},
    {"saturation": 0.0, "contrast": 1.6},
    {"contrast": 0.4, "levels_in_black": (0.1, 0.05, 0.0), "levels_in_white": (0.9, 0.8, 1.0),
     "levels_gamma": (1.8, 0.6, 1.0), "levels_out_black": (0.05, 0.0, 0.1), "levels_out_white": (0.95, 1.0, 0.7)},
    {"hue_shift": 90.0, "saturation": 0.5, "value": 1.3, "contrast": 1.2, "levels_gamma": (2.2, 2.2, 2.2),
     "levels_out_black": (0.2, 0.2, 0.2), "levels_out_white": (0.1, 0.1, 0.1)},  # inverted output range
]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("grade", range(len(GRADES)))
def test_color_correction_matches_float64(tmp_path, gpu, grade, mode):
    pins = GRADES[grade]
    img = np.ones((17, 19, 4))
    img[..., :3] = rng(20 + grade).uniform(0, 3, (17, 19, 3)) ** 2
    got, _, _ = run_tonemap(tmp_path, img, mode, **pins)
    assert_within_one_lsb(got, reference(img, "hable", 1.0, pins))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("size", [(37, 23), (23, 37), (1, 1), (1, 9), (64, 9)])
def test_vignette_matches_float64(tmp_path, gpu, size, mode):
    w, h = size
    img = np.ones((h, w, 4))
    img[..., :3] = rng(w * h).uniform(0.2, 2, (h, w, 3))
    vig = {"amount": 0.8, "radius": 0.2, "softness": 0.7, "roundness": 0.6, "color": (0.2, 0.05, 0.0)}
    got, _, _ = run_tonemap(tmp_path, img, mode, curve="reinhard", saturation=1.3,
                            **{f"vignette_{k}": v for k, v in vig.items()})
    assert_within_one_lsb(got, reference(img, "reinhard", 1.0, {"saturation": 1.3}, vig))


def test_hard_vignette_and_extreme_levels_stay_finite(tmp_path, gpu):
    img = hdr_image(5, (15, 22))
    vig = {"amount": 1.0, "radius": 0.5, "softness": 0.0, "roundness": 0.0, "color": (1, 1, 1)}
    pins = {"levels_in_black": (0.5, 1.0, 0.3), "levels_in_white": (0.5, 0.0, 0.3),  # empty ranges: steps
            "levels_gamma": (0.01, 100.0, 1.0)}
    got, _, _ = run_tonemap(tmp_path, img, **pins, **{f"vignette_{k}": v for k, v in vig.items()})
    assert np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1
    ref = reference(img, "hable", 1.0, pins, vig)
    # away from the step edges (a float32 rounding can flip a step) the pixels agree
    c = reference(img, "hable")[..., :3]
    steady = np.all(np.abs(c - np.array([0.5, 1.0, 0.3])) > 1e-3, axis=-1)
    np.testing.assert_allclose(got[steady], ref[steady], atol=2e-3)


# -- hard numerical cases ---------------------------------------------------------------------------

@pytest.mark.parametrize("curve", CURVES)
def test_nan_and_inf_stay_in_their_pixel_and_saturate(tmp_path, gpu, curve):
    img = hdr_image(7, (9, 11))
    img[2, 3, :3] = np.nan
    img[4, 5, :3] = np.inf
    img[6, 7, :3] = -np.inf
    img[1, 1, 1] = np.nan  # one channel only
    img[0, 0, :3] = 65504.0
    got, _, _ = run_tonemap(tmp_path, img, curve=curve, ev=20.0)
    assert np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1
    np.testing.assert_allclose(got[2, 3, :3], 0.0, atol=1e-6)  # NaN: black
    np.testing.assert_allclose(got[6, 7, :3], 0.0, atol=1e-6)  # -Inf: black
    assert got[4, 5, :3].min() > 0.99  # +Inf: white
    assert_within_one_lsb(got, reference(img, curve, 2.0 ** 20))


@pytest.mark.parametrize("luminance", [0.0, 1e-30, 1e10])
def test_extreme_adapted_luminance_gives_finite_pixels(tmp_path, gpu, luminance):
    img = hdr_image(8, (5, 7))
    img[0, 0, :3] = 0.0
    got, _, _ = run_tonemap(tmp_path, img, luminance=luminance)
    assert np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1
    exposure = 0.18 / min(max(luminance, 1e-10), 1e10)
    assert_within_one_lsb(got, reference(img, "hable", exposure))
    assert np.all(got[0, 0, :3] == 0.0)


def test_nan_luminance_texture_means_no_auto_exposure(tmp_path, gpu):
    write_exr(tmp_path / "lum.exr", np.full((1, 1, 4), np.nan, np.float32), half=False)
    img = hdr_image(9, (6, 6))
    got, _, _ = run_tonemap(tmp_path, img, ev=1.0, extra_nodes="  lum: {type: LoadImage, path: lum.exr}",
                            extra_links=", lum.output -> tone.luminance_texture")
    assert_within_one_lsb(got, reference(img, "hable", 2.0))


@pytest.mark.parametrize("curve", CURVES)
@pytest.mark.parametrize("edge", ["min", "max"])
def test_every_numeric_pin_at_its_range_edge(tmp_path, gpu, curve, edge):
    pins = {}
    for name, decl in tonemap.ToneMap.pins.inputs.items():
        bound = getattr(decl, edge)
        if bound is None or name.startswith("hable_") or decl.type.name not in ("float", "vec3"):
            continue
        pins[name] = (bound,) * 3 if decl.type.name == "vec3" else bound
    got, _, _ = run_tonemap(tmp_path, hdr_image(12, (7, 13)), curve=curve, **pins)
    assert np.all(np.isfinite(got)) and got.min() >= 0 and got.max() <= 1


def test_black_frame_stays_black(tmp_path, gpu):
    for curve in CURVES:
        got, _, _ = run_tonemap(tmp_path, np.zeros((4, 3, 4)), curve=curve, luminance=0.0)
        assert np.abs(got).max() < 1e-6, curve


def test_a_white_point_where_the_curve_is_not_positive_is_refused(tmp_path, gpu):
    with pytest.raises(NodeError, match="hable_white"):
        run_tonemap(tmp_path, np.ones((2, 2, 4)), hable_e=5.0, hable_f=0.01)


def test_changing_exposure_reruns_only_the_tone_map(tmp_path, gpu):
    with Session.from_text("""
mre: 1
settings: {size: [16, 8]}
nodes:
  p: {type: Pattern, kind: gradient, color_b: [4, 4, 4, 1]}
  tone: {type: ToneMap}
  aa: {type: FXAA}
links: [p.output -> tone.input, tone.output -> aa.input]
outputs: {x: aa.output}
""", base_dir=tmp_path) as s:
        first = s.render("x")
        s.set("tone.ev", 1.0)
        second = s.render("x")
        assert set(s.stats.ran) == {"tone", "aa"}
        assert second[..., :3].mean() > first[..., :3].mean()


REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("patch", ["patches/help/ToneMap.yaml", "patches/tonemap.yaml"])
def test_help_and_example_patches_render(gpu, patch):
    with Session.open(REPO / patch) as s:
        first = s.outputs[0]
        image = s.images(first)[first][0]
    assert image.encoding == "display" and np.all(np.isfinite(image.pixels))
    assert image.pixels[..., :3].std() > 0.05  # a picture, not a flat frame
    if "help" in patch:
        assert image.pixels.shape == (180, 320, 4)
