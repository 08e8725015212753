"""The example notebook runs, cell by cell, and what its cells display is a picture."""
from __future__ import annotations

import ast
import io
import json
import os
from pathlib import Path

import numpy as np
from PIL import Image as PILImage

from mre_graph.image import Image
from mre_graph.session import Session

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_notebook(path: Path) -> list:
    """Execute the code cells in one namespace, in the notebook's folder, as a kernel does; return
    the PNG that each cell's last expression shows, taken when the cell runs (None where the cell
    ends in a statement or shows no picture)."""
    shown, namespace = [], {"__name__": "__main__"}
    cwd = os.getcwd()
    os.chdir(path.parent)
    try:
        for cell in json.loads(path.read_text())["cells"]:
            if cell["cell_type"] != "code":
                continue
            tree = ast.parse("".join(cell["source"]), filename=f"{path.name} cell")
            last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
            exec(compile(tree, path.name, "exec"), namespace)
            value = eval(compile(ast.Expression(last.value), path.name, "eval"), namespace) if last else None
            shown.append((type(value), png(value)) if hasattr(value, "_repr_png_") else None)
    finally:
        os.chdir(cwd)
    return shown


def png(obj) -> np.ndarray:
    return np.asarray(PILImage.open(io.BytesIO(obj._repr_png_())))


def test_example_notebook_runs_and_shows_images(gpu):
    pictures = [shown for shown in run_notebook(EXAMPLES / "notebook.ipynb") if shown is not None]
    assert [kind for kind, _ in pictures] == [Session, Image]
    first, ao = pictures[0][1], pictures[1][1]
    assert first.shape == (270, 480, 3) and ao.shape == (270, 480, 3)
    assert first.std() > 10 and ao.min() < ao.max()  # a scene, and AO that varies


def test_images_show_as_the_live_view_does(tmp_path, gpu, sessions):
    """An Image's picture is the live page's view of it: colour as its PNG, data remapped, NaN magenta;
    asking for a missing slice or a value output is a clear error."""
    from mre_graph.view import display_view
    s = sessions.text("""
mre: 1
settings: {size: [32, 16]}
nodes:
  p: {type: Pattern, kind: checker}
  v: {type: Math, op: add, a: 1, b: 2}
outputs: {image: p.output, value: v.output}
""", base_dir=tmp_path)
    image = s.image()
    assert np.array_equal(png(image), display_view(image.pixels, image.encoding))
    assert np.array_equal(png(s), png(image))
    for bad, words in ((lambda: s.image("value"), "not a texture"), (lambda: s.image(index=3), "slice")):
        try:
            bad()
        except Exception as exc:  # noqa: BLE001  (the message is what is checked)
            assert words in str(exc)
        else:
            raise AssertionError("no error")
    nan = Image(np.full((2, 3, 3), np.nan, np.float32), "linear", "rgba16f")
    assert np.all(png(nan) == [255, 0, 255])
    s.close()  # the behaviour under test: a closed session refuses to render (the fixture closes it too)
    try:
        s.render()
    except Exception as exc:  # noqa: BLE001
        assert "closed" in str(exc) and type(exc).__name__ == "MreError"
    else:
        raise AssertionError("rendering a closed session worked")
