"""Reliability: hostile YAML, links out of range, sanitised errors, bounded resources, nothing
half-written, nothing lost (each case found by an independent fuzz and fault run)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import assert_one_line_error, mre_command
from mre_graph.errors import NodeError, PatchError
from mre_graph.files import remove_stale_temps, temp_path
from mre_graph.gl.textures import Limits
from mre_graph.imageio import is_readable_image
from mre_graph.yamlsrc import MAX_DEPTH, load_yaml_text


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

BASE = """mre: 1
settings: {size: [8, 8]}
nodes:
  p: {type: Pattern}
  e:
    type: Exposure
    stops: VALUE
links: [p.output -> e.input]
outputs: {x: e.output}
"""


@pytest.mark.parametrize("value, code", [
    ("!!int x", "bad-value"), ("!!float x", "bad-value"), ("!!bool maybe", "bad-value"),
    ("!!timestamp x", "yaml-tag"), ("!!binary aGk=", "yaml-tag"), ("!!python/tuple [1, 2]", "yaml-tag"),
    ("!!python/object:os.system [ls]", "yaml-tag"), ("!local 3", "yaml-tag"), ("!!set {a}", "yaml-tag"),
    ("&a [*a]", "yaml-recursion"),
])
def test_tagged_and_recursive_values_are_located_user_errors(tmp_path, mre, value, code):
    (tmp_path / "p.yaml").write_text(BASE.replace("VALUE", value))
    with pytest.raises(PatchError) as info:
        load_yaml_text(BASE.replace("VALUE", value), "p.yaml")
    assert info.value.codes[0] == code
    assert info.value.diagnostics[0].location.line == 7
    assert_one_line_error(mre("validate", "p.yaml"), "p.yaml:7:")


def test_tagged_mapping_key_and_set_tags(tmp_path, mre):
    (tmp_path / "p.yaml").write_text("mre: 1\nnodes:\n  !!binary aGk=: {type: Value}\noutputs: {}\n")
    assert_one_line_error(mre("validate", "p.yaml"), "p.yaml:3:3", "tag '!!binary'")
    r = mre("render", "p.yaml", "--set", "e.stops=!!int x")
    assert r.returncode == 1 and "Traceback" not in r.stderr


def test_set_refuses_tags(tmp_path, mre):
    (tmp_path / "p.yaml").write_text(BASE.replace("VALUE", "1"))
    for value in ("!!int x", "!!python/tuple [1]", "&a [*a]"):
        err = assert_one_line_error(mre("render", "p.yaml", "--set", f"e.stops={value}"), "--set")
        assert "internal" not in err


def test_billion_laughs_is_bounded(tmp_path):
    levels = ["a: &a [1, 2, 3, 4, 5, 6, 7, 8, 9]"]
    for i in range(1, 10):
        prev, cur = chr(96 + i), chr(97 + i)
        levels.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 9) + "]")
    text = "\n".join(levels) + "\n"
    t0 = time.perf_counter()
    with pytest.raises(PatchError) as info:
        load_yaml_text(text, "laughs.yaml")
    assert info.value.codes == ["yaml-limit"] and time.perf_counter() - t0 < 10


def test_nesting_depth_is_bounded(tmp_path, mre):
    for depth in (MAX_DEPTH + 1, 1000, 100000):
        (tmp_path / "deep.yaml").write_text("mre: 1\nx: " + "[" * depth + "]" * depth + "\n")
        assert_one_line_error(mre("validate", "deep.yaml"), "deep.yaml:2:")


def test_devices_fifos_and_huge_files_are_not_read(tmp_path, mre):
    t0 = time.perf_counter()
    assert_one_line_error(mre("validate", "/dev/zero"), "not a regular file")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert_one_line_error(mre("validate", fifo), "not a regular file")
    (tmp_path / "folder.yaml").mkdir()
    assert_one_line_error(mre("validate", "folder.yaml"), "not a regular file")
    assert time.perf_counter() - t0 < 60


def test_path_pins_refuse_nul_loops_and_devices(tmp_path, mre):
    loop = tmp_path / "loop.png"
    os.symlink(loop, loop)
    for value, needle in (('"a\\0b.png"', "control characters"), ("loop.png", "cannot resolve path"),
                          ("/dev/zero", "not a regular file"), (f"{tmp_path}", "not a regular file")):
        (tmp_path / "p.yaml").write_text(f"mre: 1\nnodes:\n  i: {{type: LoadImage, path: {value}}}\n"
                                         "outputs: {x: i.output}\n")
        assert_one_line_error(mre("validate", "p.yaml"), "p.yaml:3:", needle)


@pytest.mark.parametrize("link, pin, setting", [
    ("v.output -> lfo.period", "period", "v: {type: Value, value: 0}"),
    ("t.frame -> cube.size", "size", "t: {type: Time}"),
    ("v.output -> cam.fov", "fov", "v: {type: Value, value: 500}"),
])
def test_linked_values_are_clamped_into_the_pin_range(open_text, link, pin, setting):
    s = open_text(f"""
        mre: 1
        settings: {{size: [4, 4]}}
        nodes:
          {setting}
          lfo: {{type: LFO}}
          cube: {{type: Cubemap, size: 4}}
          cam: {{type: Camera}}
        links: [{link}]
        outputs: {{lfo: lfo.output, cube: cube.cubemap, cam: cam.camera}}
        """)
    out = s.render(frame=0)
    if pin == "fov":
        assert out["cam"].fov == 179.0
    if pin == "size":
        assert out["cube"].size == 1


def test_non_finite_linked_values_are_located_errors(open_text, tmp_path):
    from mre_graph.imageio import write_exr
    write_exr(tmp_path / "nan.exr", np.full((2, 2, 4), np.nan, np.float32), half=False)
    s = open_text("""
        mre: 1
        nodes:
          img: {type: LoadImage, path: nan.exr, format: rgba32f}
          px: {type: Pipet, pixels: [[0, 0]]}
          tint: {type: Color}
        links: [img.output -> px.input, px.color -> tint.color]
        outputs: {c: tint.output}
        """)
    with pytest.raises(NodeError) as info:
        s.render("c")
    d = info.value.diagnostics[0]
    assert (d.node, d.pin, d.code) == ("tint", "color", "bad-linked-value") and d.location.line == 6
    assert "px.color" in d.message


def test_math_overflow_gives_zero(open_text):
    s = open_text("""
        mre: 1
        nodes:
          d: {type: Math, a: 1, b: 0, op: divide}
          p: {type: Math, a: 10, b: 1e30, op: power}
          big: {type: Math, a: 1e30, b: 1e30, op: multiply}
          again: {type: Math, b: 3e38, op: multiply}
        links: [big.output -> again.a]
        outputs: {d: d.output, p: p.output, again: again.output}
        """)
    out = s.render()
    assert (out["d"], out["p"]) == (0.0, 0.0)
    assert out["again"] == pytest.approx(3.4028234663852886e38 * 3e38)  # the link clamped to float32's range


def test_int_pins_are_int32(tmp_path, mre):
    (tmp_path / "p.yaml").write_text("mre: 1\nnodes:\n  p: {type: Pattern, seed: 3000000000}\noutputs: {x: p.output}\n")
    assert_one_line_error(mre("validate", "p.yaml"), "p.yaml:3:", "2147483647")


def test_error_text_is_sanitised_and_one_line(tmp_path, mre):
    evil = '"evil\\nmre: error: forged\\u001b[31m\\u2028line' + "x" * 5000 + '"'
    (tmp_path / "p.yaml").write_text(f"mre: 1\nnodes:\n  a: {{type: {evil}}}\noutputs: {{x: a.output}}\n")
    r = mre("validate", "p.yaml")
    assert r.returncode == 1
    lines = r.stderr.strip().split("\n")
    assert len(lines) == 1 and "\x1b" not in r.stderr and "\u2028" not in r.stderr
    assert len(lines[0]) <= 500 and "forged" in lines[0]  # escaped, not a second line


def test_module_output_of_objects_fails_in_one_short_line(mre):
    from mre_graph.resources import resource_dir
    r = mre("render", resource_dir("patches") / "modules" / "DemoScene.yaml", "-o", "x.png")
    err = assert_one_line_error(r, "not an image")
    assert len(err) < 300


def test_cycle_and_bad_enum_are_reported_together():
    text = """mre: 1
nodes:
  a: {type: Math}
  b: {type: Math}
  p: {type: Pattern, kind: stripes}
links: [a.output -> b.a, b.output -> a.a]
outputs: {x: a.output, y: p.output}
"""
    from mre_graph.graph import build_graph
    from mre_graph.patch import load_patch_text
    from mre_graph.registry import build_registry
    with pytest.raises(PatchError) as info:
        build_graph(load_patch_text(text, "p.yaml"), build_registry())
    assert sorted(info.value.codes) == ["bad-value", "cycle"]


def test_value_output_is_refused_before_any_file_is_written(tmp_path, mre, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes:
          p: {type: Pattern}
          v: {type: Value, value: 2}
        outputs: {image: p.output, number: v.output}
        """)
    assert_one_line_error(mre("render", "patch.yaml", "--output", "image", "--output", "number", "-o", "out.png"),
                          "gives a float")
    assert list(tmp_path.glob("out*")) == []


def test_a_sequence_failing_midway_says_which_frames_are_kept(tmp_path, mre, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes:
          t: {type: Time}
          m: {type: Math, b: 400, op: multiply}
          cam: {type: Camera}
          pat: {type: Pattern}
          e: {type: Exposure}
        links: [t.frame -> m.a, m.output -> cam.near, pat.output -> e.input]
        outputs: {image: e.output, cam: cam.camera}
        """)
    # frames 0..2 work; at frame 3 the camera's near plane (1200) passes its far plane (1000)
    r = mre("render", "patch.yaml", "-o", "f.png", "--frames", "6", "--output", "image", "--set", "e.stops=0")
    assert r.returncode == 0  # 'cam' is not rendered: the camera never runs
    write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes:
          t: {type: Time}
          m: {type: Math, b: 400, op: multiply}
          cam: {type: Camera}
          scene: {type: Mesh}
          front: {type: FillFront, shader: Constant_MRT}
        links: [t.frame -> m.a, m.output -> cam.near, scene.scene -> front.scene, cam.camera -> front.camera]
        outputs: {image: front.color}
        """)
    for f in tmp_path.glob("f_*.png"):
        f.unlink()
    err = assert_one_line_error(mre("render", "patch.yaml", "-o", "f.png", "--frames", "6"), "frame 3:",
                                "frames 0..2 are written and kept")
    assert "far" in err
    assert sorted(p.name for p in tmp_path.glob("f_*.png")) == ["f_0000.png", "f_0001.png", "f_0002.png"]


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".out.png.{pid}.0123abcd.tmp.png"
    stale.write_bytes(b"partial")
    mine = temp_path(tmp_path / "out.png")
    mine.write_bytes(b"in progress")
    other = tmp_path / ".notours.tmp"
    other.write_bytes(b"x")
    assert remove_stale_temps(tmp_path) == [stale]
    assert mine.exists() and other.exists()


def _unwritable_folder(tmp_path) -> Path:
    """A folder this process cannot create files in: a read-only one, or /sys for root."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):  # root writes anywhere on an ordinary file system
        return Path("/sys/kernel")
    return ro


def test_write_failures_are_one_line_user_errors(tmp_path, mre, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes: {p: {type: Pattern}}
        outputs: {x: p.output}
        """)
    ro = _unwritable_folder(tmp_path)
    before = set(os.listdir(ro))
    try:
        for args in (["render", "patch.yaml", "-o", ro / "x.exr"], ["render", "patch.yaml", "-o", ro / "x.png"],
                     ["render", "patch.yaml", "--dump", ro / "d"], ["schema", "-o", ro / "s.json"],
                     ["graph", "patch.yaml", "-o", ro / "g.dot"]):
            assert_one_line_error(mre(*args), str(ro))
        assert set(os.listdir(ro)) == before
    finally:
        (tmp_path / "ro").chmod(0o700)


def test_file_size_limit_is_a_user_error(tmp_path, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [256, 256]}
        nodes: {p: {type: Pattern, kind: noise}}
        outputs: {x: p.output}
        """)
    script = "import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096)); " \
             "from mre_graph.cli import main; sys.exit(main(sys.argv[1:]))"
    for out in ("x.exr", "x.png"):
        r = subprocess.run([sys.executable, "-c", script, "render", "patch.yaml", "-o", out], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120)
        assert_one_line_error(r, out)
        assert not (tmp_path / out).exists() and not list(tmp_path.glob(".x.*"))


def test_broken_pipe_is_a_short_user_error(tmp_path, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes: {t: {type: Time}, p: {type: Pattern}}
        outputs: {x: p.output}
        """)
    r = subprocess.run(" ".join(mre_command()) + " render patch.yaml -o f.png --frames 200 --stats | head -c1",
                       shell=True, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr


def test_huge_sizes_and_spreads_fail_cleanly(tmp_path, gpu, mre, write_patch, open_text):
    write_patch("""
        mre: 1
        nodes: {p: {type: Pattern, format: rgba32f}}
        outputs: {x: p.output}
        """)
    assert_one_line_error(mre("render", "patch.yaml", "--size", "16385x16", "-o", "x.exr"), "1..16384")
    limits = Limits.of(gpu.ctx)
    if limits.max_size < 16384 or 16384 * 16384 * 16 > limits.max_bytes:  # over this device's limits
        assert_one_line_error(mre("render", "patch.yaml", "--size", "16384x16384", "-o", "x.exr"), "limit")
    assert not (tmp_path / "x.exr").exists()
    s = open_text("""
        mre: 1
        settings: {size: [8, 8]}
        nodes:
          p: {type: Pattern, kind: uv}
          px: {type: Pipet}
        links: [p.output -> px.input]
        outputs: {c: px.color}
        """)
    coords = [[i % 8, (i // 8) % 8] for i in range(20000)]
    s.set("px.pixels", coords)
    values = s.render("c")
    assert len(values) == 20000
    assert values[9][:2] == pytest.approx(((1 + 0.5) / 8, 1 - (1 + 0.5) / 8), abs=2e-3)


def test_hostile_mesh_headers_are_refused_quickly(tmp_path, open_text):
    (tmp_path / "huge.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10000000\n"
                                        b"property float x\nproperty float y\nproperty float z\n"
                                        b"element face 10000000\nproperty list uchar int vertex_indices\n"
                                        b"end_header\n" + b"\0" * 100)
    (tmp_path / "huge.stl").write_bytes(b"\0" * 80 + (10_000_000).to_bytes(4, "little") + b"\0" * 100)
    (tmp_path / "nan.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    for name, needle in (("huge.ply", "claims"), ("huge.stl", "claims"), ("nan.obj", "non-finite")):
        s = open_text(f"""
            mre: 1
            nodes: {{m: {{type: Mesh, file: {name}}}}}
            outputs: {{s: m.scene}}
            """)
        t0 = time.perf_counter()
        with pytest.raises(NodeError, match=needle):
            s.render("s")
        assert time.perf_counter() - t0 < 10


def test_plugin_exiting_at_import_is_a_user_error(tmp_path, mre):
    plugin = tmp_path / "plug"
    plugin.mkdir()
    (plugin / "bad.py").write_text("import sys\nsys.exit(3)\n")
    assert_one_line_error(mre("nodes", "--plugins", plugin), "bad.py", "sys.exit(3)")


def test_huge_cubemap_values_are_clamped_without_warnings(tmp_path, mre, write_patch):
    write_patch("""
        mre: 1
        settings: {size: [4, 4]}
        nodes:
          sky: {type: Cubemap, size: 4, zenith: [1e6, 1e6, 1e6], intensity: 1e6}
          cam: {type: Camera}
          scene: {type: Mesh, primitive: sphere}
          sun: {type: DirectionalLight}
          front: {type: FillFront}
          light: {type: CubemapIllumination}
        links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light,
                front.color -> light.color, front.position -> light.position, front.normal -> light.normal,
                sky.cubemap -> light.cubemap, cam.camera -> light.camera]
        outputs: {x: light.output}
        """)
    r = mre("render", "patch.yaml", "-o", "x.exr")
    assert r.returncode == 0 and "Warning" not in r.stderr, r.stderr


def test_same_patch_renders_bit_identically_twice(tmp_path, mre):
    for name in ("a", "b"):
        r = mre("render", "--size", "96x54", "-o", f"{name}.png")
        assert r.returncode == 0, r.stderr
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


SEQUENCE = """
mre: 1
settings: {size: [48, 32], frames: 40}
nodes:
  t: {type: LFO, period: 1}
  p: {type: Pattern, kind: noise}
  e: {type: Exposure}
links: [t.output -> e.stops, p.output -> e.input]
outputs: {x: e.output}
"""


def test_killed_sequence_keeps_every_finished_frame_and_resume_completes_it(tmp_path, write_patch):
    write_patch(SEQUENCE)
    rng = np.random.default_rng(1)
    for attempt in range(3):
        proc = subprocess.Popen(mre_command() + ["render", "patch.yaml", "-o", "f.png", "--resume", "-q"],
                                cwd=tmp_path, stderr=subprocess.PIPE)
        time.sleep(float(rng.uniform(0.6, 2.0)))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        frames = sorted(tmp_path.glob("f_*.png"))
        assert all(is_readable_image(f) for f in frames), "a visible frame is incomplete"
    r = subprocess.run(mre_command() + ["render", "patch.yaml", "-o", "f.png", "--resume", "-q"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert len(list(tmp_path.glob("f_*.png"))) == 40
    assert not list(tmp_path.glob(".f_*"))  # the killed runs' temporaries are gone
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    subprocess.run(mre_command() + ["render", str(tmp_path / "patch.yaml"), "-o", "f.png", "-q"], cwd=fresh,
                   check=True, timeout=300)
    for f in fresh.glob("f_*.png"):
        assert f.read_bytes() == (tmp_path / f.name).read_bytes()


def test_a_thousand_frames_keep_resources_flat(open_text):
    s = open_text("""
        mre: 1
        settings: {size: [24, 16]}
        nodes:
          lfo: {type: LFO, period: 0.7}
          x: {type: Math, b: 4, op: multiply}
          v: {type: Vector}
          cam: {type: Camera, target: [0, 0, 0]}
          mover: {type: Mesh, primitive: sphere, segments: 8}
          sun: {type: DirectionalLight}
          front: {type: FillFront}
          blur: {type: Blur, radius: 2}
        links: [lfo.output -> x.a, x.output -> v.x, v.xyz -> mover.translate,
                mover.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light,
                front.color -> blur.input]
        outputs: {image: blur.output}
        """)

    def footprint():
        held = sum(len(st.resources.held) + len(st.resources.cache) for st in s.scheduler.states.values())
        rss = int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        return held, s.scheduler.pool.allocated_bytes, len(s.gpu._programs), rss
    for frame in range(50):
        s.render(frame=frame)
    before = footprint()
    for frame in range(50, 1050):
        s.set("cam.fov", 30.0 + frame % 20)
        s.render(frame=frame)
    after = footprint()
    assert after[:3] == before[:3]
    assert after[3] - before[3] < 64 * 2 ** 20, (before, after)


def test_shader_includes_stay_on_the_shader_path(tmp_path, gpu):
    from mre_graph.errors import ShaderError
    from mre_graph.gl.shaders import ShaderLibrary
    secret = tmp_path / "secret.glsl"
    secret.write_text("// not a shader of ours\n")
    shaders = tmp_path / "shaders"
    shaders.mkdir()
    library = ShaderLibrary([shaders])
    for include in (str(secret), "../secret.glsl"):
        (shaders / "evil.glsl").write_text(f'#include "{include}"\nvec4 mre_pixel(ivec2 p) {{ return vec4(0); }}\n')
        with pytest.raises(ShaderError, match="shader path"):
            library.load("evil.glsl")
    (shaders / "sub").mkdir()
    (shaders / "sub" / "a.glsl").write_text('#include "../common.glsl"\n')
    (shaders / "common.glsl").write_text("float x;\n")
    assert library.load("sub/a.glsl").lines == ["float x;"]  # climbing within the path is fine
