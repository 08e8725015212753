"""Glare against a float64 NumPy run of the same passes; energy bound, NaN/Inf, fireflies, edge cases."""
from __future__ import annotations

import importlib
import textwrap

import numpy as np
import pytest

from mre_graph.imageio import write_exr
from mre_graph.resources import resource_dir
from mre_graph.session import Session

from mre_graph import Sample

from helpers import rng
from glare_reference import bright, reference_glare, run_pass

glare_module = importlib.import_module("mre_graph.nodes.glare")
Glare, plan_glare = glare_module.Glare, glare_module.plan_glare
DEFAULTS = {name: pin.default for name, pin in Glare.pins.inputs.items() if name != "input"}
# Levels are stored as RGBA16F, which this pass chain rounds (towards zero on some drivers:
# 2^-10 relative) after every pass; the bound allows about four such roundings in a row.
LEVEL_TOLERANCE = 4e-3
# GPUs that filter with 8-bit bilinear weights (NVIDIA) may add up to 2^-9 of the level's
# largest value per bilinear stage; llvmpipe's weights are exact.
FILTER_TOLERANCE = 2 ** -8


def chain_tolerance(gpu) -> float:
    return LEVEL_TOLERANCE if gpu.software else LEVEL_TOLERANCE + FILTER_TOLERANCE


def _yaml(value) -> str:
    return str(list(value)) if isinstance(value, tuple) else str(value)


def render_glare(tmp_path, image, mode="auto", fmt="rgba32f", **pins) -> dict[str, np.ndarray]:
    write_exr(tmp_path / "in.exr", np.asarray(image, np.float32), half=False)
    values = "".join(f", {k}: {_yaml(v)}" for k, v in pins.items())
    with Session.from_text(textwrap.dedent(f"""
        mre: 1
        nodes:
          img: {{type: LoadImage, path: in.exr, format: {fmt}}}
          glare: {{type: Glare{values}}}
        links: [img.output -> glare.input]
        outputs: {{output: glare.output, glare: glare.glare}}
        """), base_dir=tmp_path, pass_mode=mode) as s:
        out = s.render()
    return {k: v[..., :3].astype(np.float64) for k, v in out.items()}


def reference(image, **pins) -> dict[str, np.ndarray]:
    h, w = image.shape[:2]
    plan = plan_glare((w, h), **dict(DEFAULTS, **pins), glare_output=True)
    return reference_glare(np.asarray(image, np.float32), plan)


def hdr_image(size, seed, sigma=2.0):
    w, h = size
    img = rng(seed).lognormal(-1.0, sigma, (h, w, 4))
    img[..., 3] = 1.0
    return img


CASES = [
    ((37, 23), {}),
    ((64, 48), {"resolution": "half", "streaks": 3, "streak_angle": 10.0}),
    ((1, 1), {}),
    ((1, 9), {"resolution": "half", "levels": 3}),
    ((53, 7), {"levels": 1, "streaks": 0}),
    ((31, 31), {"radius": 1.0, "knee": 0.0, "streak_samples": 3, "streak_length": 1.0, "tint": (1.0, 0.5, 0.25)}),
]


@pytest.mark.parametrize("mode", ["fragment", "compute"])
@pytest.mark.parametrize("size, pins", CASES)
def test_matches_float64_reference(tmp_path, gpu, mode, size, pins):
    img = hdr_image(size, size[0] * 7 + size[1])
    img[0, 0, :3] = (3.0, 1.0, 0.5)  # at least one bright pixel, also at 1x1
    pins = dict({"threshold": 0.2}, **pins, intensity=0.5, streak_intensity=0.5)
    got = render_glare(tmp_path, img, mode, **pins)
    ref = reference(img, **pins)
    scale, tol = ref["glare"].max(), chain_tolerance(gpu)
    assert scale > 0
    assert np.abs(got["glare"] - ref["glare"]).max() <= tol * scale
    assert np.all(np.abs(got["output"] - ref["output"]) <= tol * scale + 1e-6 * np.abs(ref["output"]))


@pytest.mark.parametrize("mode", ["fragment", "compute"])
@pytest.mark.parametrize("size, pins", [CASES[0], CASES[1], CASES[5]])
def test_each_pass_matches_its_reference(gpu, eval_context, mode, size, pins):
    """Pass by pass, from the GPU's own inputs: each RGBA16F level within one storage rounding
    (2^-10 relative, pointwise) of float64. Bilinear weights are exact on llvmpipe; GPUs that
    filter with 8-bit weights (NVIDIA) may add 2^-8 of the level's largest value."""
    w, h = size
    img = hdr_image(size, 11).astype(np.float32)
    plan = plan_glare(size, **dict(DEFAULTS, threshold=0.2, intensity=0.5, streak_intensity=0.5, **pins),
                      glare_output=True)
    filtering = 1e-6 if gpu.software else FILTER_TOLERANCE
    ctx = eval_context(mode)
    textures = {"input": ctx.upload(img, "rgba32f")}
    for p in plan:
        for name in p.targets:
            textures[name] = ctx.texture(p.size, "rgba32f" if name in ("output", "glare") else "rgba16f")
        ctx.run_pass(p.shader, [textures[n] for n in p.targets],
                     {k: Sample(textures[v]) for k, v in p.inputs.items()}, p.uniforms, p.defines)
        seen = {v: textures[v].read()[::-1, :, :3].astype(np.float64) for v in p.inputs.values()}
        for name, ref in run_pass(p, seen).items():
            got = textures[name].read()[::-1, :, :3]
            rounding = 2 ** -10 if textures[name].format.name == "rgba16f" else 2 ** -22
            bound = rounding * np.abs(ref) + filtering * np.abs(ref).max() + 1e-30
            assert np.all(np.abs(got - ref) <= bound), (p.shader, name, np.abs(got - ref).max())


def test_compute_and_fragment_agree(tmp_path, gpu):
    img = hdr_image((45, 29), 3)
    a = render_glare(tmp_path, img, "fragment", resolution="half", streaks=5)
    b = render_glare(tmp_path, img, "compute", resolution="half", streaks=5)
    np.testing.assert_allclose(a["output"], b["output"], rtol=1e-6, atol=1e-7)


def test_wrong_kernel_is_caught(tmp_path, gpu):
    """The reference is sharp enough to see a one-level mistake: the bloom without its widest level."""
    img = hdr_image((48, 32), 4)
    got = render_glare(tmp_path, img, levels=4, streaks=0, intensity=1.0)
    wrong = reference(img, levels=3, streaks=0, intensity=1.0)
    assert np.abs(got["glare"] - wrong["glare"]).max() > 3 * chain_tolerance(gpu) * wrong["glare"].max()


@pytest.mark.parametrize("fmt", ["rgba16f", "rgba32f"])
def test_nan_and_inf_pixels_do_not_spread(tmp_path, gpu, fmt):
    img = hdr_image((40, 30), 5)
    bad = [(3, 4, 0, np.nan), (20, 17, 1, np.inf), (29, 39, 2, -np.inf), (10, 30, 0, np.nan)]
    for y, x, c, v in bad:
        img[y, x, c] = v
    got = render_glare(tmp_path, img, fmt=fmt, resolution="half", intensity=0.5, streak_intensity=0.5)
    assert np.all(np.isfinite(got["glare"]))
    assert np.all(np.isfinite(got["output"]))  # the NaN policy: a non-finite component reads as 0
    finite_in = np.isfinite(img[..., :3]).all(axis=2)
    clean = np.where(finite_in[..., None], img, 0.0)  # the bad pixels count as black
    ref = reference(clean, resolution="half", intensity=0.5, streak_intensity=0.5)
    assert np.abs(got["glare"] - ref["glare"]).max() <= chain_tolerance(gpu) * ref["glare"].max()
    plain = np.where(np.isfinite(img[..., :3]), img[..., :3], 0.0)  # component by component
    np.testing.assert_allclose(got["output"][..., :3], plain + got["glare"][..., :3], rtol=2e-3, atol=1e-3)


def test_flat_image_gets_exactly_its_bright_part(tmp_path, gpu):
    """Every kernel is normalised, at the edges too: a flat image gets a flat glare."""
    img = np.full((27, 41, 4), 5.0)
    got = render_glare(tmp_path, img, resolution="half", intensity=0.3, streak_intensity=0.2, tint=(1.0, 0.5, 2.0))
    expected = 0.5 * np.array([1.0, 0.5, 2.0]) * bright(np.full(3, 5.0), 1.0, 0.5, 1000.0)
    np.testing.assert_allclose(got["glare"], np.broadcast_to(expected, got["glare"].shape), rtol=2e-3)


def _bright_part(img, **pins):
    p = dict(DEFAULTS, **pins)
    return bright(img[..., :3].astype(np.float64), p["threshold"], p["knee"] * p["threshold"], p["clamp"])


@pytest.mark.parametrize("pins", [{}, {"resolution": "half", "streaks": 6, "radius": 0.9, "levels": 8}])
def test_energy_bound(tmp_path, gpu, pins):
    """Per pixel: glare <= (intensity + streak_intensity) * tint * max(bright part) <= ... * clamp.
    In total: the glare's mean is (intensity + streak_intensity) * tint * the bright part's mean,
    up to light carried past the image's edges (none here: the light sits in the middle)."""
    img = np.zeros((128, 128, 4))
    img[40:88, 40:88] = hdr_image((48, 48), 6, sigma=2.5)
    img[64, 64, :3] = 6e4  # a firefly
    pins = dict(pins, intensity=0.4, streak_intensity=0.3, tint=(1.0, 0.8, 0.5), streak_length=0.15)
    got = render_glare(tmp_path, img, **pins)
    tint = np.array([1.0, 0.8, 0.5])
    b = _bright_part(img, **pins)
    gain = 0.7 * tint
    assert np.all(got["glare"] <= gain * b.max(axis=(0, 1)) * (1 + 2 ** -9))
    assert b.max() <= DEFAULTS["clamp"]
    np.testing.assert_allclose(got["glare"].mean(axis=(0, 1)), gain * b.mean(axis=(0, 1)), rtol=0.02)


def test_firefly_keeps_bloom_bounded(tmp_path, gpu):
    """A 6e4 pixel blooms exactly like one at the clamp: its light is bounded, finite and where expected."""
    img = np.zeros((64, 96, 4))
    img[30, 50, :3] = 6e4
    firefly = render_glare(tmp_path, img, intensity=0.05, streak_intensity=0.05)
    img[30, 50, :3] = DEFAULTS["clamp"]
    at_clamp = render_glare(tmp_path, img, intensity=0.05, streak_intensity=0.05)
    np.testing.assert_allclose(firefly["glare"], at_clamp["glare"], rtol=1e-6, atol=1e-9)
    above = DEFAULTS["clamp"] - DEFAULTS["threshold"]
    assert np.all(np.isfinite(firefly["glare"]))
    assert firefly["glare"].max() <= 0.1 * above
    # the light that stays in the image is at most what the pixel lets through
    assert firefly["glare"].sum(axis=(0, 1)).max() <= 0.1 * above * (1 + 1e-3)
    assert firefly["glare"].sum() > 0.5 * 3 * 0.1 * above


def test_nothing_below_the_knee(tmp_path, gpu):
    img = hdr_image((33, 21), 7) * 0
    img[..., :3] = rng(8).uniform(0.0, 0.5, (21, 33, 3))  # below threshold - knee = 0.5
    img[..., 3] = 1.0
    got = render_glare(tmp_path, img, threshold=1.0, knee=0.5)
    assert np.all(got["glare"] == 0.0)
    np.testing.assert_array_equal(got["output"], img[..., :3].astype(np.float32))


def test_soft_knee_is_continuous_and_below_the_input():
    b = np.linspace(0, 4, 4001)[:, None] * np.ones(3)
    for knee in (0.0, 0.25, 1.0):
        out = bright(b, 1.0, knee, 1000.0)[:, 0]
        assert np.all(out >= 0) and np.all(out <= b[:, 0] + 1e-12)
        assert np.abs(np.diff(out)).max() < 2e-3  # no jump anywhere
        np.testing.assert_allclose(out[b[:, 0] >= 1 + knee], b[b[:, 0] >= 1 + knee, 0] - 1.0)


@pytest.mark.parametrize("angle, where", [(0.0, "right"), (90.0, "up"), (180.0, "left")])
def test_streak_direction(tmp_path, gpu, angle, where):
    img = np.zeros((48, 48, 4))
    img[24, 24, :3] = 50.0
    got = render_glare(tmp_path, img, streaks=1, streak_angle=angle, intensity=0.0, streak_intensity=1.0,
                       streak_length=0.4, resolution="half")["glare"].sum(axis=2)
    y, x = np.nonzero(got > 1e-3 * got.max())
    # image rows are top first: "up" is towards row 0
    dx, dy = {"right": (1, 0), "up": (0, -1), "left": (-1, 0)}[where]
    reach = (x - 24) * dx + (y - 24) * dy
    assert reach.max() >= 12 and reach.min() >= -4  # -4: the blur of the streak source


EDGE_CASES = [
    {"levels": 16, "streak_length": 4.0, "streak_samples": 32},
    {"streak_samples": 2, "streak_attenuation": 1e-6, "streaks": 8},
    {"streak_attenuation": 1.0, "streak_length": 0.0, "radius": 0.0},
    {"clamp": 1e-3, "threshold": 0.0, "knee": 1.0, "radius": 1.0, "intensity": 100.0, "streak_intensity": 100.0},
    {"threshold": 65504.0, "knee": 0.0},
    {"threshold": 0.0, "knee": 0.0, "tint": (0.0, 0.0, 0.0)},
]


@pytest.mark.parametrize("size", [(1, 1), (1, 17), (17, 1), (13, 11)])
@pytest.mark.parametrize("pins", EDGE_CASES)
def test_sizes_and_parameter_edges(tmp_path, gpu, size, pins):
    img = hdr_image(size, 9)
    img[0, 0, :3] = [6e4, 1e-8, 0.0]
    got = render_glare(tmp_path, img, fmt="rgba16f", **pins)
    assert got["output"].shape[:2] == (size[1], size[0])
    assert np.all(np.isfinite(got["output"])) and np.all(np.isfinite(got["glare"]))
    assert np.all(got["glare"] >= 0)


def test_black_frame(tmp_path, gpu):
    got = render_glare(tmp_path, np.zeros((9, 16, 4)), threshold=0.0)
    assert np.all(got["output"] == 0.0) and np.all(got["glare"] == 0.0)


def test_plan_levels_and_streak_level():
    plan = plan_glare((37, 23), **dict(DEFAULTS, resolution="half", levels=16))
    shaders = [p.shader for p in plan]
    sizes = [p.size for p in plan if p.shader in ("glare_bright.glsl", "glare_down.glsl")]
    assert sizes == [(19, 12), (10, 6), (5, 3), (3, 2), (2, 1), (1, 1)]  # no level after the first 1x1
    assert shaders.count("glare_up.glsl") == len(sizes) - 1 and shaders.count("glare_streak.glsl") == 2
    assert shaders[-1] == "glare_composite.glsl"
    no_streaks = plan_glare((37, 23), **dict(DEFAULTS, streaks=0))
    assert "glare_streak.glsl" not in [p.shader for p in no_streaks]
    # 1080p, quarter, 8 x 8 taps over 0.3 * 1080 px: 5 px apart at 1/4, so the 1/8 level is used
    streak = next(p for p in plan_glare((1920, 1080), **DEFAULTS) if p.shader == "glare_streak.glsl")
    assert streak.inputs["src"] == "level1" and streak.uniforms["spacing"] <= 1.0


@pytest.mark.parametrize("patch", ["glare.yaml", "help/Glare.yaml"])
def test_shipped_glare_patches_render(tmp_path, gpu, patch):
    from mre_graph.session import open_patch
    with open_patch(resource_dir("patches") / patch, size=(96, 54)) as s:
        out = s.render()
        first = next(iter(out.values()))
        assert first.shape[:2] == (54, 96) and np.all(np.isfinite(first)) and first[..., :3].max() > 0
