"""Luminance against a float64 NumPy log-average; Adaptation against the closed-form exponential."""
from __future__ import annotations

import importlib
import math
import textwrap

import numpy as np
import pytest

from mre_graph.errors import MreError
from mre_graph.imageio import write_exr
from mre_graph.resources import resource_dir
from mre_graph.session import Session, open_patch

from helpers import rng

lum = importlib.import_module("mre_graph.nodes.luminance")
LUMA = np.array([0.2126, 0.7152, 0.0722])


def log_average(img: np.ndarray, epsilon: float = 1e-4) -> tuple[float, int, float, float]:
    """float64: (log-average, finite pixel count, min L, max L) over pixels with finite luminance."""
    with np.errstate(invalid="ignore"):  # inf - inf: a NaN luminance, skipped
        L = img[..., :3].astype(np.float64) @ LUMA
    L = L[np.isfinite(L)]
    if L.size == 0:
        return epsilon, 0, 0.0, 0.0
    L = np.maximum(L, 0.0)
    return float(np.exp(np.mean(np.log(L + epsilon)))), L.size, float(L.min()), float(L.max())


def measure(tmp_path, img, pass_mode="auto", fmt="rgba32f", **pins) -> dict[str, np.ndarray]:
    write_exr(tmp_path / "in.exr", np.asarray(img, np.float32), half=False)
    values = "".join(f", {k}: {v}" for k, v in pins.items())
    with Session.from_text(textwrap.dedent(f"""
        mre: 1
        nodes:
          img: {{type: LoadImage, path: in.exr, format: {fmt}}}
          lum: {{type: Luminance{values}}}
        links: [img.output -> lum.input]
        outputs: {{average: lum.output, stats: lum.stats}}
        """), base_dir=tmp_path, pass_mode=pass_mode) as s:
        return s.render()


def random_hdr(size, seed):
    w, h = size
    img = rng(seed).lognormal(-1.0, 2.5, (h, w, 4))
    img[..., 3] = 1.0
    return img


SIZES = [(1, 1), (1, 17), (17, 1), (8, 8), (9, 9), (63, 65), (127, 3), (331, 257)]


@pytest.mark.parametrize("mode", ["fragment", "compute"])
@pytest.mark.parametrize("size", SIZES)
def test_log_average_matches_float64(tmp_path, gpu, mode, size):
    img = random_hdr(size, size[0] * 1000 + size[1])
    out = measure(tmp_path, img, mode)
    ref, count, lo, hi = log_average(img.astype(np.float32))
    assert out["average"].shape == (1, 1, 4)
    np.testing.assert_allclose(out["average"][0, 0, :3], ref, rtol=1e-3)
    assert out["average"][0, 0, 3] == 1.0
    mean_log, n, got_lo, got_hi = out["stats"][0, 0]
    assert n == count
    np.testing.assert_allclose([got_lo, got_hi], [lo, hi], rtol=1e-6)
    assert abs(mean_log - math.log(ref)) < 1e-4


def test_odd_blocks_weigh_by_pixel_count(tmp_path, gpu):
    """9x9: one full 8x8 block and three thin partial ones; a plain mean of block means would be far off."""
    img = np.full((9, 9, 4), 1.0)
    img[:, 8, :3] = 1000.0  # the partial column and row: 17 of the 81 pixels
    img[8, :, :3] = 1000.0
    ref = log_average(img)[0]
    np.testing.assert_allclose(measure(tmp_path, img)["average"][0, 0, 0], ref, rtol=1e-5)


@pytest.mark.parametrize("fmt", ["rgba16f", "rgba32f"])
def test_nan_and_inf_pixels_are_skipped(tmp_path, gpu, fmt):
    img = random_hdr((37, 29), 4)
    img[3, 5, 0] = np.nan
    img[20, 11, 1] = np.inf
    img[28, 36, 2] = -np.inf
    img[0, 0, :3] = [np.inf, -np.inf, 0.0]  # NaN luminance
    out = measure(tmp_path, img, fmt=fmt)
    stored = img.astype(np.float16 if fmt == "rgba16f" else np.float32)
    ref, count, _, _ = log_average(stored)
    assert count == 37 * 29 - 4 and out["stats"][0, 0, 1] == count
    np.testing.assert_allclose(out["average"][0, 0, :3], ref, rtol=1e-3)


@pytest.mark.parametrize("value, epsilon", [(0.0, 1e-4), (0.0, 1e-12), (1e-8, 1e-4), (6e4, 1e-4), (3e38, 1e-4)])
def test_black_tiny_and_huge_frames(tmp_path, gpu, value, epsilon):
    img = np.full((13, 21, 4), value)
    img[..., 3] = 1.0
    out = measure(tmp_path, img, epsilon=epsilon)
    ref, count, _, _ = log_average(img.astype(np.float32), epsilon)
    assert np.all(np.isfinite(out["average"])) and np.all(np.isfinite(out["stats"]))
    if count:
        np.testing.assert_allclose(out["average"][0, 0, 0], ref, rtol=1e-3)
    else:  # 3e38 overflows the luminance sum: no finite pixel, averages as black
        assert out["average"][0, 0, 0] == np.float32(epsilon) and out["stats"][0, 0, 1] == 0


def test_no_finite_pixel_averages_as_black(tmp_path, gpu):
    img = np.full((5, 70, 4), np.nan)
    out = measure(tmp_path, img)
    np.testing.assert_allclose(out["average"][0, 0, :3], 1e-4, rtol=1e-6)
    np.testing.assert_array_equal(out["stats"][0, 0, 1:], [0.0, 0.0, 0.0])


def _blocks(img, epsilon=1e-4):
    """8x8-block (mean log, count, min, max) in float64 (where a block sits does not matter)."""
    h, w = img.shape[:2]
    L = np.maximum(img[..., :3].astype(np.float64) @ LUMA, 0.0)
    rows = []
    for y in range(0, h, 8):
        for x in range(0, w, 8):
            b = L[y:y + 8, x:x + 8]
            rows.append((np.mean(np.log(b + epsilon)), b.size, b.min(), b.max()))
    return np.array(rows)


def test_percentile_mode(tmp_path, gpu):
    h, w = 48, 64  # whole blocks: the grid is the same read from the top or the bottom
    img = random_hdr((w, h), 5)
    got = measure(tmp_path, img, mode="percentile", low=0.2, high=0.9)
    ref = math.exp(lum.percentile_mean(_blocks(img.astype(np.float32)), 0.2, 0.9, 1e-4))
    np.testing.assert_allclose(got["average"][0, 0, :3], ref, rtol=1e-4)
    everything = measure(tmp_path, img, mode="percentile", low=0.0, high=1.0)
    np.testing.assert_allclose(everything["average"][0, 0, 0], log_average(img.astype(np.float32))[0], rtol=1e-4)
    np.testing.assert_allclose(everything["stats"], measure(tmp_path, img)["stats"], rtol=1e-5)


def test_percentile_mean_by_hand():
    blocks = np.array([[0.0, 1, 0, 0], [1.0, 1, 0, 0], [2.0, 1, 0, 0], [3.0, 1, 0, 0]])  # four equal blocks
    assert lum.percentile_mean(blocks, 0.0, 1.0, 1e-4) == pytest.approx(1.5)
    assert lum.percentile_mean(blocks, 0.25, 0.75, 1e-4) == pytest.approx(1.5)
    assert lum.percentile_mean(blocks, 0.5, 1.0, 1e-4) == pytest.approx(2.5)
    assert lum.percentile_mean(blocks, 0.125, 0.5, 1e-4) == pytest.approx((0.5 * 0 + 1.0) / 1.5)
    assert lum.percentile_mean(blocks, 0.6, 0.6, 1e-4) == 2.0
    assert lum.percentile_mean(np.zeros((3, 4)), 0.1, 0.9, 1e-4) == pytest.approx(math.log(1e-4))


def test_reduction_sizes():
    assert lum.reduction_sizes((1920, 1080)) == [(240, 135), (30, 17), (4, 3), (1, 1)]
    assert lum.reduction_sizes((1, 1)) == [(1, 1)]
    assert lum.reduction_sizes((9, 1)) == [(2, 1), (1, 1)]


# -- Adaptation ---------------------------------------------------------------------------------

def adaptation_patch(source: str, fps: float = 30, extra: str = "", gpu_path: bool = False) -> str:
    """A patch whose `lum` output is the adapted luminance of `source`'s image, through the
    value path (Pipet -> Split) or the GPU path (1x1 textures)."""
    if gpu_path:
        chain = "  - average.output -> adapt.target\n"
        nodes = ""
    else:
        chain = ("  - average.output -> pipet.input\n  - pipet.color -> split.input\n"
                 "  - split.x -> adapt.target\n")
        nodes = "  pipet: {type: Pipet}\n  split: {type: Split}\n"
    return (f"mre: 1\nsettings: {{size: [24, 16], fps: {fps}}}\nnodes:\n  img: {source}\n"
            f"  average: {{type: Luminance}}\n{nodes}  adapt: {{type: Adaptation{extra}}}\n"
            f"  last: {{type: FrameDelay, initial: -1}}\n"
            f"links:\n  - img.output -> average.input\n{chain}"
            f"  - adapt.output -> last.input\n  - last.output -> adapt.previous\n"
            f"outputs: {{lum: adapt.output}}\n")


def _value(v) -> float:
    return float(v[0, 0, 0]) if isinstance(v, np.ndarray) else float(v)


def run_frames(s, frames, changes=None) -> list[float]:
    out = []
    for f in range(frames):
        for pin, value in (changes or {}).get(f, {}).items():
            s.set(pin, value)
        out.append(_value(s.render("lum", frame=f)))
    return out


GREY = "{type: Pattern, kind: solid, color_a: [%s, %s, %s]}"


@pytest.mark.parametrize("gpu_path", [False, True])
def test_adaptation_follows_the_closed_form_and_converges(open_text, gpu_path):
    s = open_text(adaptation_patch(GREY % (2, 2, 2), 30, ", speed_up: 2, speed_down: 0.5", gpu_path))
    values = run_frames(s, 91, {10: {"img.color_a": [0.25, 0.25, 0.25]}, 60: {"img.color_a": [8.0, 8.0, 8.0]}})
    a, b, c = 2.0 + 1e-4, 0.25 + 1e-4, 8.0 + 1e-4
    assert values[:10] == pytest.approx([a] * 10, rel=1e-6)  # the first frame takes the target: no ramp from 0
    for f in range(10, 60):  # darkening at speed_down from frame 10
        t = (f - 9) / 30
        assert values[f] == pytest.approx(b + (a - b) * math.exp(-0.5 * t), rel=1e-5)
    start = values[59]
    for f in range(60, 91):  # brightening at speed_up
        assert values[f] == pytest.approx(c + (start - c) * math.exp(-2.0 * (f - 59) / 30), rel=1e-5)
    s.set("img.color_a", [1.0, 1.0, 1.0])
    s.set("adapt.speed_down", 20.0)
    long = run_frames(s, 200)[-1]  # 20 / s for 6.7 s: converged to float precision
    assert long == pytest.approx(1.0 + 1e-4, rel=1e-6)


@pytest.mark.parametrize("gpu_path", [False, True])
def test_frame_rate_independent(open_text, gpu_path):
    """The same two seconds at 24, 30 and 120 fps, the target dropping from 4 to 0.125 at t = 0.5 s.
    A frame takes its target as lit over the frame before it, so at every fps
    L(t) = T + (L0 - T) exp(-speed (t - t0 + dt)); curves at two rates differ by at most
    |L0 - T| speed |dt_a - dt_b| exp(-speed (t - t0)): the one-frame offset, nothing that grows."""
    speed, start, end = 1.0, 4.0 + 1e-4, 0.125 + 1e-4
    curves = {}
    for fps in (24, 30, 120):
        s = open_text(adaptation_patch(GREY % (4, 4, 4), fps, f", speed_up: 3, speed_down: {speed}", gpu_path))
        values = run_frames(s, 2 * fps + 1, {fps // 2: {"img.color_a": [0.125, 0.125, 0.125]}})
        for f in range(fps // 2, 2 * fps + 1):
            exact = end + (start - end) * math.exp(-speed * (f - fps // 2 + 1) / fps)
            assert values[f] == pytest.approx(exact, rel=1e-5), (fps, f)
        curves[fps] = {round(f / fps, 6): v for f, v in enumerate(values)}
    for t in (0.5, 1.0, 1.5, 2.0):
        for fps in (24, 30):
            bound = (start - end) * speed * (1 / fps - 1 / 120) * math.exp(-speed * (t - 0.5))
            assert abs(curves[fps][t] - curves[120][t]) <= bound * 1.001 + 1e-6, (fps, t)


@pytest.mark.parametrize("gpu_path", [False, True])
def test_black_frame_zero_luminance_and_clamps(open_text, gpu_path):
    s = open_text(adaptation_patch(GREY % (0, 0, 0), 30, ", minimum: 0.01, maximum: 5", gpu_path))
    values = run_frames(s, 3)
    assert values == [0.01, 0.01, 0.01] or values == pytest.approx([0.01] * 3, rel=1e-6)
    s.set("img.color_a", [100.0, 100.0, 100.0])
    more = run_frames(s, 200)
    assert all(np.isfinite(more)) and max(more) == pytest.approx(5.0, rel=1e-6) and min(more) >= 0.01
    s.set("adapt.minimum", 0.0)
    s.set("adapt.speed_down", 50.0)
    s.set("img.color_a", [0.0, 0.0, 0.0])
    zero = run_frames(s, 60)
    assert all(math.isfinite(v) and v >= 0 for v in zero)
    assert zero[-1] == pytest.approx(1e-4, rel=1e-3)  # the log-average of black is epsilon


@pytest.mark.parametrize("gpu_path", [False, True])
def test_dt_zero_holds_the_value(open_text, gpu_path):
    s = open_text(adaptation_patch(GREY % (2, 2, 2), 30, ", dt: 0", gpu_path))
    first = run_frames(s, 1)[0]
    s.set("img.color_a", [0.1, 0.1, 0.1])
    assert run_frames(s, 10) == pytest.approx([first] * 10, rel=1e-7)


def test_value_and_gpu_paths_agree(open_text):
    changes = {0: {}, 5: {"img.color_a": [0.02, 0.02, 0.02]}, 40: {"img.color_a": [30.0, 30.0, 30.0]}}
    curves = []
    for gpu_path in (False, True):
        s = open_text(adaptation_patch(GREY % (2, 2, 2), 30, ", speed_up: 4, speed_down: 0.7", gpu_path))
        curves.append(run_frames(s, 70, changes))
    np.testing.assert_allclose(curves[0], curves[1], rtol=1e-5)


def test_gpu_path_outputs_a_1x1_texture(open_text):
    s = open_text(adaptation_patch(GREY % (2, 2, 2), 30, "", gpu_path=True))
    out = s.render("lum")
    assert out.shape == (1, 1, 4)
    np.testing.assert_allclose(out[0, 0], [2.0001, 2.0001, 2.0001, 1.0], rtol=1e-6)


def test_adapt_step_hard_cases():
    up, down = lum.adaptation_rate(3.0, 1 / 30), lum.adaptation_rate(1.0, 1 / 30)
    assert lum.adapt(2.0, -1.0, up, down, 0.0, 10.0) == 2.0  # first frame
    assert lum.adapt(2.0, math.nan, up, down, 0.0, 10.0) == 2.0
    assert lum.adapt(math.nan, 1.5, up, down, 0.0, 10.0) == 1.5  # a broken target holds the value
    assert lum.adapt(math.inf, -1.0, up, down, 0.25, 10.0) == 0.25
    assert lum.adapt(20.0, 1.0, up, down, 0.0, 10.0) == pytest.approx(1.0 + 9.0 * up)  # target clamped first
    assert lum.adaptation_rate(1000.0, 3600.0) == 1.0 and lum.adaptation_rate(5.0, 0.0) == 0.0
    assert lum.adaptation_rate(1e-3, 1e-9) == pytest.approx(1e-12, rel=1e-9)  # no cancellation


def test_nan_target_texture_holds_the_value(sessions, tmp_path, gpu):
    target = np.full((1, 1, 4), np.nan, np.float32)
    write_exr(tmp_path / "nan.exr", target, half=False)
    s = sessions.text(textwrap.dedent("""
        mre: 1
        nodes:
          nan: {type: LoadImage, path: nan.exr, format: rgba32f}
          adapt: {type: Adaptation, minimum: 0.5}
        links: [nan.output -> adapt.target]
        outputs: {lum: adapt.output}
        """), base_dir=tmp_path)
    np.testing.assert_array_equal(s.render("lum")[0, 0], [0.5, 0.5, 0.5, 1.0])  # first frame: the minimum
    s.set("adapt.previous", 3.0)
    np.testing.assert_array_equal(s.render("lum")[0, 0], [3.0, 3.0, 3.0, 1.0])


def test_adaptation_errors(open_text):
    s = open_text(adaptation_patch(GREY % (1, 1, 1), 30, ", minimum: 2, maximum: 1"))
    with pytest.raises(MreError, match="minimum"):
        s.render("lum")


def test_split(open_text):
    s = open_text("""
        mre: 1
        nodes:
          split: {type: Split, input: [1.5, -2, 3.25, 0]}
        outputs: {x: split.x, y: split.y, z: split.z, w: split.w}
        """)
    assert s.render() == {"x": 1.5, "y": -2.0, "z": 3.25, "w": 0.0}


@pytest.mark.parametrize("patch", ["luminance_pipet.yaml", "luminance_gpu.yaml"])
def test_example_patches_adapt_to_the_scene(patch):
    with open_patch(resource_dir("patches") / patch, size=(64, 36)) as s:
        first = s.render(["luminance", "average"], frame=0)
        assert _value(first["luminance"]) == pytest.approx(_value(first["average"]), rel=1e-6)
        for f in range(1, 70):  # the sun dims at t = 2 s (frame 60); the adapted value lags behind
            out = s.render(["luminance", "average"], frame=f)
        lagging, average = _value(out["luminance"]), _value(out["average"])
        assert average < _value(first["average"]) and average < lagging < _value(first["luminance"])


def test_pipet_and_gpu_example_patches_agree():
    curves = []
    for patch in ("luminance_pipet.yaml", "luminance_gpu.yaml"):
        with open_patch(resource_dir("patches") / patch, size=(64, 36)) as s:
            curves.append([_value(s.render("luminance", frame=f)) for f in range(75)])
    np.testing.assert_allclose(curves[0], curves[1], rtol=1e-5)


@pytest.mark.parametrize("patch", ["Luminance", "Adaptation", "Split"])
def test_help_patches_render(sessions, patch):
    s = sessions.open(resource_dir("patches") / "help" / f"{patch}.yaml", size=(64, 36))
    image = next(iter(s.render().values()))
    assert image.shape[:2] == (36, 64) and np.all(np.isfinite(image)) and image[..., :3].max() > 0
