"""The first picture a newcomer renders shows every pass of the pipeline."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mre_graph.imageio import png_pixels
from mre_graph.session import Session

PATCH = Path(__file__).resolve().parents[1] / "patches" / "mre.yaml"
SIZE = (320, 180)
# each pass of patches/mre.yaml switched off by its own pins; measured at 320x180, the share of
# pixels that then change by 4 levels or more (of 255) in the final 8-bit image is in the comment
PASSES = {
    "shadows": {"front.shadow_strength": 0.0},                         # 96 %
    "ssao": {"gi.intensity": 0.0},                                     # 9 %
    "cube-map light": {"gi.diffuse": [0, 0, 0], "gi.specular": 0.0},   # 99 %
    "fog": {"fog_density.value": 0.0},                                 # 82 %
    "sun in the fog": {"fog.sun_strength": 0.0},                       # 9 %
    "depth of field": {"dof.max_radius": 0.0},                         # 10 %
    "glare": {"bloom.value": 0.0, "glare.streak_intensity": 0.0},      # 19 %
    "adaptation": {"tonemap.auto_exposure": False},                   # 100 %
    "colour correction": {"tonemap.saturation": 1.0, "tonemap.contrast": 1.0},  # 80 %
    "vignette": {"vignette.value": 0.0},                               # 32 %
    "fxaa": {"fxaa.edge_threshold": 1.0, "fxaa.edge_threshold_min": 1.0},  # 2 %: edges only
}


def final_image(pins: dict) -> np.ndarray:
    with Session.open(PATCH, size=SIZE) as s:
        for target, value in pins.items():
            s.set(target, value)
        image = s.images("image")["image"][0]
        return png_pixels(image.pixels, image.encoding, dither=False).astype(np.int16)


@pytest.fixture(scope="module")
def default_image(gpu):
    return final_image({})


@pytest.mark.parametrize("name", list(PASSES))
def test_switching_a_pass_off_changes_the_picture(default_image, name):
    changed = np.abs(final_image(PASSES[name]) - default_image).max(axis=-1) >= 4
    assert changed.mean() >= (0.01 if name == "fxaa" else 0.03), f"{name}: {changed.mean():.2%} of pixels changed"
