"""Image files: EXR float/half, PNG 8-bit with sRGB and dither, Radiance HDR, atomic writes."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from mre_graph.imageio import (ImageError, atomic_path, dither_noise, linear_to_srgb, png_channels, read_exr,
                               read_hdr, read_image, srgb_to_linear, to_8bit, write_exr, write_image,
                               write_png, write_png8)

from helpers import rng
from oracles import write_hdr


@pytest.mark.parametrize("channels", [1, 2, 3, 4, 6])
def test_exr_float_round_trip_is_exact(tmp_path, channels):
    data = (rng(channels).standard_normal((7, 5, channels)) * 1e4).astype(np.float32)
    path = tmp_path / "f.exr"
    write_exr(path, data, half=False)
    back = read_exr(path)
    assert back.dtype == np.float32 and back.shape == data.shape
    np.testing.assert_array_equal(back, data)


def test_exr_half_round_trip_within_half_precision(tmp_path):
    data = rng(1).uniform(-100, 100, (9, 11, 4)).astype(np.float32)
    write_exr(tmp_path / "h.exr", data, half=True)
    back = read_exr(tmp_path / "h.exr")
    np.testing.assert_allclose(back, data, rtol=2 ** -11, atol=1e-7)
    np.testing.assert_array_equal(back, data.astype(np.float16).astype(np.float32))


def test_exr_layers(tmp_path):
    color = rng(2).random((4, 6, 4)).astype(np.float32)
    position = rng(3).standard_normal((4, 6, 4)).astype(np.float32)
    write_exr(tmp_path / "l.exr", {"color": color, "position": position}, half=False)
    np.testing.assert_array_equal(read_exr(tmp_path / "l.exr", "color"), color)
    np.testing.assert_array_equal(read_exr(tmp_path / "l.exr", "position"), position)


def test_srgb_transfer_matches_the_standard():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-12)
    assert linear_to_srgb(np.array([0.0031308]))[0] == pytest.approx(0.0031308 * 12.92)
    assert linear_to_srgb(np.array([0.5]))[0] == pytest.approx(1.055 * 0.5 ** (1 / 2.4) - 0.055)


def test_png_is_srgb_encoded_without_dither(tmp_path):
    data = rng(4).random((8, 8, 3)).astype(np.float32)
    write_png(tmp_path / "a.png", data, encoding="linear", dither=False)
    back = np.asarray(Image.open(tmp_path / "a.png"), dtype=np.float64)
    expected = np.rint(linear_to_srgb(data.astype(np.float64)) * 255)
    np.testing.assert_array_equal(back, expected)


def test_png_display_referred_is_written_as_is(tmp_path):
    data = np.linspace(0, 1, 256, dtype=np.float32).reshape(16, 16, 1)
    write_png(tmp_path / "g.png", data, encoding="display", dither=False)
    back = np.asarray(Image.open(tmp_path / "g.png"))
    np.testing.assert_array_equal(back, np.rint(data[..., 0] * 255))


def test_dither_is_within_one_step_and_unbiased():
    flat = np.full((256, 256, 3), 100.4 / 255, np.float64)
    q = to_8bit(flat, "display", dither=True).astype(np.float64)
    assert q.min() >= 99 and q.max() <= 102
    assert abs(q.mean() - 100.4) < 0.02  # the average level survives quantisation
    assert np.all(to_8bit(flat, "display", dither=False) == 100)


@pytest.mark.parametrize("start", [0.0, 252.0])
def test_dither_is_unbiased_up_to_both_ends(start):
    """Ramps across the last steps at black and white: the mean of many dithered pixels is the
    level (the TPDF noise would clip at 0 and 255 and bias the ends by up to a third of a step),
    and no pixel is more than 1.5 steps off."""
    levels = start + np.linspace(0.0, 3.0, 61)
    flat = np.broadcast_to(levels[:, None, None] / 255, (61, 32768, 1)).copy()
    q = to_8bit(flat, "display", dither=True, frame=3).astype(np.float64)[..., 0]
    bias = q.mean(axis=1) - levels
    assert np.abs(bias).max() < 0.02, (levels[np.argmax(np.abs(bias))], bias.max(), bias.min())
    assert np.abs(q - levels[:, None]).max() <= 1.5


def test_png_handles_nan_inf_and_alpha(tmp_path):
    data = np.array([[[np.nan, np.inf, -np.inf, 0.5]]], np.float32)
    write_png(tmp_path / "n.png", data, encoding="display", dither=False)
    img = Image.open(tmp_path / "n.png")
    assert img.mode == "RGBA"
    assert np.asarray(img)[0, 0].tolist() == [0, 255, 0, 128]
    write_png(tmp_path / "o.png", np.ones((2, 2, 4), np.float32), dither=False)
    assert Image.open(tmp_path / "o.png").mode == "RGB"  # opaque alpha is dropped


def test_hdr_round_trip_within_rgbe_precision(tmp_path):
    data = np.exp(rng(5).uniform(-8, 8, (13, 40, 3))).astype(np.float32)
    data[0, :10] = 0.0
    data[1, :] = 3.0  # long runs exercise the run-length encoder
    write_hdr(tmp_path / "x.hdr", data)
    back = read_hdr(tmp_path / "x.hdr")
    peak = data.max(axis=2, keepdims=True)
    assert np.all(np.abs(back - data) <= peak / 128 + 1e-30)
    assert np.all(back[0, :10] == 0)
    pixels, encoding = read_image(tmp_path / "x.hdr")
    assert encoding == "linear" and pixels.shape == (13, 40, 3)


def test_hdr_flat_scanlines(tmp_path):
    rgbe = np.array([[[128, 64, 0, 129], [255, 0, 0, 128]]], np.uint8)  # value = byte * 2**(e - 136)
    (tmp_path / "flat.hdr").write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 2\n" + rgbe.tobytes())
    back = read_hdr(tmp_path / "flat.hdr")
    np.testing.assert_allclose(back[0, 0], [1.0, 0.5, 0.0])
    np.testing.assert_allclose(back[0, 1], [255 / 256, 0, 0])


def test_corrupt_files_are_clear_errors(tmp_path):
    (tmp_path / "bad.hdr").write_bytes(b"hello\n-Y 2 +X 2\n")
    with pytest.raises(ImageError, match="not a Radiance HDR"):
        read_image(tmp_path / "bad.hdr")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(ImageError, match="cannot read image"):
        read_image(tmp_path / "bad.png")
    with pytest.raises(ImageError, match="file not found"):
        read_image(tmp_path / "none.exr")


def test_png_read_is_srgb(tmp_path):
    data = (np.arange(12).reshape(2, 2, 3) * 20).astype(np.uint8)
    Image.fromarray(data).save(tmp_path / "s.png")
    pixels, encoding = read_image(tmp_path / "s.png")
    assert encoding == "srgb"
    np.testing.assert_allclose(pixels, data / 255.0)


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "keep.exr"
    target.write_bytes(b"old contents")
    with pytest.raises(ImageError, match="same size"):
        write_exr(target, {"a": np.zeros((2, 2, 4)), "b": np.zeros((3, 3, 4))})
    assert target.read_bytes() == b"old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.exr"]


def test_atomic_path_keeps_target_when_block_fails(tmp_path):
    target = tmp_path / "out.png"
    target.write_bytes(b"previous")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("render failed")
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_write_image_rejects_unknown_suffix(tmp_path):
    with pytest.raises(ImageError, match="use .png or .exr"):
        write_image(tmp_path / "x.jpg", np.zeros((1, 1, 3)))
    assert not (tmp_path / "x.jpg").exists()


def test_dither_noise_is_triangular_and_fixed_by_the_frame():
    a = dither_noise(128, 96, 4, frame=5).astype(np.float64)
    assert a.min() > -1 and a.max() < 1
    assert abs(a.mean()) < 0.01 and abs(a.var() - 1 / 6) < 0.005  # TPDF: variance 1/6 LSB^2
    assert np.all(a * 2 ** 16 == np.rint(a * 2 ** 16))  # exact multiples of 2^-16, as on the GPU
    np.testing.assert_array_equal(a, dither_noise(128, 96, 4, frame=5))
    b = dither_noise(128, 96, 4, frame=6)
    assert np.mean(a == b) < 0.01
    assert np.mean(a[..., 0] == a[..., 1]) < 0.01  # channels are independent
    np.testing.assert_array_equal(dither_noise(128, 96, 3, frame=5), a[..., :3])  # a channel's noise is its own
    hist = np.histogram(a, bins=4, range=(-1, 1))[0] / a.size
    np.testing.assert_allclose(hist, [1 / 8, 3 / 8, 3 / 8, 1 / 8], atol=0.01)


def test_to_8bit_dither_differs_between_frames_but_not_between_runs():
    flat = np.full((64, 64, 3), 100.4 / 255, np.float64)
    a, b = to_8bit(flat, "display", frame=1), to_8bit(flat, "display", frame=2)
    np.testing.assert_array_equal(a, to_8bit(flat, "display", frame=1))
    assert np.mean(a != b) > 0.2


def test_png_channel_rules():
    assert [png_channels(c) for c in (1, 2, 3, 4, 6)] == [1, 3, 3, 4, 4]
    assert png_channels(4, keep_alpha=False) == 3 and png_channels(1, keep_alpha=False) == 1


def test_png8_writes_pixels_as_they_are_at_any_level(tmp_path):
    data = rng(7).integers(0, 256, (9, 13, 4), dtype=np.uint8)
    data[:, :6] = 40  # something to compress
    sizes = []
    for level in (0, 1, 9):
        write_png8(tmp_path / f"l{level}.png", data, level=level)
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / f"l{level}.png")), data)
        sizes.append((tmp_path / f"l{level}.png").stat().st_size)
    assert sizes[0] > sizes[2]
    write_png8(tmp_path / "rgb.png", data[..., :3])  # a strided view
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "rgb.png")), data[..., :3])
    with pytest.raises(ImageError, match="uint8"):
        write_png8(tmp_path / "f.png", data.astype(np.float32))
    assert not (tmp_path / "f.png").exists()


@pytest.mark.parametrize("shape", [(1, 1, 1), (7, 5, 3), (9, 13, 4), (64, 3, 1), (2, 300, 3)])
def test_png_encoder_round_trips_through_pillow(tmp_path, shape, monkeypatch):
    from mre_graph import png
    monkeypatch.setattr(png, "IDAT_BYTES", 97)  # several IDAT chunks
    data = rng(shape[0] * shape[1]).integers(0, 256, shape, dtype=np.uint8)
    for level in (0, 1, 6, 9):
        write_png8(tmp_path / "r.png", data, level=level)
        with Image.open(tmp_path / "r.png") as image:
            image.verify()  # the chunks' CRCs
        back = np.asarray(Image.open(tmp_path / "r.png"))
        np.testing.assert_array_equal(back.reshape(shape), data)
