"""Large patches (a Scene of 5000 inline objects, about 325k lines) validate through the CLI, and
an error deep inside one still names file:line:column, node, pin and key. Speed is measured by
benchmarks/bench_validate.py, not here."""
from __future__ import annotations

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

from helpers import mre_command

ROOT = Path(__file__).resolve().parents[1]
OBJECTS, BAD = 5000, 4321


def _bench():
    spec = importlib.util.spec_from_file_location("mre_bench_validate", ROOT / "benchmarks" / "bench_validate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


BENCH = _bench()


def _validate(path: Path) -> dict:
    result = subprocess.run(mre_command() + ["validate", "--json", str(path)], capture_output=True, text=True,
                            timeout=300)
    assert "Traceback" not in result.stderr, result.stderr
    return json.loads(result.stdout)


def test_large_patch_validates(tmp_path):
    text = BENCH.large_patch(OBJECTS)
    assert text.count("\n") > 300_000
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    report = _validate(path)
    assert report["ok"], report["problems"][:3]
    assert report["nodes"] == 4


@pytest.mark.parametrize("key, bad, column, needle", [
    ("radius", "radius: -2", 19, "'radius': expected a finite number >= 1e-06, got -2"),  # the value
    ("cull", "clul: back", 17, "unknown object key 'clul'"),  # a misspelt key (located at its value)
    ("segments", "segments: many", 21, "'segments': expected an integer"),
])
def test_error_in_object_4321_is_located(tmp_path, key, bad, column, needle):
    lines = BENCH.large_patch(OBJECTS).split("\n")
    first = lines.index(f"        - name: obj{BAD}")  # 0-based: the entry's first line
    entry = BENCH.object_lines(BAD)
    offset = next(i for i, line in enumerate(entry) if line.strip().startswith(key + ":"))
    lines[first + offset] = " " * 10 + bad
    path = tmp_path / "scene.yaml"
    path.write_text("\n".join(lines))
    report = _validate(path)
    assert not report["ok"]
    assert len(report["problems"]) == 1, report["problems"]
    problem = report["problems"][0]
    assert needle in problem["message"], problem
    assert (problem["file"], problem["line"], problem["column"]) == (str(path), first + offset + 1, column), problem
    assert (problem["node"], problem["pin"], problem["code"]) == ("scene", "objects", "bad-value"), problem
    # the line is inside entry 4321 (objects are one after another, each the same length)
    assert (problem["line"] - (lines.index("        - name: obj0") + 1)) // len(entry) == BAD
