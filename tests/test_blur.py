"""Blur against a float64 NumPy convolution, on random textures of odd sizes and formats."""
from __future__ import annotations

import numpy as np
import pytest

from mre_graph.imageio import write_exr
from mre_graph.session import Session

from helpers import rng

import importlib
blur_module = importlib.import_module("mre_graph.nodes.blur")


def reference(img: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Separable convolution with edge replication, float64."""
    r = len(weights) // 2
    out = img.astype(np.float64)
    for axis in (1, 0):
        pad = [(0, 0)] * 3
        pad[axis] = (r, r)
        padded = np.pad(out, pad, mode="edge")
        acc = np.zeros_like(out)
        for i, w in enumerate(weights):
            acc += w * np.take(padded, np.arange(i, i + out.shape[axis]), axis=axis)
        out = acc
    return out


def run_blur(tmp_path, img, fmt, technique, radius, sigma=0.0, mode="auto"):
    write_exr(tmp_path / "in.exr", img.astype(np.float32), half=False)
    channels = img.shape[2]
    load_fmt = "rgba32f" if fmt.endswith("32f") else "rgba16f"
    with Session.from_text(f"""
mre: 1
nodes:
  img: {{type: LoadImage, path: in.exr, format: {load_fmt}}}
  blur: {{type: Blur, technique: {technique}, radius: {radius}, sigma: {sigma}}}
links: [img.output -> blur.input]
outputs: {{x: blur.output}}
""", base_dir=tmp_path, pass_mode=mode) as s:
        out = s.render("x")
    return out[..., :channels]


@pytest.mark.parametrize("technique, radius, sigma", [
    ("gaussian", 3, 0), ("gaussian", 0, 2.5), ("gaussian", 10, 0), ("gaussian", 0, 1e-6),
    ("box", 1, 0), ("box", 4, 0), ("box", 2.5, 0), ("box", 0, 0),
])
@pytest.mark.parametrize("size", [(17, 9), (1, 1), (40, 3)])
def test_blur_matches_float64_convolution(tmp_path, gpu, technique, radius, sigma, size):
    w, h = size
    img = rng(w * 31 + h).uniform(-1, 3, (h, w, 4))
    weights, taps = blur_module.blur_kernel(technique, radius, sigma)
    assert abs(weights.sum() - 1) < 1e-12 and len(weights) == 2 * taps + 1
    got = run_blur(tmp_path, img, "rgba32f", technique, radius, sigma)
    ref = reference(img.astype(np.float32), weights)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)


def test_half_float_blur_within_fp16_bound(tmp_path, gpu):
    img = rng(5).uniform(0, 10, (21, 13, 4))
    got = run_blur(tmp_path, img, "rgba16f", "gaussian", 4)
    weights, _ = blur_module.blur_kernel("gaussian", 4, 0)
    ref = reference(img.astype(np.float16).astype(np.float64), weights)
    np.testing.assert_allclose(got, ref, rtol=3 * 2 ** -11, atol=1e-3)  # input, middle, output roundings


def test_large_sigma_converges_to_the_mean_and_stays_normalised(tmp_path, gpu):
    img = rng(6).uniform(0, 1, (7, 9, 4))
    got = run_blur(tmp_path, img, "rgba32f", "gaussian", 0, sigma=400.0)
    weights, taps = blur_module.blur_kernel("gaussian", 0, 400.0)
    assert taps == 1200
    np.testing.assert_allclose(got, reference(img.astype(np.float32), weights), rtol=1e-4, atol=1e-5)
    # a flat image stays flat whatever the kernel: the weights sum to one
    flat = np.full((5, 6, 4), 0.37)
    np.testing.assert_allclose(run_blur(tmp_path, flat, "rgba32f", "box", 50.5), 0.37, rtol=1e-5)


@pytest.mark.parametrize("mode", ["fragment", "compute"])
def test_two_channel_moments_texture(tmp_path, gpu, eval_context, mode):
    ctx = eval_context(mode)
    moments = rng(7).uniform(0, 1, (11, 15, 2)).astype(np.float32)
    for fmt in ("rg32f", "rg16f"):
        tex = ctx.upload(moments, fmt)
        out = ctx.texture(tex.size, fmt)
        mid = ctx.texture(tex.size, fmt)
        weights, taps = blur_module.blur_kernel("gaussian", 3, 0)
        kernel = ctx.upload(weights.reshape(1, -1, 1), "r32f")
        ctx.run_pass("blur.glsl", mid, {"src": tex, "weights": kernel}, {"stepdir": (1, 0), "radius": taps})
        ctx.run_pass("blur.glsl", out, {"src": mid, "weights": kernel}, {"stepdir": (0, 1), "radius": taps})
        src = moments.astype(np.float16 if fmt == "rg16f" else np.float32).astype(np.float64)
        ref = reference(src, weights)
        tol = 3 * 2 ** -11 if fmt == "rg16f" else 1e-6
        np.testing.assert_allclose(out.read(), ref, rtol=tol, atol=tol)
        for t in (tex, out, mid, kernel):
            t.release()


def test_blur_keeps_metadata(tmp_path, gpu, eval_context):
    ctx = eval_context("fragment")
    tex = ctx.upload(np.zeros((4, 4, 4), np.float32), "rgba16f")
    tex.meta["shadow"] = "light space"
    out = blur_module.Blur("b").evaluate(ctx, tex, "gaussian", 2.0, 0.0)
    assert out.meta == {"shadow": "light space", "filter_radius": 2.0}  # what shadow lookups bias by
    again = blur_module.Blur("c").evaluate(ctx, out, "box", 3.0, 0.0)
    assert again.meta == {"shadow": "light space", "filter_radius": 5.0}  # footprints add up
