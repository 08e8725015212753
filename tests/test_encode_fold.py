"""A node's last pass folded into the 8-bit encode (FXAA's, ToneMap's): the same pixels as the
pass run on its own, one pass less; the deferred pass runs first for any other reader. Folding
applies where passes run as compute shaders (``pass_mode="compute"``, as on data-centre GPUs)."""
from __future__ import annotations

import numpy as np
import pytest

from mre_graph.frames import FramePipeline

PATCH = """
mre: 1
settings: {size: [72, 40]}
nodes:
  cam: {type: Camera, position: [2.2, 1.6, 3.4], target: [0, 0.5, 0], fov: 45}
  scene:
    type: Scene
    objects:
      - {primitive: box, size: [1.6, 0.4, 1.6], color: [0.8, 0.3, 0.2]}
      - {primitive: sphere, radius: 0.6, translate: [0.2, 1.0, 0], color: [0.3, 0.6, 0.9]}
  sun: {type: DirectionalLight}
  front: {type: FillFront, background: BACKGROUND}
  tone: {type: ToneMap, ev: 0.5}
  aa: {type: FXAA}
links: [scene.scene -> front.scene, cam.camera -> front.camera, sun.light -> front.light,
        front.color -> tone.input, tone.output -> aa.input]
outputs: {image: aa.output, tone: tone.output, color: front.color}
"""


@pytest.fixture
def open_text(open_text):
    """Sessions with compute passes, where folding applies."""
    return lambda text, **kwargs: open_text(text, **{"pass_mode": "compute", **kwargs})


def encoded(session, outputs, fold, frames=(0,)):
    with FramePipeline(session, outputs, read="8bit", fold=fold) as pipeline:
        results = list(pipeline.run(frames))
    return [r.images for r in results], [r.stats.notes for r in results]


@pytest.mark.parametrize("background", ["[0.4, 0.5, 0.7]", "[0, 0, 0, 0]"])
def test_folded_fxaa_gives_the_bytes_of_the_pass_on_its_own(open_text, background):
    """Folded, FXAA's result is quantised straight from float32 instead of from the half-float
    texture the pass writes: a byte may differ by one step where the half rounding crossed a
    quantisation boundary, nowhere more. The opaque frame drops its alpha, the matte keeps it."""
    text = PATCH.replace("BACKGROUND", background)
    folded, notes = encoded(open_text(text), ["image"], fold=True, frames=[0, 1])
    plain, plain_notes = encoded(open_text(text), ["image"], fold=False, frames=[0, 1])
    assert notes[0]["aa"] == {"encode": "pass folded into the 8-bit encode"}
    assert "aa" not in notes[1]  # nothing changed: FXAA did not run again, its deferred pass encoded again
    assert all("aa" not in n and "tone" not in n for n in plain_notes)
    for a, b in zip(folded, plain):
        a, b = a["image"][0].pixels.astype(int), b["image"][0].pixels.astype(int)
        assert a.shape == b.shape == (40, 72, 3 if background.count(",") == 2 else 4)
        assert np.abs(a - b).max() <= 1 and (a != b).mean() < 0.01


def test_only_a_node_nothing_else_reads_is_folded(open_text):
    """ToneMap feeds FXAA: asked for both, only FXAA folds; ToneMap alone as the output folds."""
    text = PATCH.replace("BACKGROUND", "[0.4, 0.5, 0.7]")
    _, notes = encoded(open_text(text), ["image", "tone"], fold=True)
    assert "encode" in notes[0]["aa"] and "tone" not in notes[0]
    images, notes = encoded(open_text(text), ["tone"], fold=True)
    plain, _ = encoded(open_text(text), ["tone"], fold=False)
    assert "encode" in notes[0]["tone"]
    a, b = images[0]["tone"][0].pixels.astype(int), plain[0]["tone"][0].pixels.astype(int)
    assert np.abs(a - b).max() <= 1


def test_a_deferred_pass_runs_before_any_other_reader(open_text):
    """The folded frame leaves FXAA's output cached with its pass still deferred; a float read of
    it afterwards (nothing changed: nothing re-runs) runs the pass first and gets what an unfolded
    session renders, bit for bit."""
    text = PATCH.replace("BACKGROUND", "[0.4, 0.5, 0.7]")
    s = open_text(text)
    encoded(s, ["image"], fold=True)
    texture = s.value("aa.output")[0]
    assert texture.pending is not None
    later = s.render("image")
    assert texture.pending is None
    fresh = open_text(text).render("image")
    np.testing.assert_array_equal(later, fresh)


@pytest.mark.parametrize("kwargs", [{"profile": True}, {"pass_mode": "fragment"}])
def test_profiled_sessions_and_fragment_passes_do_not_fold(open_text, kwargs):
    """Per-node timings stay each node's own: profiling turns folding off. Fragment passes are not
    moved into the compute encode (a change of stage, measured slower on llvmpipe)."""
    s = open_text(PATCH.replace("BACKGROUND", "[0.4, 0.5, 0.7]"), **kwargs)
    _, notes = encoded(s, ["image"], fold=True)
    assert "aa" not in notes[0]
