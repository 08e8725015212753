"""Sequence throughput: the GPU 8-bit encoder against the CPU reference, asynchronous read-back
against synchronous reads, the pipelined writer against frame-by-frame writing, killed runs,
failures and flat memory (speed itself is measured in benchmarks/bench_throughput.py)."""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image as PILImage

from helpers import mre_command, rng
from mre_graph.errors import MreError
from mre_graph.frames import FramePipeline, encoder_for
from mre_graph.gl.encode import supported
from mre_graph.gl.textures import TexturePool
from mre_graph.imageio import is_readable_image, png_channels, read_exr, to_8bit
from mre_graph.image import Image
from mre_graph.output.writers import FrameWriter

# -- the GPU encoder against the CPU reference ------------------------------------------------------
SPECIAL = [0.0, 1.0, np.nan, np.inf, -np.inf, 65504.0, -3.0, 1e30, 1e-30, 0.0031308, 0.5, 0.999]


def hdr_pixels(h: int, w: int, c: int, seed: int) -> np.ndarray:
    """Log-uniform HDR values from 1e-6 to 1e4 with every special value somewhere."""
    pixels = np.exp(rng(seed).uniform(np.log(1e-6), np.log(1e4), (h, w, c))).astype(np.float32)
    flat = pixels.reshape(-1)
    flat[rng(seed + 1).choice(flat.size, min(flat.size, 3 * len(SPECIAL)), replace=False)] = \
        np.resize(np.array(SPECIAL, np.float32), min(flat.size, 3 * len(SPECIAL)))
    return pixels


def cpu_reference(pixels: np.ndarray, encoding: str, keep_alpha: bool, dither: bool, frame: int) -> np.ndarray:
    """The CPU path: channels as a PNG stores them, then :func:`to_8bit`."""
    c = png_channels(pixels.shape[2], keep_alpha)
    if c == 3 and pixels.shape[2] < 3:
        pixels = np.concatenate([pixels, np.zeros_like(pixels[..., :1])], axis=2)
    pixels = pixels[..., :c]
    if c == 4 and np.all(pixels[..., 3] >= 1.0):
        pixels = pixels[..., :3]
    return to_8bit(pixels, encoding, dither, frame)


def gpu_encoded(gpu, texture, encoding: str, keep_alpha: bool, dither: bool, frame: int) -> np.ndarray:
    encoder = encoder_for(gpu)
    layout = encoder.layout(texture, keep_alpha)
    buffer = gpu.ctx.buffer(reserve=layout.buffer_bytes)
    try:
        encoder.encode(texture, buffer, layout, encoding == "linear", dither, frame)
        return np.array(layout.pixels(buffer.read()))
    finally:
        buffer.release()


@pytest.fixture
def pool(gpu):
    pool = TexturePool(gpu.ctx)
    yield pool
    pool.clear()


@pytest.mark.parametrize("fmt, size", [("rgba16f", (37, 23)), ("rgba32f", (64, 9)), ("r16f", (13, 7)),
                                       ("rg32f", (9, 11)), ("rgba8", (5, 3)), ("r32f", (1, 1))])
def test_gpu_encoding_matches_the_cpu_reference_within_one_step(gpu, pool, fmt, size):
    tex = pool.acquire(size, fmt)
    if not supported(gpu.ctx, tex):
        pytest.skip("no compute shaders on this context")
    c = tex.format.components
    pixels = hdr_pixels(size[1], size[0], c, seed=len(fmt) + size[0])
    if fmt == "rgba8":
        pixels = np.clip(np.nan_to_num(pixels), 0, 1)
    with np.errstate(over="ignore"):  # 1e30 becomes inf in a half texture
        tex.write(pixels)
    stored = tex.read()  # what the texture holds (half and 8-bit rounding)
    differing = total = 0
    for encoding in ("linear", "display", "data"):
        for keep_alpha in (True, False):
            for dither, frame in ((True, 0), (True, 7), (True, 2 ** 31 + 5), (False, 0)):
                got = gpu_encoded(gpu, tex, encoding, keep_alpha, dither, frame)
                want = cpu_reference(stored, encoding, keep_alpha, dither, frame)
                assert got.shape == want.shape, (encoding, keep_alpha)
                diff = np.abs(got.astype(int) - want.astype(int))
                assert diff.max() <= 1, (encoding, keep_alpha, dither, frame)
                if fmt in ("rgba16f", "r16f") and encoding != "linear":
                    # half values times 255 plus noise (multiples of 2^-16) are exact in float32
                    assert diff.max() == 0, (encoding, keep_alpha, dither)
                differing += int(np.count_nonzero(diff))
                total += diff.size
    assert differing <= max(2, total // 1000)  # float32 rounding at a step's edge is rare


def test_special_values_and_alpha_rules(gpu, pool):
    """NaN -> 0, +inf -> 255, -inf and negatives -> 0, huge -> 255; an alpha that is opaque
    everywhere (inf counts) is dropped, one below 1 or NaN is kept, luma alpha always goes."""
    values = np.array([np.nan, np.inf, -np.inf, -2.0, 0.0, 1.0, 65504.0, 0.5], np.float32)
    tex = pool.acquire((8, 1), "rgba32f")
    pixels = np.stack([values, values[::-1], np.full(8, 0.25, np.float32), np.ones(8, np.float32)], axis=1)[None]
    for alpha_value, kept in ((1.0, False), (np.inf, False), (0.999, True), (np.nan, True)):
        pixels[0, 3, 3] = alpha_value
        tex.write(pixels)
        got = gpu_encoded(gpu, tex, "display", True, False, 0)
        assert got.shape[2] == (4 if kept else 3)
        assert got[0, :, 0].tolist() == [0, 255, 0, 0, 0, 255, 255, 128]
        np.testing.assert_array_equal(got, cpu_reference(tex.read(), "display", True, False, 0))
        assert gpu_encoded(gpu, tex, "display", False, False, 0).shape[2] == 3  # luma: dropped


def test_a_sampler_left_on_the_unit_does_not_change_the_encoding(gpu, pool):
    tex = pool.acquire((6, 4), "rgba16f")
    tex.write(np.full((4, 6, 4), 0.5, np.float32))
    gpu.sampler("mipmap").use(location=0)  # as a pass sampling a mip-mapped material leaves it
    got = gpu_encoded(gpu, tex, "display", True, False, 0)
    assert np.all(got == 128)


def test_dither_is_fixed_per_frame_and_differs_between_frames(gpu, pool):
    tex = pool.acquire((64, 32), "rgba16f")
    tex.write(np.full((32, 64, 4), 0.3, np.float32))
    a, b, c = (gpu_encoded(gpu, tex, "linear", True, True, f) for f in (3, 3, 4))
    np.testing.assert_array_equal(a, b)
    assert np.count_nonzero(a != c) > a.size // 4
    level = to_8bit(np.array([[[0.3]]]), "linear", dither=False)[0, 0, 0]
    assert set(np.unique(a[..., :3])) <= {level - 1, level, level + 1}


# -- asynchronous read-back ---------------------------------------------------------------------------
ANIMATED = """
mre: 1
settings: {size: [45, 31], frames: 8}
nodes:
  lfo: {type: LFO, period: 0.4}
  p: {type: Pattern, kind: noise, seed: [0, 1]}
  q: {type: Pattern, kind: uv, format: rgba32f}
  e: {type: Exposure}
  v: {type: Value, value: 3}
links: [lfo.output -> e.stops, p.output -> e.input]
outputs: {image: e.output, uv: q.output, number: v.output}
"""


@pytest.mark.parametrize("depth", [1, 2, 3])
def test_pipelined_read_back_is_identical_to_the_synchronous_read(open_text, depth):
    s = open_text(ANIMATED)
    sync = {f: s.images(None, frame=f) for f in range(6)}
    pipelined = {}
    with FramePipeline(s, s.outputs, read={"image": "native", "uv": "float", "number": "float"},
                       depth=depth) as pipeline:
        for result in pipeline.run(range(6)):
            pipelined[result.frame] = result
    assert list(pipelined) == list(range(6))
    for f, images in sync.items():
        got = pipelined[f].images
        assert got["number"] == [3.0]
        assert len(got["image"]) == 2  # a spread of two slices
        for name in ("image", "uv"):
            for want, have in zip(images[name], got[name]):
                assert have.pixels.dtype == (np.float16 if name == "image" else np.float32)
                np.testing.assert_array_equal(have.pixels.astype(np.float32), want.pixels)
                assert (have.encoding, have.format, have.alpha) == (want.encoding, want.format, want.alpha)


def test_session_frames_yields_what_render_returns(open_text):
    s = open_text(ANIMATED)
    frames = list(s.frames(range(2, 6), "uv"))
    assert [f for f, _ in frames] == [2, 3, 4, 5]
    for f, value in frames:
        np.testing.assert_array_equal(value, s.render("uv", frame=f))
    eight = dict(s.frames([4], ["image"], read="8bit"))[4]["image"]
    assert eight[0].dtype == np.uint8 and eight[0].shape == (31, 45, 3)


def test_eight_bit_reads_without_the_gpu_encoder_are_quantised_on_the_cpu(open_text):
    s = open_text(ANIMATED)
    got = {}
    for gpu_encode in (True, False):
        with FramePipeline(s, ["image"], read="8bit", gpu_encode=gpu_encode, cpu_quantise=True) as pipeline:
            got[gpu_encode] = [r.images["image"] for r in pipeline.run(range(3))]
    for on_gpu, on_cpu in zip(got[True], got[False]):
        for a, b in zip(on_gpu, on_cpu):
            assert a.quantised and b.quantised and a.pixels.shape == b.pixels.shape == (31, 45, 3)
            assert np.abs(a.pixels.astype(int) - b.pixels.astype(int)).max() <= 1


def test_an_encoder_that_does_not_compile_falls_back_to_the_cpu_once(open_text, monkeypatch):
    import weakref

    from mre_graph import frames
    from mre_graph.gl import encode
    monkeypatch.setattr(frames, "_ENCODERS", weakref.WeakKeyDictionary())
    monkeypatch.setattr(encode, "SHADER", "blur.glsl")  # a pass, not a compute shader: it does not link
    s = open_text(ANIMATED)
    with pytest.warns(RuntimeWarning, match="encoded on the CPU") as warned:
        with FramePipeline(s, ["image"], read="8bit") as pipeline:
            results = list(pipeline.run(range(3)))
    assert len(warned) == 1
    images = [image for r in results for image in r.images["image"]]
    assert len(images) == 6 and not any(image.quantised for image in images)  # float, for a writer to encode


def test_frames_that_fail_raise_after_the_frames_before_them(open_text):
    s = open_text("""
        mre: 1
        settings: {size: [8, 8]}
        nodes:
          t: {type: Time}
          m: {type: Math, b: 400, op: multiply}
          cam: {type: Camera}
          scene: {type: Mesh}
          front: {type: FillFront, shader: Constant_MRT}
        links: [t.frame -> m.a, m.output -> cam.near, scene.scene -> front.scene, cam.camera -> front.camera]
        outputs: {image: front.color}
        """)
    seen = []
    with pytest.raises(MreError, match="far"):
        for frame, _ in s.frames(range(6), "image", depth=3):
            seen.append(frame)
    assert seen == [0, 1, 2]


# -- the writer -----------------------------------------------------------------------------------------
def _image(seed: int, size=(24, 16)) -> Image:
    pixels = rng(seed).integers(0, 256, (size[1], size[0], 3), dtype=np.uint8)
    return Image(pixels, "linear", "rgba16f", quantised=True)


def test_writer_commits_in_order_and_bounds_what_is_pending(tmp_path):
    order = []
    with FrameWriter(workers=3, max_pending=4, png_level=1, on_written=lambda f, ms: order.append(f)) as writer:
        for f in range(40):  # big and small frames: workers finish out of order
            writer.submit(f, {tmp_path / f"a_{f:03d}.png": _image(f, (300, 200) if f % 3 == 0 else (8, 8))})
    assert order == list(range(40)) == writer.written
    assert writer.peak_pending <= 4
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"a_{f:03d}.png" for f in range(40)]
    assert threading.active_count() < 10


def test_a_failing_frame_keeps_the_frames_before_it_and_nothing_after(tmp_path):
    writer = FrameWriter(workers=2, png_level=1)
    with pytest.raises(MreError) as info:
        for f in range(30):
            folder = tmp_path / ("missing" if f == 9 else "")
            writer.submit(f, {folder / f"a_{f:03d}.png": _image(f), tmp_path / f"b_{f:03d}.png": _image(f)})
        writer.wait()
    writer.abort()
    assert info.value.diagnostics[0].code == "write-failed" and "missing" in str(info.value)
    assert writer.failed_frame == 9 and writer.written == list(range(9))
    time.sleep(0.2)  # a worker busy with a later frame deletes its temporaries when done
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted([f"a_{f:03d}.png" for f in range(9)] + [f"b_{f:03d}.png" for f in range(9)])


def test_a_report_cut_short_by_a_signal_still_counts_every_committed_frame(tmp_path):
    """Ctrl-C or SIGTERM lands in the submitting thread, possibly inside a report, after it took the
    committed frames and before it reported them: settling after the stop reports them still, so
    the frames named as kept are exactly the files on disk."""
    reported, cut = [], [True]

    def on_written(frame: int, ms: float) -> None:
        if cut[0]:
            cut[0] = False
            raise KeyboardInterrupt  # as a signal handler's exception would, mid-report
        reported.append(frame)

    writer = FrameWriter(workers=2, png_level=1, on_written=on_written)
    with pytest.raises(KeyboardInterrupt):
        for f in range(6):
            writer.submit(f, {tmp_path / f"a_{f:03d}.png": _image(f)})
        writer.wait()
    writer.abort()
    writer.settle()
    on_disk = sorted(int(p.stem.split("_")[1]) for p in tmp_path.glob("a_*.png"))
    assert on_disk and sorted(writer.written) == on_disk and sorted(reported) == on_disk, (writer.written, on_disk)


def test_writing_in_the_loop_reports_failures_at_once(tmp_path):
    writer = FrameWriter(workers=0)
    writer.submit(0, {tmp_path / "a.png": _image(0)})
    with pytest.raises(MreError, match="cannot write"):
        writer.submit(1, {tmp_path / "no" / "b.png": _image(1)})
    assert writer.written == [0] and writer.failed_frame == 1


# -- mre render: pipelined against frame by frame -------------------------------------------------------
SEQUENCE = """
mre: 1
settings: {size: [40, 24], frames: 10}
nodes:
  t: {type: LFO, period: 0.5}
  p: {type: Pattern, kind: noise}
  e: {type: Exposure}
  a: {type: Pattern, kind: uv, format: rgba32f}
links: [t.output -> e.stops, p.output -> e.input]
outputs: {x: e.output, uv: a.output}
"""


@pytest.mark.parametrize("suffix", [".png", ".exr"])
def test_pipelined_sequence_is_byte_identical_to_frame_by_frame(tmp_path, mre, write_patch, suffix):
    write_patch(SEQUENCE)
    for name, extra in (("loop", ["--writers", "0"]), ("pipe", ["--writers", "3"])):
        (tmp_path / name).mkdir()
        r = mre("render", "patch.yaml", "-o", f"{name}/f{suffix}", "--output", "all", "--stats", *extra)
        assert r.returncode == 0, r.stderr
        assert "frames/s" in r.stderr and "read-back" in r.stderr
    loop = sorted((tmp_path / "loop").iterdir())
    assert len(loop) == (20 if suffix == ".png" else 10)  # EXR: both outputs in one file a frame
    for f in loop:
        assert f.read_bytes() == (tmp_path / "pipe" / f.name).read_bytes(), f.name


def test_cpu_and_gpu_encoding_agree_within_one_step(tmp_path, mre, write_patch):
    write_patch(SEQUENCE)
    for encode in ("gpu", "cpu"):
        r = mre("render", "patch.yaml", "-o", f"{encode}.png", "--frames", "2:3", "--encode", encode)
        assert r.returncode == 0, r.stderr
    for f in (2, 3):
        a = np.asarray(PILImage.open(tmp_path / f"gpu_{f:04d}.png"), dtype=int)
        b = np.asarray(PILImage.open(tmp_path / f"cpu_{f:04d}.png"), dtype=int)
        assert a.shape == b.shape == (24, 40, 3) and np.abs(a - b).max() <= 1


def test_stats_lines_carry_the_split_and_the_rate(tmp_path, mre, write_patch):
    import json
    write_patch(SEQUENCE)
    r = mre("render", "patch.yaml", "-o", "s.exr", "--frames", "4", "--stats", "--png-level", "0")
    assert r.returncode == 0, r.stderr
    lines = [json.loads(line) for line in r.stdout.splitlines()]
    assert [line["frame"] for line in lines] == [0, 1, 2, 3]
    assert all(line["render_ms"] > 0 and line["encode_ms"] > 0 and line["readback_ms"] >= 0 for line in lines)
    assert lines[-1]["fps"] > 0
    exr = read_exr(tmp_path / "s_0003.exr")
    assert exr.shape == (24, 40, 4)


@pytest.mark.parametrize("args, needle", [(["--png-level", "12"], "bad PNG level"),
                                          (["--writers", "-1"], "bad writer count")])
def test_bad_writer_options_are_one_line_errors(tmp_path, mre, write_patch, args, needle):
    from helpers import assert_one_line_error
    write_patch(SEQUENCE)
    assert_one_line_error(mre("render", "patch.yaml", *args), needle)


def test_killed_pipelined_sequence_leaves_a_run_of_complete_frames(tmp_path, write_patch):
    write_patch(SEQUENCE.replace("frames: 10", "frames: 600").replace("[40, 24]", "[256, 192]"))
    seed = np.random.default_rng(7)
    for attempt in range(2):
        proc = subprocess.Popen(mre_command() + ["render", "patch.yaml", "-o", "f.png", "--output", "x",
                                                 "--writers", "2", "--resume", "-q"],
                                cwd=tmp_path, stderr=subprocess.PIPE)
        time.sleep(float(seed.uniform(1.0, 2.5)))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        frames = sorted(int(p.stem.split("_")[1]) for p in tmp_path.glob("f_*.png"))
        assert frames == list(range(len(frames))), "frames are committed in order"
        assert all(is_readable_image(tmp_path / f"f_{f:04d}.png") for f in frames)


# -- flat memory ---------------------------------------------------------------------------------------
def _rss() -> int:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_five_hundred_frames_keep_memory_flat(open_text, tmp_path):
    s = open_text(SEQUENCE.replace("[40, 24]", "[64, 48]"))
    footprint = []
    with FramePipeline(s, ["x", "uv"], read={"x": "8bit", "uv": "native"}, depth=3) as pipeline, \
            FrameWriter(workers=2, png_level=1) as writer:
        for result in pipeline.run(range(500)):
            f = result.frame
            writer.submit(f, {tmp_path / f"x_{f % 7}.png": result.images["x"][0],
                              tmp_path / f"uv_{f % 7}.exr": result.images["uv"][0]})
            if f in (100, 450):
                footprint.append((_rss(), pipeline.buffers.created, pipeline.buffers.idle,
                                  s.scheduler.pool.allocated_bytes, threading.active_count()))
    assert writer.written == list(range(500)) and writer.peak_pending <= writer.max_pending
    (rss0, *rest0), (rss1, *rest1) = footprint
    assert rest0 == rest1, footprint  # GPU buffers, textures and threads: the same at 100 and 450
    assert rss1 - rss0 < 24 * 2 ** 20, footprint
