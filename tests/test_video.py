"""Sequences straight to video (mre_graph.video): every container rendered by the real CLI,
decoded back with PyAV and compared with the PNG frames of the same range through an
independent float64 BT.709 reference (tests/video_reference.py); the tags read back by PyAV
and by ffprobe; odd sizes; the options' errors; a full disk, a failing frame, Ctrl-C and
SIGTERM leaving a complete video of the frames so far or none; several outputs and spreads.

Why two PSNR measures. In R'G'B' a 4:2:0 (4:2:2) stream loses the chroma detail the pixels
had, and the inverse matrix multiplies chroma errors by up to 2.1 (B' = Y' + 1.8556 Cb'): on
the orbit at thumbnail sizes that alone holds R'G'B' PSNR near 35 dB whatever the encoder's
quality. So the animated gradient (smooth colour, every frame different) is compared in
R'G'B' against the PNGs, and the whole engine's orbit plane by plane in Y'CbCr, against the
PNGs converted by the exact matrix: both >= 40 dB at the default quality for H.264 (and VP9),
>= 50 dB for the intra codec (ProRes 422 HQ).
"""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from PIL import Image as PILImage

from helpers import assert_one_line_error, mre_command, run_cli_here
from mre_graph.errors import MreError
from mre_graph.resources import resource_dir
from mre_graph.image import Image
from mre_graph.video.codecs import CONTAINERS, choose, has_encoder, video_spec
from mre_graph.video.colour import SUBSAMPLING
from mre_graph.video.writer import VideoWriter
from video_reference import planes, psnr, rgb, ycbcr

av = pytest.importorskip("av", reason="video output needs PyAV: pip install '.[video]'")

ORBIT = resource_dir("patches") / "mre_orbit.yaml"
GRADIENT = """
mre: 1
settings: {size: [96, 64], fps: 24}
nodes:
  uv: {type: Pattern, kind: uv}
  blue: {type: Pattern, kind: solid, color_a: [0.05, 0.1, 0.6]}
  mix: {type: Blend, amount: 0.35}
  wave: {type: LFO, period: 1, shape: ramp}
  darker: {type: Math, op: multiply, b: -1.5}
  e: {type: Exposure}
links: [uv.output -> mix.a, blue.output -> mix.b, mix.output -> e.input, wave.output -> darker.a,
        darker.output -> e.stops]
outputs: {image: e.output}
"""  # colours inside the gamut (no channel at 0 or 255, where clipping would bias the mean)
# container -> (codec FFmpeg reports, pixel format, PSNR floor at the default quality)
KINDS = {".mp4": ("h264", "yuv420p", 40.0), ".webm": ("vp9", "yuv420p", 40.0), ".mov": ("prores", "yuv422p10le", 50.0)}
FRAMES = "3:14"  # 12 frames, not from 0: the video's first frame is the range's first


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here): option errors and
    failures mid-video; signals and killed writers use real processes."""
    return mre_here


def run(args: list, cwd: Path) -> subprocess.CompletedProcess:
    """`mre ARGS` by the CLI's main in this process (signals and killed writers: real processes below)."""
    return run_cli_here(*args, cwd=cwd)


def ok(result: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    return result


def decode(path: Path) -> tuple[list, dict]:
    """Every frame of a video, and its stream's properties as PyAV reads them."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = list(container.decode(stream))
        context = stream.codec_context
        info = {"codec": context.name, "rate": stream.average_rate, "size": (stream.width, stream.height),
                "primaries": int(context.color_primaries), "transfer": int(context.color_trc),
                "matrix": int(context.colorspace), "range": int(context.color_range),
                "pix_fmt": frames[0].format.name if frames else None}
    return frames, info


def pngs(folder: Path, stem: str) -> list[np.ndarray]:
    return [np.asarray(PILImage.open(p).convert("RGB")) for p in sorted(folder.glob(f"{stem}_*.png"))]


def subsampling(pix_fmt: str) -> tuple[int, int]:
    return SUBSAMPLING["yuv422p10le" if pix_fmt.startswith("yuv422") else "yuv420p"]


BT709 = {"primaries": 1, "transfer": 1, "matrix": 1, "range": 1}  # FFmpeg's codes; range 1 = limited (tv)


@pytest.fixture(scope="module")
def gradient(tmp_path_factory):
    """The animated gradient rendered once to PNG frames and once to each container."""
    folder = tmp_path_factory.mktemp("gradient")
    (folder / "patch.yaml").write_text(GRADIENT)
    ok(run(["render", "patch.yaml", "--frames", FRAMES, "-o", "f.png"], folder))
    logs = {s: ok(run(["render", "patch.yaml", "--frames", FRAMES, "-o", f"v{s}"], folder)).stderr for s in KINDS}
    return folder, pngs(folder, "f"), logs


@pytest.mark.parametrize("suffix", list(KINDS))
def test_each_container_decodes_to_the_png_frames(gradient, suffix):
    folder, expected, logs = gradient
    codec, pix_fmt, floor = KINDS[suffix]
    frames, info = decode(folder / f"v{suffix}")
    assert len(frames) == len(expected) == 12
    assert info["codec"] == codec and info["pix_fmt"] == pix_fmt and info["rate"] == 24
    assert {k: info[k] for k in BT709} == BT709
    assert f"wrote v{suffix} (12 frames, 96x64 at 24 fps" in logs[suffix]
    assert all(np.any(a != b) for a, b in zip(expected, expected[1:]))  # every frame differs from the next
    decoded = [rgb(planes(f)) for f in frames]
    assert psnr(np.stack(decoded), np.stack(expected), 255) >= floor
    for i, image in enumerate(decoded):  # in order: each frame nearest its own PNG
        errors = [np.mean((image - e) ** 2) for e in expected]
        assert int(np.argmin(errors)) == i
        # no colour shift (BT.709 read as BT.601 is 2 codes off in green here; x264 moves blue's mean by 1.1)
        shift = np.abs(image.mean(axis=(0, 1)) - expected[i].mean(axis=(0, 1))).max()
        assert shift < (0.25 if suffix == ".mov" else 1.5)


@pytest.fixture(scope="module")
def orbit(tmp_path_factory):
    folder = tmp_path_factory.mktemp("orbit")
    common = [ORBIT, "--size", "160x96", "--frames", "0:7"]
    ok(run(["render", *common, "-o", "f.png"], folder))
    for suffix in (".mp4", ".mov"):
        ok(run(["render", *common, "-o", f"v{suffix}"], folder))
    return folder, pngs(folder, "f")


@pytest.mark.parametrize("suffix", [".mp4", ".mov"])
def test_the_orbit_matches_its_png_frames_plane_by_plane(orbit, suffix):
    folder, expected = orbit
    frames, info = decode(folder / f"v{suffix}")
    assert len(frames) == 8 and info["rate"] == 30 and info["size"] == (160, 96)
    sub = subsampling(info["pix_fmt"])
    for k, peak in enumerate((219, 224, 224)):  # Y', Cb, Cr: each plane's nominal range
        got = np.stack([planes(f)[k] for f in frames])
        want = np.stack([ycbcr(e, sub)[k] for e in expected])
        assert psnr(got, want, peak) >= KINDS[suffix][2], (suffix, "Y'CbCr"[k])


@pytest.mark.parametrize("suffix", [".mp4", ".mov"])
def test_colours_go_through_the_bt709_matrix_in_limited_range(tmp_path, suffix):
    """Flat 16x16 patches of the primaries, secondaries and greys: the decoded codes are the
    matrix's (BT.601 would give red Y' 81 instead of 63; full range black 0 instead of 16)."""
    colours = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 0], [0, 255, 255], [255, 0, 255],
                        [0, 0, 0], [255, 255, 255], [128, 128, 128], [200, 120, 40]], np.uint8)
    pixels = np.repeat(np.repeat(colours[None], 16, axis=0), 16, axis=1)  # 16 x 160
    target = tmp_path / f"c{suffix}"
    spec = video_spec(target, None, Fraction(30), None)
    with VideoWriter(spec) as writer:
        for frame in range(3):
            writer.submit(frame, {target: Image(pixels, "display", "rgba8", quantised=True)})
    frames, info = decode(target)
    assert len(frames) == 3 and {k: info[k] for k in BT709} == BT709
    got = planes(frames[-1])
    want = ycbcr(pixels, subsampling(info["pix_fmt"]))
    for k in range(3):
        centres = got[k][got[k].shape[0] // 2, 4::got[k].shape[1] // 10]
        expect = want[k][want[k].shape[0] // 2, 4::want[k].shape[1] // 10]
        assert np.abs(centres - expect).max() <= 1.0, ("Y'CbCr"[k], centres, expect)
    assert np.abs(rgb(got)[8, 4::16] - colours).max() <= 2.5


@pytest.mark.skipif(shutil.which("ffprobe") is None, reason="ffprobe is not installed (apt-get install ffmpeg)")
def test_ffprobe_reads_the_tags_rate_and_frame_count(gradient):
    folder = gradient[0]
    for suffix, (codec, pix_fmt, _) in KINDS.items():
        out = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                              "stream=codec_name,pix_fmt,color_range,color_space,color_transfer,color_primaries,"
                              "r_frame_rate,nb_read_frames,width,height", "-of", "json", str(folder / f"v{suffix}")],
                             capture_output=True, text=True, check=True).stdout
        stream = json.loads(out)["streams"][0]
        assert stream == {"codec_name": codec, "width": 96, "height": 64, "pix_fmt": pix_fmt, "color_range": "tv",
                          "color_space": "bt709", "color_transfer": "bt709", "color_primaries": "bt709",
                          "r_frame_rate": "24/1", "nb_read_frames": "12"}, (suffix, stream)


def test_frame_rate_follows_the_patch_unless_fps_is_given(tmp_path, write_patch):
    write_patch(GRADIENT.replace(", fps: 24", ""))
    ok(run(["render", "patch.yaml", "--frames", "4", "-o", "a.mp4"], tmp_path))
    res = ok(run(["render", "patch.yaml", "--frames", "4", "-o", "b.mov", "--fps", "30000/1001", "-q"], tmp_path))
    assert res.stderr == ""
    assert decode(tmp_path / "a.mp4")[1]["rate"] == 30
    assert decode(tmp_path / "b.mov")[1]["rate"] == Fraction(30000, 1001)


@pytest.mark.parametrize("suffix, padded", [(".mp4", (98, 64)), (".mov", (98, 63))])
def test_odd_sizes_are_padded_with_the_edge(tmp_path, write_patch, suffix, padded):
    write_patch(GRADIENT)
    ok(run(["render", "patch.yaml", "--size", "97x63", "--frames", "3", "-o", "f.png"], tmp_path))
    res = ok(run(["render", "patch.yaml", "--size", "97x63", "--frames", "3", "-o", f"v{suffix}"], tmp_path))
    assert f"97x63 padded to {padded[0]}x{padded[1]}" in res.stderr
    frames, info = decode(tmp_path / f"v{suffix}")
    assert info["size"] == padded and len(frames) == 3
    expected = pngs(tmp_path, "f")
    decoded = np.stack([rgb(planes(f))[:63, :97] for f in frames])
    assert psnr(decoded, np.stack(expected), 255) >= KINDS[suffix][2] - 2  # the padded edge shares chroma


def test_the_render_loop_writes_the_same_file_as_the_encoder_thread(tmp_path, write_patch):
    write_patch(GRADIENT)
    ok(run(["render", "patch.yaml", "--frames", "6", "-o", "a.mov"], tmp_path))
    ok(run(["render", "patch.yaml", "--frames", "6", "-o", "b.mov", "--writers", "0"], tmp_path))
    assert (tmp_path / "a.mov").read_bytes() == (tmp_path / "b.mov").read_bytes()


@pytest.mark.parametrize("args, needles", [
    (["-o", "x.mp4", "--codec", "libfoo"], ["--codec libfoo", "for .mp4 this build has: libx264"]),
    (["-o", "x.mp4", "--codec", "prores_ks"], ["ProRes 422 HQ does not go in .mp4", "libx264"]),
    (["-o", "x.webm", "--codec", "libx264"], ["does not go in .webm", "libvpx-vp9"]),
    (["-o", "x.mov", "--crf", "10"], ["--crf does not apply to prores_ks"]),
    (["-o", "x.mp4", "--crf", "52"], ["--crf 52: libx264 takes 0..51"]),
    (["-o", "x.mp4", "--crf", "high"], ["bad quality 'high'"]),
    (["-o", "x.mp4", "--fps", "0"], ["bad frame rate '0'"]),
    (["-o", "x.mp4", "--resume"], ["--resume does not go with a video"]),
    (["-o", "x_####.mp4"], ["leave the #s out"]),
    (["-o", "x.mp4", "--png-level", "3"], ["--png-level does not go with a video"]),
    (["-o", "x.png", "--fps", "24"], ["--fps goes with a video output"]),
    (["-o", "x.exr", "--codec", "libx264"], ["--codec goes with a video output"]),
    (["-o", "x.avi"], ["cannot write '.avi' files", ".mp4, .webm, .mov"]),
])
def test_bad_video_options_are_one_line_errors_and_write_nothing(tmp_path, mre, write_patch, args, needles):
    write_patch(GRADIENT)
    assert_one_line_error(mre("render", "patch.yaml", "--frames", "3", *args), *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["patch.yaml"]


def test_without_pyav_the_error_names_the_install_command(tmp_path, write_patch):
    write_patch(GRADIENT)
    script = "import sys; sys.modules['av'] = None; from mre_graph.cli import main; sys.exit(main(sys.argv[1:]))"
    res = subprocess.run([sys.executable, "-c", script, "render", "patch.yaml", "-o", "x.mp4"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert_one_line_error(res, "video output needs PyAV", "pip install '.[video]'")
    assert not (tmp_path / "x.mp4").exists()
    readme = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    assert "pip install '.[video]'" in readme  # the hint is how the docs install


def test_the_default_encoder_falls_back_to_what_the_build_has():
    assert choose(".mp4", None, has=lambda n: n != "libx264").name == "libopenh264"
    assert choose(".webm", None, has=lambda n: n in ("libsvtav1", "libaom-av1")).name == "libsvtav1"
    assert choose(".mov", None, has=lambda n: n == "prores_aw").name == "prores_aw"
    with pytest.raises(MreError, match=r"none of the encoders \.webm takes"):
        choose(".webm", None, has=lambda n: False)
    with pytest.raises(MreError, match=r"--codec libvpx-vp9: this build of PyAV has no such encoder \(for \.webm "
                                       r"this build has: libsvtav1\)"):
        choose(".webm", "libvpx-vp9", has=lambda n: n == "libsvtav1")
    assert all(choose(s, None).name == CONTAINERS[s][0] for s in CONTAINERS)  # this build has the first choices


def test_a_full_disk_leaves_no_video_and_the_old_one_untouched(tmp_path, write_patch):
    write_patch(noise_patch(256, 256))
    script = "import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (40000, 40000)); " \
             "from mre_graph.cli import main; sys.exit(main(sys.argv[1:]))"
    for out in ("x.mp4", "x.mov"):
        (tmp_path / out).write_bytes(b"an older video")
        res = subprocess.run([sys.executable, "-c", script, "render", "patch.yaml", "--frames", "30", "-o", out],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert_one_line_error(res, f"cannot write {out}: File too large", "no video was written")
        assert (tmp_path / out).read_bytes() == b"an older video"
    assert not list(tmp_path.glob(".x.*"))


def test_a_failing_frame_leaves_the_video_of_the_frames_before_it(tmp_path, mre, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [32, 16]}
        nodes:
          t: {type: Time}
          m: {type: Math, b: 400, op: multiply}
          cam: {type: Camera}
          scene: {type: Mesh}
          front: {type: FillFront, shader: Constant_MRT}
        links: [t.frame -> m.a, m.output -> cam.near, scene.scene -> front.scene, cam.camera -> front.camera]
        outputs: {image: front.color}
        """)
    # at frame 3 the camera's near plane (1200) passes its far plane (1000)
    err = assert_one_line_error(mre("render", "patch.yaml", "-o", "v.mp4", "--frames", "6"), "frame 3:",
                                "v.mp4 holds frames 0..2, 3 frames")
    assert "far" in err
    assert len(decode(tmp_path / "v.mp4")[0]) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["patch.yaml", "v.mp4"]


def test_a_size_change_mid_sequence_keeps_the_frames_before_it(tmp_path, mre, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [32, 16], fps: 10}
        nodes:
          lfo: {type: LFO, period: 0.15}
          p: {type: Pattern}
        links: [lfo.cycles -> p.width]
        outputs: {image: p.output}
        """)
    # cycles (the width; 0: the render width) is 0 on frames 0 and 1, 1 on frame 2
    assert_one_line_error(mre("render", "patch.yaml", "-o", "v.webm", "--frames", "4"), "frame 2:",
                          "gets a 1x16 image after 32x16 ones", "v.webm holds frames 0..1, 2 frames")
    assert len(decode(tmp_path / "v.webm")[0]) == 2


def noise_patch(w: int, h: int) -> str:
    """Animated noise: frames that compress badly, so a video grows fast."""
    return f"""
mre: 1
settings: {{size: [{w}, {h}]}}
nodes:
  t: {{type: LFO, period: 1}}
  p: {{type: Pattern, kind: noise}}
  e: {{type: Exposure}}
links: [t.output -> e.stops, p.output -> e.input]
outputs: {{x: e.output}}
"""


NOISE_HD = noise_patch(1920, 1080)


def _interrupt(tmp_path: Path, args: list, signals: list[int], after: float, between: float = 0.3) -> tuple[int, str]:
    """Start `mre render ARGS -o v.mp4`, wait until the video has begun (its temporary exists)
    and ``after`` seconds more, then send ``signals``, ``between`` seconds apart."""
    proc = subprocess.Popen(mre_command() + ["render", *map(str, args), "-o", "v.mp4"], cwd=tmp_path,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(tmp_path.glob(".v.mp4.*")):
        time.sleep(0.05)
    time.sleep(after)
    for i, sig in enumerate(signals):
        if i:
            time.sleep(between)
        proc.send_signal(sig)
    err = proc.communicate(timeout=120)[1]
    return proc.returncode, err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_completes_the_video_of_the_frames_so_far(tmp_path, sig):
    code, err = _interrupt(tmp_path, [ORBIT, "--size", "160x96", "--frames", "400"], [sig], after=0.8)
    assert code == (143 if sig == signal.SIGTERM else 130) and "Traceback" not in err, err  # 128 + the signal
    line = err.strip().splitlines()[-1]
    assert line.startswith("mre: interrupted (v.mp4 holds frames 0.."), err
    count = int(line.split(", ")[-1].split()[0])
    frames, info = decode(tmp_path / "v.mp4")
    assert 0 < count < 400 and len(frames) == count and info["rate"] == 30
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]  # no temporary left


def test_a_second_signal_while_completing_leaves_no_video(tmp_path, write_patch):
    """Completing a 1080p H.264 video drains the encoder's look-ahead (seconds of work): a
    second signal meanwhile deletes it."""
    write_patch(NOISE_HD)
    code, err = _interrupt(tmp_path, ["patch.yaml", "--frames", "400"], [signal.SIGINT, signal.SIGTERM], after=1.0)
    assert code == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "mre: interrupted (no video was written)", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["patch.yaml"]


SEVERAL = """
mre: 1
settings: {size: [32, 16], fps: 12}
nodes:
  t: {type: LFO, period: 1}
  p: {type: Pattern, kind: uv}
  q: {type: Pattern, kind: checker}
  e: {type: Exposure, stops: [0, -1]}
links: [t.output -> e.stops, p.output -> e.input]
outputs: {image: e.output, checker: q.output}
"""


def test_several_outputs_write_a_video_each_named_as_printed(tmp_path, write_patch):
    write_patch(SEVERAL.replace("stops: [0, -1]", "stops: 0"))
    res = ok(run(["render", "patch.yaml", "--frames", "5", "--output", "all", "-o", "v.mp4"], tmp_path))
    for name in ("v_image.mp4", "v_checker.mp4"):
        assert f"wrote {name} (5 frames, 32x16 at 12 fps" in res.stderr
        assert len(decode(tmp_path / name)[0]) == 5


def test_a_spread_writes_a_video_a_slice(tmp_path, write_patch):
    write_patch(SEVERAL.replace("t.output -> e.stops, ", ""))
    res = ok(run(["render", "patch.yaml", "--frames", "4", "-o", "v.mov"], tmp_path))
    first, second = (decode(tmp_path / f"v_{i}.mov")[0] for i in (0, 1))
    assert "wrote v_0.mov (4 frames" in res.stderr and "wrote v_1.mov (4 frames" in res.stderr
    assert len(first) == len(second) == 4
    assert planes(first[0])[0].mean() > planes(second[0])[0].mean() + 10  # slice 1 is a stop darker


def test_a_size_the_encoder_refuses_is_a_one_line_error(tmp_path, mre, write_patch):
    if not has_encoder("libsvtav1"):
        pytest.skip("this build of PyAV has no libsvtav1")
    write_patch(GRADIENT)
    assert_one_line_error(mre("render", "patch.yaml", "--size", "64x9000", "--frames", "2", "-o", "v.webm",
                              "--codec", "libsvtav1"), "v.webm: libsvtav1 refuses 64x9000 at 24 fps",
                          "no video was written")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["patch.yaml"]
