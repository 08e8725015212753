"""Full-screen passes on real GL: compute and fragment agree, and match float64 NumPy references."""
from __future__ import annotations

import os

import numpy as np
import pytest

from mre_graph.errors import ShaderError
from mre_graph.gl.context import choose_pass_mode
from mre_graph.gl.shaders import ShaderLibrary, shader_error
from mre_graph.imageio import write_exr
from mre_graph.session import Session

from helpers import rng

MODES = ["fragment", "compute"]
SIZES = [(1, 1), (7, 3), (33, 17)]


def _load(tmp_path, name, pixels):
    write_exr(tmp_path / name, pixels.astype(np.float32), half=False)


def _session(tmp_path, text, mode, **kw):
    return Session.from_text(text, base_dir=tmp_path, pass_mode=mode, **kw)


def test_auto_pass_mode_rules():
    assert choose_pass_mode("llvmpipe (LLVM 15.0.6, 256 bits)", 450) == "fragment"
    assert choose_pass_mode("NVIDIA H100 80GB HBM3/PCIe/SSE2", 460) == "compute"
    assert choose_pass_mode("NVIDIA H200/PCIe/SSE2", 460) == "compute"
    assert choose_pass_mode("NVIDIA GeForce RTX 4090/PCIe/SSE2", 460) == "fragment"
    assert choose_pass_mode("NVIDIA H100", 410) == "fragment"  # no compute shaders before GL 4.3


def test_auto_picks_fragment_on_llvmpipe(gpu):
    if "llvmpipe" not in gpu.renderer:
        pytest.skip("not running on Mesa llvmpipe")
    with Session.from_text("mre: 1\nnodes: {v: {type: Value}}\noutputs: {x: v.output}\n") as s:
        assert s.pass_mode == "fragment"


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("mode", MODES)
def test_exposure_matches_float64(tmp_path, gpu, mode, size):
    w, h = size
    src = rng(w * h).uniform(-50, 50, (h, w, 4))
    src[0, 0] = [1e30, -1e-30, 0.0, 3.0]  # huge and tiny values
    _load(tmp_path, "in.exr", src)
    with _session(tmp_path, """
        mre: 1
        nodes:
          img: {type: LoadImage, path: in.exr, format: rgba32f}
          e: {type: Exposure, stops: -3.5}
        links: [img.output -> e.input]
        outputs: {x: e.output}
        """, mode) as s:
        got = s.render("x").astype(np.float64)
        ref = src.astype(np.float32).astype(np.float64)
        ref[..., :3] *= 2.0 ** -3.5
        np.testing.assert_allclose(got, ref, rtol=2e-6, atol=1e-37)


def test_nan_and_inf_do_not_spread(tmp_path, gpu):
    src = np.ones((5, 5, 4))
    src[2, 2, 0] = np.nan
    src[1, 3, 1] = np.inf
    _load(tmp_path, "in.exr", src)
    with _session(tmp_path, """
        mre: 1
        nodes:
          img: {type: LoadImage, path: in.exr, format: rgba32f}
          e: {type: Exposure, stops: 1}
        links: [img.output -> e.input]
        outputs: {x: e.output}
        """, "auto") as s:
        got = s.render("x")
        expected = np.ones_like(got)
        expected[..., :3] = 2.0
        expected[2, 2, 0] = expected[1, 3, 1] = 0.0  # the NaN policy: a non-finite component reads as 0
        np.testing.assert_array_equal(got, expected)


BLEND = """
mre: 1
nodes:
  a: {type: LoadImage, path: a.exr, format: rgba32f}
  b: {type: LoadImage, path: b.exr, format: rgba32f}
  m: {type: Blend, mode: MODE, amount: 0.3}
links: [a.output -> m.a, b.output -> m.b]
outputs: {x: m.output}
"""


@pytest.mark.parametrize("blend", ["mix", "add", "multiply", "max"])
@pytest.mark.parametrize("mode", MODES)
def test_blend_matches_float64(tmp_path, gpu, blend, mode):
    a = rng(1).uniform(-2, 2, (9, 13, 4))
    b = rng(2).uniform(-2, 2, (9, 13, 4))
    _load(tmp_path, "a.exr", a)
    _load(tmp_path, "b.exr", b)
    with _session(tmp_path, BLEND.replace("MODE", blend), mode) as s:
        got = s.render("x").astype(np.float64)
        a, b = a.astype(np.float32).astype(np.float64), b.astype(np.float32).astype(np.float64)
        ref = {"mix": a * 0.7 + b * 0.3, "add": a + 0.3 * b, "multiply": a * b, "max": np.maximum(a, b)}[blend]
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("mode", MODES)
def test_checker_pattern_matches_numpy(tmp_path, gpu, mode):
    with _session(tmp_path, """
        mre: 1
        settings: {size: [37, 21]}
        nodes:
          p: {type: Pattern, kind: checker, cells: 5, color_a: [0, 0, 0, 1], color_b: [1, 1, 1, 1],
              format: rgba32f}
          u: {type: Pattern, kind: uv, format: rgba32f}
        outputs: {x: p.output, uv: u.output}
        """, mode) as s:
        out = s.render()
        w, h = 37, 21
        x = (np.arange(w) + 0.5) / w
        y = (np.arange(h)[::-1] + 0.5) / h  # row 0 of the array is the top of the image
        cx = np.floor(x * 5)[None, :]
        cy = np.floor(y * 5 * h / w)[:, None]
        ref = ((cx + cy) % 2 >= 0.5).astype(np.float64)
        np.testing.assert_array_equal(out["x"][..., 0], ref)
        np.testing.assert_allclose(out["uv"][..., 0], np.broadcast_to(x, (h, w)), rtol=1e-6)
        np.testing.assert_allclose(out["uv"][..., 1], np.broadcast_to(y[:, None], (h, w)), rtol=1e-6)


def test_compute_and_fragment_give_the_same_noise(tmp_path, gpu):
    text = """
        mre: 1
        settings: {size: [29, 31]}
        nodes:
          p: {type: Pattern, kind: noise, seed: 7, color_a: [0, 0, 0, 0], color_b: [1, 2, 3, 4]}
        outputs: {x: p.output}
        """
    images = []
    for mode in MODES:
        with _session(tmp_path, text, mode) as s:
            images.append(s.render("x"))
    np.testing.assert_array_equal(images[0], images[1])
    assert 0.4 < images[0][..., 0].mean() < 0.6  # uniform noise in [0, 1)


@pytest.mark.parametrize("mode", MODES)
def test_pipet_reads_pixels_top_left_origin_with_clamping(tmp_path, gpu, mode):
    src = rng(3).standard_normal((6, 10, 4))
    _load(tmp_path, "in.exr", src)
    coords = [[0, 0], [9, 5], [3.7, 2.2], [-4, 2], [50, 50], [2, -1]]
    with _session(tmp_path, f"""
        mre: 1
        nodes:
          img: {{type: LoadImage, path: in.exr, format: rgba32f}}
          px: {{type: Pipet, pixels: {coords}}}
        links: [img.output -> px.input]
        outputs: {{c: px.color}}
        """, mode) as s:
        got = np.array(s.render("c"))
        expected = [src[int(np.clip(np.floor(y), 0, 5)), int(np.clip(np.floor(x), 0, 9))] for x, y in coords]
        np.testing.assert_allclose(got, np.array(expected, np.float32), rtol=1e-7)


def test_include_resolution_and_cycles(tmp_path):
    (tmp_path / "a.glsl").write_text('#include "b.glsl"\nfloat a() { return b(); }\n')
    (tmp_path / "b.glsl").write_text('#include "sub/c.glsl"\nfloat b() { return c(); }\n')
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.glsl").write_text('#include "../b.glsl"\nfloat c() { return 1.0; }\n')
    lib = ShaderLibrary([tmp_path])
    with pytest.raises(ShaderError, match="#include cycle: a.glsl -> b.glsl -> c.glsl -> b.glsl"):
        lib.load("a.glsl")
    (tmp_path / "sub" / "c.glsl").write_text('float c() { return 1.0; }\n')
    source = lib.load("a.glsl")
    assert [p.name for p in source.files] == ["a.glsl", "b.glsl", "c.glsl"]
    (tmp_path / "d.glsl").write_text('#include "missing.glsl"\n')
    with pytest.raises(ShaderError) as info:
        lib.load("d.glsl")
    d = info.value.diagnostics[0]
    assert d.location.file.endswith("d.glsl") and d.location.line == 1 and "missing.glsl" in d.message


def test_one_by_one_and_huge_aspect_sizes(tmp_path, gpu):
    for size in ([1, 1], [1, 64], [257, 1]):
        with _session(tmp_path, f"""
            mre: 1
            settings: {{size: {size}}}
            nodes:
              p: {{type: Pattern, kind: gradient, color_a: [0, 0, 0], color_b: [1, 1, 1]}}
              e: {{type: Exposure, stops: 1}}
            links: [p.output -> e.input]
            outputs: {{x: e.output}}
            """, "auto") as s:
            img = s.render("x")
            assert img.shape == (size[1], size[0], 4) and np.all(np.isfinite(img))
            x = (np.arange(size[0]) + 0.5) / size[0]
            np.testing.assert_allclose(img[0, :, 0], 2 * x, rtol=2e-3)


def test_a_linker_log_without_line_numbers_is_kept_whole(tmp_path):
    """NVIDIA reports back-end failures in the link log, with no source line: the message must
    carry the log's text, not only its "Linker failed" headline."""
    log = "GLSL Linker failed\n\nerror: too many shader storage blocks\n(0) : lowering failed\n"
    error = shader_error(log, [tmp_path / "x.glsl"], [], "compute shader")
    message = error.diagnostics[0].message
    assert "too many shader storage blocks" in message and "lowering failed" in message
    assert "\n" not in message and error.diagnostics[0].location.file.endswith("x.glsl")
    assert len(shader_error("x" * 5000, [], [], "link").diagnostics[0].message) < 700


def test_a_failing_compile_is_remembered_until_its_file_changes(tmp_path, gpu, monkeypatch):
    """A node that falls back on a compile error (FillFront's raster: auto) asks for the program
    every frame: the failed build must not run again until the shader file is edited."""
    import mre_graph.gl.gpu as gpu_module
    builds = []
    real = gpu_module.compute_stage_source
    monkeypatch.setattr(gpu_module, "compute_stage_source", lambda *a, **k: builds.append(1) or real(*a, **k))
    shader = tmp_path / "broken.glsl"
    shader.write_text("layout(local_size_x = 1) in;\nvoid main() { undefined_call(); }\n")
    library = ShaderLibrary([tmp_path])
    for _ in range(3):
        library.begin_frame()
        with pytest.raises(ShaderError, match="undefined_call"):
            gpu.compute_program(library, "broken.glsl")
    assert len(builds) == 1
    shader.write_text("layout(local_size_x = 1) in;\nvoid main() { }\n")
    os.utime(shader, ns=(shader.stat().st_atime_ns, shader.stat().st_mtime_ns + 10**9))
    library.begin_frame()
    assert gpu.compute_program(library, "broken.glsl") is not None and len(builds) == 2
