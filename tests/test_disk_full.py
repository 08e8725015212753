"""Writes that fail (disk full, file size limit) end in one line naming the file, exit 1, and
leave nothing partial: no half-written file, no half-filled --dump folder, earlier files kept.

The real CLI runs under a small RLIMIT_FSIZE (SIGXFSZ ignored): a write past the limit fails
with EFBIG ("File too large") as one on a full disk fails with ENOSPC."""
from __future__ import annotations

import os
import resource
import signal
import subprocess

import pytest

from helpers import assert_one_line_error, mre_command

# two texture outputs: the dump gets steps.png too (16x16: a dump EXR ~480 bytes, its PNG ~110,
# steps.png ~2000, contact_sheet.png ~2200, the main PNG ~280, the main EXR ~480)
PATCH = """\
mre: 1
settings: {size: [16, 16]}
nodes:
  pat: {type: Pattern, kind: checker}
  exp: {type: Exposure, stops: 1}
links:
  - pat.output -> exp.input
outputs:
  image: exp.output
  raw: pat.output
"""
ONE_OUTPUT = "mre: 1\nsettings: {size: [16, 16]}\nnodes: {pat: {type: Pattern, kind: checker}}\noutputs: {image: pat.output}\n"


@pytest.fixture
def limited(tmp_path):
    """Run `mre` in the test's folder with files limited to ``limit`` bytes."""
    def run(limit: int, *args: str) -> subprocess.CompletedProcess:
        def preexec():
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        return subprocess.run(mre_command() + [str(a) for a in args], cwd=tmp_path, env=dict(os.environ),
                              capture_output=True, text=True, timeout=300, preexec_fn=preexec)
    return run


def files(folder) -> set[str]:
    """Every file below ``folder`` (temporaries included), relative."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


@pytest.fixture
def patch(tmp_path):
    (tmp_path / "patch.yaml").write_text(PATCH)
    (tmp_path / "one.yaml").write_text(ONE_OUTPUT)
    return tmp_path


def test_main_png_that_cannot_be_written(limited, patch):
    (patch / "x.png").write_bytes(b"old")
    r = limited(200, "render", "patch.yaml", "-o", "x.png", "--size", "16x16")
    err = assert_one_line_error(r, "x.png: cannot write: File too large")
    assert err.count("\n") == 0
    assert files(patch) == {"patch.yaml", "one.yaml", "x.png"}
    assert (patch / "x.png").read_bytes() == b"old"


def test_exr_that_cannot_be_written(limited, patch):
    # the EXR library's last write fails silently: the file must be checked for completeness
    r = limited(400, "render", "patch.yaml", "-o", "x.exr", "--size", "16x16")
    err = assert_one_line_error(r, "x.exr: cannot write: File too large")
    assert err.count("\n") == 0
    assert files(patch) == {"patch.yaml", "one.yaml"}


def test_a_file_of_the_dump_that_cannot_be_written(limited, patch):
    r = limited(300, "render", "patch.yaml", "-o", "x.png", "--dump", "d", "--size", "16x16")
    err = assert_one_line_error(r, os.path.join("d", "000_pat.output.exr") + ": cannot write: File too large")
    assert err.count("\n") == 0
    assert files(patch) == {"patch.yaml", "one.yaml"}  # no dump folder, no main output
    assert not (patch / "d").exists()


def test_a_failed_dump_keeps_an_earlier_dump_as_it_was(limited, patch):
    (patch / "d").mkdir()
    (patch / "d" / "000_pat.output.png").write_bytes(b"old")
    r = limited(300, "render", "patch.yaml", "-o", "x.png", "--dump", "d", "--size", "16x16")
    assert_one_line_error(r, "cannot write: File too large")
    assert files(patch) == {"patch.yaml", "one.yaml", os.path.join("d", "000_pat.output.png")}
    assert (patch / "d" / "000_pat.output.png").read_bytes() == b"old"


def test_contact_sheet_that_cannot_be_written(limited, patch):
    r = limited(1000, "render", "one.yaml", "-o", "x.png", "--dump", os.path.join("deep", "d"),
                "--size", "16x16")
    err = assert_one_line_error(r, os.path.join("deep", "d", "contact_sheet.png") + ": cannot write: File too large")
    assert err.count("\n") == 0
    assert files(patch) == {"patch.yaml", "one.yaml"}  # the dump's EXR and PNG files are gone too
    assert not (patch / "deep").exists()  # and the folders it created


def test_steps_sheet_that_cannot_be_written(limited, patch):
    r = limited(1000, "render", "patch.yaml", "-o", "x.png", "--dump", "d", "--size", "16x16")
    assert_one_line_error(r, os.path.join("d", "steps.png") + ": cannot write: File too large")
    assert files(patch) == {"patch.yaml", "one.yaml"}


def test_the_dump_complete_and_the_main_output_failing(limited, patch):
    """A limit that the dump fits (and the main PNG does not, at 64x64): the main PNG's error."""
    r = limited(2600, "render", "one.yaml", "-o", "x.png", "--dump", "d", "--size", "64x64")
    if r.returncode == 0:
        pytest.skip("the main PNG fit the limit here")
    assert_one_line_error(r, "x.png: cannot write: File too large")
    assert not (patch / "x.png").exists()
    assert not {name for name in files(patch) if ".tmp" in name}


def test_schema_that_cannot_be_written(limited, patch):
    (patch / "s.json").write_text("old\n")
    r = limited(1000, "schema", "-o", "s.json")
    err = assert_one_line_error(r, "s.json: cannot write: File too large")
    assert err.count("\n") == 0
    assert files(patch) == {"patch.yaml", "one.yaml", "s.json"}
    assert (patch / "s.json").read_text() == "old\n"


def test_sequence_frame_that_cannot_be_written(limited, patch):
    r = limited(200, "render", "patch.yaml", "-o", "f.png", "--frames", "3", "--size", "16x16")
    assert_one_line_error(r, "f_0000.png: cannot write: File too large")
    assert files(patch) == {"patch.yaml", "one.yaml"}
