"""Every help patch shows its node at a glance: `mre render HELP.yaml -o X.png` writes one
picture (a sequence is something the user asks for with --frames), and that first frame is
neither mostly clipped (black or white) nor flat."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from helpers import run_cli_here
from mre_graph.resources import resource_dir

HELP = resource_dir("patches") / "help"
PATCHES = sorted(p.stem for p in HELP.glob("*.yaml"))
MAX_CLIPPED = 0.20   # fraction of pixels at 0 or saturated in all channels
MIN_STD = 0.02       # luminance std of the 8-bit picture, in [0, 1]


def test_there_are_help_patches():
    assert len(PATCHES) > 30


@pytest.mark.parametrize("name", PATCHES)
def test_help_patch_renders_one_readable_picture(tmp_path, name):
    r = run_cli_here("render", HELP / f"{name}.yaml", "-o", "x.png", "--size", "96x54", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == "", r.stderr
    written = sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".png")
    assert written == ["x.png"], f"{name}.yaml writes {len(written)} files for -o x.png: {written[:4]}"
    image = np.asarray(Image.open(tmp_path / "x.png").convert("RGB")).astype(np.float64)
    assert image.size > 0
    clipped = np.mean(np.all(image <= 1, axis=-1) | np.all(image >= 254, axis=-1))
    assert clipped < MAX_CLIPPED, f"{name}.yaml: {clipped:.0%} of the first frame is clipped"
    luminance = (image @ [0.2126, 0.7152, 0.0722]) / 255
    assert luminance.std() > MIN_STD, f"{name}.yaml: the first frame is flat (std {luminance.std():.4f})"
