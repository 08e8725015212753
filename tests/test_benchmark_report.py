"""The benchmark report's trust rules: provenance and staleness, floors, the peak-bandwidth table,
and the issuing shortcuts the frame relies on (uniforms sent once, one stat a file a frame)."""
from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mre_graph import benchmark
from mre_graph.cache import FrameStamps
from mre_graph.gl.gpu import set_uniforms

ROOT = Path(__file__).resolve().parent.parent


def _report():
    spec = importlib.util.spec_from_file_location("mre_bench_report", ROOT / "benchmarks" / "report.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()


needs_git = pytest.mark.skipif(not (ROOT / ".git").exists() or not _git("rev-parse", "HEAD"),
                               reason="staleness is told from git history: not a git checkout")


def _result(commit: str | None, command: str = "python benchmarks/bench_fog.py") -> dict:
    machine = {"command": command, "gl_renderer": "NVIDIA H100 80GB HBM3/PCIe/SSE2"}
    if commit is not None:
        machine["commit"] = commit
    return {"name": "fog-gpu-h100", "machine": machine, "tables": []}


def test_comments_and_docstrings_alone_leave_the_code_the_same():
    """Staleness ignores a change to a Python file's comments and docstrings, and nothing else: a
    changed constant, name, default, or a docstring turned into a statement is new code."""
    code_of = _report().code_of
    before = 'def f(x=1):\n    """Double."""\n    return 2 * x  # twice\n\n\nclass A:\n    "a"\n    y = 3\n'
    reworded = '"""Module."""\n# a comment\ndef f(x=1):\n    """Twice x, reworded."""\n    return 2 * x\n\n\n' \
               'class A:\n    """a, longer"""\n    y = 3\n'
    assert code_of(before) == code_of(reworded)
    for changed in (before.replace("2 * x", "3 * x"), before.replace("x=1", "x=2"), before.replace("y = 3", "z = 3"),
                    before.replace('    """Double."""\n', '    print("Double.")\n')):
        assert code_of(changed) != code_of(before), changed
    assert code_of("def (") is None


def test_a_shaders_comments_alone_leave_its_code_the_same():
    code_of = _report().glsl_code_of
    before = "#define K 2 // two\nuniform float a;\n/* a block\n   comment */\nfloat f() { return K * a; }\n"
    reworded = "// header\n#define K 2\n\n    uniform float a;  /* reworded */\nfloat f() { return K * a; } // f\n"
    assert code_of(before) == code_of(reworded)
    for changed in (before.replace("K * a", "K + a"), before.replace("#define K 2 // two\nuniform", "#define K 2 uniform"),
                    before.replace("// two", "two")):
        assert code_of(changed) != code_of(before), changed


def test_a_result_without_a_commit_is_stale():
    assert _report().staleness(_result(None)) == "no commit recorded"
    assert _report().staleness(_result("unknown")) == "no commit recorded"


def test_a_result_with_uncommitted_changes_is_stale():
    assert "uncommitted" in _report().staleness(_result("abc123+dirty"))


@needs_git
def test_an_unknown_commit_is_stale():
    assert "not in this checkout" in _report().staleness(_result("0" * 12))


@needs_git
def test_staleness_follows_the_files_a_result_measures():
    report = _report()
    head = _git("rev-parse", "--short=12", "HEAD")
    clean = not _git("status", "--porcelain", "--untracked-files=no", "--", *report.ENGINE, "benchmarks")
    if clean:
        assert report.staleness(_result(head)) is None
    root = _git("rev-list", "--max-parents=0", "HEAD").splitlines()[0]
    if not _git("diff", "--name-only", root, "--", *report.ENGINE):
        pytest.skip("a shallow clone: its oldest commit has the engine as it is now")
    reason = report.staleness(_result(root[:12]))
    assert reason is not None and reason.startswith("changed since")


def test_stale_results_count_in_no_goal():
    report = _report()
    row = {"size": "1920x1080", "engine ms": 3.0, "engine min": 2.9, "plain moderngl ms": 2.0, "plain min": 1.9,
           "engine / plain": 1.5, "engine CPU ms": 1.0, "plain CPU ms": 1.0, "max |diff|": 0.0}
    table = {"title": "Framework overhead: x", "columns": list(row), "rows": [row]}
    fresh = {"name": "overhead-gpu-h100", "machine": _result("x")["machine"], "tables": [table], "stale": None}
    stale = dict(fresh, stale="no commit recorded")
    assert "framework overhead" in report.goals([fresh])
    assert "framework overhead" not in report.goals([stale])


def test_a_pass_below_its_floor_is_not_a_goal_met():
    report = _report()
    row = {"size": "3840x2160", "node": "fog", "type": "Fog", "ms (median)": 0.1, "x floor": 0.54,
           "model": "below its floor: the working set stays in the cache, the DRAM model does not hold"}
    table = {"title": "Each node's GL work replayed alone against its floor (3840x2160)", "columns": list(row),
             "rows": [row]}
    text = report.goals([{"name": "overhead-gpu-h100", "machine": _result("x")["machine"], "tables": [table],
                          "stale": None}])
    line = next(line for line in text.splitlines() if "Fog within" in line)
    assert "not counted" in line and "| met |" not in line


def test_absolute_pass_goals_use_the_in_frame_figure():
    report = _report()
    machine = _result("x")["machine"]
    replay = {"size": "1920x1080", "node": "fxaa", "type": "FXAA", "ms (median)": 0.058, "x floor": 2.0, "model": "ok"}
    frame = {"node": "fxaa", "type": "FXAA", "median ms": 0.095}
    results = [{"name": "overhead-gpu-h100", "machine": machine, "stale": None, "tables": [
                   {"title": "Each node's GL work replayed alone against its floor (1920x1080)",
                    "columns": list(replay), "rows": [replay]}]},
               {"name": "pipeline-gpu-h100", "machine": machine, "stale": None, "tables": [
                   {"title": "Per node at 1920x1080, every node dirty", "columns": list(frame), "rows": [frame]}]}]
    line = next(line for line in report.goals(results).splitlines() if "FXAA <= 0.1" in line)
    assert "0.095 ms in the frame" in line and "replayed alone: 0.058" in line and line.endswith("met |")


def test_peak_bandwidth_of_known_gpus():
    assert benchmark.peak_bandwidth("NVIDIA H100 80GB HBM3/PCIe/SSE2") == pytest.approx(3350e6)
    assert benchmark.peak_bandwidth("NVIDIA H100 PCIe/PCIe/SSE2") == pytest.approx(2000e6)
    assert benchmark.peak_bandwidth("NVIDIA H200/PCIe/SSE2") == pytest.approx(4800e6)
    assert benchmark.peak_bandwidth("llvmpipe (LLVM 15.0.6, 256 bits)") is None


def test_results_record_their_commit(monkeypatch):
    monkeypatch.setenv("MRE_COMMIT", "feedc0ffee12")
    assert benchmark.machine_info()["commit"] == "feedc0ffee12"


def test_frame_stamps_stat_each_file_once_until_cleared(tmp_path):
    path = tmp_path / "a.glsl"
    path.write_text("x")
    stamps = FrameStamps()
    first = stamps[path]
    path.write_text("longer")
    assert stamps[path] == first  # within a frame: the stamp taken first
    stamps.clear()
    assert stamps[path] != first


def test_uniforms_equal_to_the_last_sent_are_not_sent(gpu):
    from mre_graph.gl.gpu import Program

    gl = gpu.ctx.program(vertex_shader="#version 330\nuniform vec2 a; uniform mat4 m; uniform int k;\n"
                                       "void main() { gl_Position = m * vec4(a, float(k), 1.0); }",
                         fragment_shader="#version 330\nout vec4 c; void main() { c = vec4(1.0); }")
    program = Program(gl, (), frozenset({"a", "m", "k"}), 0)
    m = np.arange(16, dtype=np.float64).reshape(4, 4)
    set_uniforms(program, {"a": (1.0, 2.0), "m": m, "k": True})
    assert gl["a"].value == (1.0, 2.0) and gl["k"].value == 1
    assert np.allclose(np.frombuffer(gl["m"].read(), np.float32), m.T.ravel())
    gl["a"].value = (9.0, 9.0)  # behind the cache's back: an equal value is then not sent again
    set_uniforms(program, {"a": (1.0, 2.0)})
    assert gl["a"].value == (9.0, 9.0)
    set_uniforms(program, {"a": [3.0, 4.0], "m": m * 2, "k": 0})
    assert gl["a"].value == (3.0, 4.0) and gl["k"].value == 0
    assert np.allclose(np.frombuffer(gl["m"].read(), np.float32), (m * 2).T.ravel())
    # plain numbers and tuples of numbers are compared as they are, whichever path sent them first
    gl["a"].value, gl["k"].value = (9.0, 9.0), 9
    set_uniforms(program, {"a": (3.0, 4.0), "k": 0})  # equal to the list and the int sent above
    assert gl["a"].value == (9.0, 9.0) and gl["k"].value == 9
    set_uniforms(program, {"a": (5.0, 6.0), "k": 5})
    assert gl["a"].value == (5.0, 6.0) and gl["k"].value == 5
    set_uniforms(program, {"k": True})  # a bool is sent as the int it is
    assert gl["k"].value == 1
    gl["k"].value = 9
    set_uniforms(program, {"k": 1})
    assert gl["k"].value == 9
    gl.release()


def test_the_mp4_goal_is_judged_against_the_png_rate_of_the_same_run():
    report = _report()
    table = {"title": "Video against PNG frames at 1920x1080: the same run's rows", "rows": [
        {"patch": "orbit", "output": "PNG sequence (default)", "frames/s": 1.3, "of the PNG rate": 1.0},
        {"patch": "orbit", "output": "H.264 (libx264, crf 18)", "frames/s": 1.1, "of the PNG rate": 0.85}]}
    result = {"name": "throughput-cpu-llvmpipe", "machine": _result("x")["machine"], "tables": [table]}
    line = next(line for line in report.goals([result]).splitlines() if "to MP4" in line)
    assert "0.85x (1.1 frames/s)" in line and "missed by 6 %" in line


def test_the_gpu_work_of_a_frame_is_judged_on_its_commands_timed_alone():
    report = _report()
    title = "patches/mre.yaml at 1920x1080, camera only: GPU time per command (timing: gpu-query)"
    table = {"title": title, "rows": [{"node": "front", "ms / frame (sum of medians)": 1.25},
                                      {"node": "fog", "ms / frame (sum of medians)": 0.5}]}
    small = dict(table, title=title.replace("1920x1080", "640x360"))
    result = {"name": "passes-gpu-h100", "machine": _result("x")["machine"], "tables": [table, small]}
    lines = [line for line in report.goals([result]).splitlines() if "each timed alone" in line]
    assert len(lines) == 1 and "(camera only)" in lines[0] and "| 1.75 ms | met" in lines[0]
    cpu = dict(result, machine=dict(result["machine"], gl_renderer="llvmpipe (LLVM 15.0.6, 256 bits)"))
    assert "each timed alone" not in report.goals([cpu])  # a software rasteriser's commands are not GPU work


def test_each_node_in_the_frame_is_set_against_its_commands_alone():
    report = _report()
    machine = _result("x")["machine"]
    pipeline = {"name": "pipeline-gpu-h100", "machine": machine, "tables": [
        {"title": "Per node at 1920x1080, every node dirty, timing: gpu-query (median of 10)",
         "rows": [{"node": "front", "median ms": 3.0, "CPU issue ms": 3.1}, {"node": "fog", "median ms": 0.03}]}]}
    passes = {"name": "passes-gpu-h100", "machine": machine, "tables": [
        {"title": "patches/mre.yaml at 1920x1080, every node dirty: GPU time per command (timing: gpu-query)",
         "rows": [{"node": "front", "ms / frame (sum of medians)": 1.0}, {"node": "front", "ms / frame (sum of medians)": 0.5},
                  {"node": "fog", "ms / frame (sum of medians)": 0.03}]}]}
    text = report.in_frame_against_alone([pipeline, passes])
    assert "| front | 3 | 1.5 | 2 | 3.1 |" in text and "| fog | 0.03 | 0.03 | 1 | - |" in text
    assert report.in_frame_against_alone([pipeline]) == ""  # nothing to set it against


def test_a_front_says_how_many_of_its_steps_its_repeats_separate():
    separation = _report().front_separation
    cols = ["setting", "ms (median)", "ms (min)", "ms (max)", "RMSE", "Pareto"]

    def row(name, median, low, high, pareto="*"):
        return {"setting": name, "ms (median)": median, "ms (min)": low, "ms (max)": high, "Pareto": pareto}
    rows = [row("c", 3.0, 2.9, 3.2), row("a", 1.0, 0.9, 1.1), row("b", 1.5, 1.05, 1.6), row("off", 0.5, 0.4, 0.6, "")]
    table = {"title": "time and error, median of 7 repeats", "columns": cols, "rows": rows}
    note = separation(table)
    # a -> b overlap (1.1 > 1.05), b -> c apart; the point off the front does not count
    assert note.startswith("front: 3 points;") and "7 repeats) separate 1 of its 2 steps" in note
    assert "within the timing noise" in note
    table["rows"][2] = row("b", 1.5, 1.2, 1.6)
    assert "separate 2 of its 2 steps" in separation(table) and "noise" not in separation(table)
    assert separation({"title": "t", "columns": ["ms", "Pareto"], "rows": rows}) is None  # no time ranges


@needs_git
def test_a_clean_tree_records_a_clean_commit_while_results_are_rewritten(monkeypatch):
    monkeypatch.delenv("MRE_COMMIT", raising=False)
    engine_dirty = _git("status", "--porcelain", "--untracked-files=no", "--", *benchmark.MEASURED_PATHS)
    commit = benchmark.source_commit()
    assert commit.startswith(_git("rev-parse", "--short=12", "HEAD"))
    assert commit.endswith("+dirty") == bool(engine_dirty)


@needs_git
def test_only_changes_to_what_benchmarks_measure_make_a_commit_dirty(tmp_path, monkeypatch):
    """A checkout whose docs, tests or benchmark outputs changed still records its commit clean
    (the figures measure that commit's code); a changed engine file or script makes it dirty."""
    monkeypatch.delenv("MRE_COMMIT", raising=False)
    files = ["mre_graph/a.py", "benchmarks/bench_x.py", "benchmarks/results/x.json", "docs/x.md", "tests/t.py"]
    for name in files:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("1\n")
    git = (lambda *args: subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path,
                                        capture_output=True, text=True, check=True).stdout.strip())
    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "x")
    head = git("rev-parse", "--short=12", "HEAD")
    for name in ("docs/x.md", "tests/t.py", "benchmarks/results/x.json"):
        (tmp_path / name).write_text("2\n")
    assert benchmark.source_commit(tmp_path) == head
    for name in ("mre_graph/a.py", "benchmarks/bench_x.py"):
        git("checkout", "-q", "--", ".")
        (tmp_path / name).write_text("2\n")
        assert benchmark.source_commit(tmp_path) == head + "+dirty", name


def test_a_report_printed_in_a_log_comes_back_as_the_same_files(tmp_path):
    """benchmarks/import_log.py: the Markdown a benchmark printed (among other log lines) is
    parsed back into the tables write_report had, and written as the same .md."""
    spec = importlib.util.spec_from_file_location("mre_import_log", ROOT / "benchmarks" / "import_log.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    a = benchmark.Table("Frame times (ms)", ["size", "median ms", "max |diff|", "notes"])
    a.add("1920x1080", 12.94123, 0.5754, "raster hardware, culled 0")
    a.add("512x512", 1.2e-05, float("nan"), "-")
    a.notes.append("a note")
    b = benchmark.Table("Second", ["k", "v"])
    b.add("x", 3.0)
    info = {"cpu": "Xeon, 16 threads", "cores": 16, "gl_renderer": "NVIDIA H100", "date": "2026-12-23 15:43:32",
            "commit": "3cec7f9", "command": "python benchmarks/bench_x.py --sizes 1,2"}
    md, _ = benchmark.write_report("x-gpu-h100", [a, b], info, tmp_path / "first", quiet=True)
    log = tmp_path / "bench_x.log"
    log.write_text("progress line\n" + md.read_text() + "\nwrote somewhere\n")
    (name, got_info, tables), = module.reports(log.read_text())
    assert name == "x-gpu-h100" and got_info["commit"] == "3cec7f9" and got_info["cores"] == "16"
    assert got_info["command"] == info["command"]
    assert [t.columns for t in tables] == [a.columns, b.columns]
    assert tables[0].rows[0] == ["1920x1080", 12.94, 0.5754, "raster hardware, culled 0"]
    assert tables[0].notes == ["a note"] and tables[1].rows == [["x", 3.0]]
    again, _ = benchmark.write_report(name, tables, got_info, tmp_path / "again", quiet=True)
    assert again.read_text() == md.read_text()


@needs_git
def test_a_render_benchmark_does_not_measure_the_front_ends():
    """A change to the CLI, the live page, Ray or the file writers stales the benchmarks that run
    them, not those that time a render, nor those that run other front ends; git reads the
    exclusions as it reads paths."""
    report = _report()
    fog = report.measured_files(_result("x"))
    throughput = report.measured_files(_result("x", "python benchmarks/bench_throughput.py --frames 4"))
    live = report.measured_files(_result("x", "python benchmarks/bench_live_edit.py"))
    assert "benchmarks/bench_fog.py" in fog and ":(exclude)mre_graph/output" in fog and "mre_graph" in fog
    assert ":(exclude)mre_graph/output" not in throughput and ":(exclude)mre_graph/video" not in throughput
    assert ":(exclude)mre_graph/live" in throughput and ":(exclude)mre_graph/live" not in live
    listed = _git("ls-files", "--", *fog).splitlines()
    assert "mre_graph/scheduler.py" in listed and not any(p.startswith("mre_graph/cli/") for p in listed)
