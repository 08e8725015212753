"""`mre render` sequences from the command line: what --resume says it wrote and skipped (PNG and
EXR, with nothing from the EXR library on stderr), frame numbers padded to the range's largest
frame, and Ctrl-C / SIGTERM (exit 130 / 143, one line naming the frames kept, no temporaries)."""
from __future__ import annotations

import re
import signal
import subprocess
import time

import pytest

from helpers import mre_command
from mre_graph.imageio import is_readable_image


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

ANIMATED = """
mre: 1
nodes: {t: {type: Time}, p: {type: Pattern, kind: noise}}
links: [t.frame -> p.seed]
outputs: {x: p.output}
"""


def _last_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 0, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    return result.stderr.strip().splitlines()[-1]


def test_resume_over_a_complete_sequence_says_written_and_skipped(mre, write_patch, tmp_path):
    write_patch(ANIMATED)
    common = ["render", "patch.yaml", "--size", "8x8", "--frames", "21", "-o", "f.png"]
    assert _last_line(mre(*common)).startswith("mre: wrote 21 frames of 1 output(s) (f_####.png, ...)")
    line = _last_line(mre(*common, "--resume"))
    assert line.startswith("mre: wrote 0 frames, skipped 21 already there"), line
    (tmp_path / "f_0003.png").unlink()
    (tmp_path / "f_0017.png").write_bytes(b"")  # an empty file is not a frame
    line = _last_line(mre(*common, "--resume"))
    assert line.startswith("mre: wrote 2 frames, skipped 19 already there"), line
    assert all(is_readable_image(tmp_path / f"f_{i:04d}.png") for i in range(21))


def test_resume_on_exr_prints_nothing_from_openexr_and_counts_right(mre, write_patch, tmp_path):
    write_patch(ANIMATED)
    common = ["render", "patch.yaml", "--size", "8x8", "-o", "f.exr"]
    assert mre(*common, "--frames", "3").returncode == 0
    result = mre(*common, "--frames", "6", "--resume")
    assert "EXR_ERR" not in result.stderr and "Unable to open" not in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    line = _last_line(result)
    assert line.startswith("mre: wrote 3 frames, skipped 3 already there"), line
    assert all(is_readable_image(tmp_path / f"f_{i:04d}.exr") for i in range(6))
    # missing and empty EXR files are not readable, quietly (the check runs in this process too)
    assert not is_readable_image(tmp_path / "nope.exr")
    (tmp_path / "empty.exr").write_bytes(b"")
    assert not is_readable_image(tmp_path / "empty.exr")


def test_resume_over_multilayer_exrs(mre, write_patch, tmp_path):
    """Several outputs in one EXR a frame: --resume knows a whole file (every pass decodes) from
    a cut one, and says nothing from OpenEXR about either."""
    write_patch(ANIMATED.replace("outputs: {x: p.output}", "outputs: {x: p.output, y: p.output}"))
    common = ["render", "patch.yaml", "--size", "8x8", "--output", "all", "-o", "m.exr", "--frames", "4"]
    assert _last_line(mre(*common)).startswith("mre: wrote 4 frames")
    assert sorted(p.name for p in tmp_path.glob("m*.exr")) == [f"m_{i:04d}.exr" for i in range(4)]
    whole = (tmp_path / "m_0002.exr").read_bytes()
    (tmp_path / "m_0002.exr").write_bytes(whole[:len(whole) // 2])
    result = mre(*common, "--resume")
    assert "Warning" not in result.stdout + result.stderr and "EXR" not in result.stderr, result.stderr
    assert _last_line(result).startswith("mre: wrote 1 frame, skipped 3 already there"), result.stderr
    assert (tmp_path / "m_0002.exr").read_bytes() == whole and is_readable_image(tmp_path / "m_0002.exr")


def test_frame_numbers_are_padded_to_the_largest_frame_of_the_range(mre, write_patch, tmp_path):
    write_patch(ANIMATED)
    result = mre("render", "patch.yaml", "--size", "8x8", "--frames", "9998:10001", "-o", "g.png", "--dump", "d")
    assert _last_line(result).startswith("mre: wrote 4 frames of 1 output(s) (g_#####.png, ...)"), result.stderr
    names = sorted(p.name for p in tmp_path.glob("g_*.png"))
    assert names == ["g_09998.png", "g_09999.png", "g_10000.png", "g_10001.png"], names
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["09998", "09999", "10000", "10001"]
    # small ranges keep their names: 4 digits, or the length of a # run in -o
    assert mre("render", "patch.yaml", "--size", "8x8", "--frames", "8:11", "-o", "s.png").returncode == 0
    assert sorted(p.name for p in tmp_path.glob("s_*.png")) == [f"s_{i:04d}.png" for i in range(8, 12)]
    assert mre("render", "patch.yaml", "--size", "8x8", "--frames", "98:101", "-o", "h_##.png").returncode == 0
    assert sorted(p.name for p in tmp_path.glob("h_*.png")) == ["h_098.png", "h_099.png", "h_100.png", "h_101.png"]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_sequence_exits_128_plus_signal_and_names_the_frames_kept(write_patch, tmp_path, sig, code):
    write_patch(ANIMATED)
    total = 9999  # far more than renders before the signal: 4-digit names
    proc = subprocess.Popen(mre_command() + ["render", "patch.yaml", "--size", "8x8", "--frames", str(total),
                                             "-o", "f.png"], cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "f_0000.png").exists():
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no frame appeared"
            time.sleep(0.01)
        time.sleep(0.2)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, (proc.returncode, err)
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    match = re.fullmatch(r"mre: interrupted after (\d+) of 9999 frames: f_0000\.png \.\.\. f_(\d{4})\.png kept "
                         r"\(complete files only\); rerun with --resume to go on", lines[0])
    assert match, lines[0]
    kept, last = int(match.group(1)), int(match.group(2))
    assert kept < total and last == kept - 1, lines[0]
    files = sorted(p.name for p in tmp_path.glob("f_*.png"))
    assert files == [f"f_{i:04d}.png" for i in range(kept)], (files[-3:], lines[0])
    assert all(is_readable_image(tmp_path / name) for name in files)
    assert not [p.name for p in tmp_path.iterdir() if ".tmp" in p.name]  # no temporary is left


def test_an_interrupt_landing_as_the_main_thread_takes_a_writer_lock_leaves_it_free(monkeypatch):
    """A signal's exception can land just after the main thread acquired a writer's lock, before
    the with block that gives it back: held back until the lock is given back, it still comes,
    and the lock is free for the writer threads (else closing would wait on them forever)."""
    import threading

    from mre_graph.output import interrupts, writers

    class LandsInside(interrupts.ShieldedCondition):
        armed = False

        def __enter__(self):
            entered = super().__enter__()
            if self.armed and threading.current_thread() is threading.main_thread():
                self.armed = False
                interrupts.interrupt(KeyboardInterrupt())  # what the CLI's handler does, at the worst moment
            return entered

    monkeypatch.setattr(writers, "ShieldedCondition", LandsInside)
    writer = writers.FrameWriter(workers=2)
    writer._cv.armed = True
    with pytest.raises(KeyboardInterrupt):
        _ = writer.pending  # takes the lock
    taken = []

    def take():
        taken.append(writer._cv.acquire(timeout=5))
        if taken[-1]:
            writer._cv.release()
    other = threading.Thread(target=take)
    other.start()
    other.join()
    assert taken == [True]  # the writer threads can take it
    writer.close()  # and the threads stop
    assert not any(t.is_alive() for t in writer._threads)
    with pytest.raises(KeyboardInterrupt):  # outside a shielded section it comes at once
        interrupts.interrupt(KeyboardInterrupt())
