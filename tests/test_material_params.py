"""A material shader's own uniforms as pins: parsed from the GLSL declarations, a node type per
shader, the values drawn (both rasters, object by object beside batched objects), and checked
by ``mre validate`` and listed by ``mre nodes``."""
from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from mre_graph.errors import MreError
from mre_graph.imageio import srgb_to_linear, write_png8
from mre_graph.materials import contract_uniforms, shader_params
from mre_graph.registry import build_registry
from mre_graph.session import Session

# The tests' own material: every kind of parameter, the colour a closed form of them.
PARAM_SHADER = """\
// Param (MRT): a test material whose colour is a closed form of its parameters.
#include "front.glsl"

uniform float gain = 0.5;                  // 0..4: multiplies the colour
uniform vec3 tint = vec3(1.0, 0.5, 0.25);  // colour: the colour in mode 0
uniform int mode;                          // 0..2: 0 tint, 1 texture A, 2 texture B
uniform bool flip;                         // swaps red and blue
uniform vec2 offset = vec2(0.1, 0.2);      // added to red and green
uniform mat3 mixer = mat3(1.0);            // applied to the colour
uniform sampler2D texA;                    // a colour texture
uniform sampler2D texB;                    // linear: a data texture
uniform float weights[4];                  // an array: not a pin
/* uniform float hidden; a commented-out declaration is not a pin */

#ifdef MRE_FRAGMENT
void main() {
    vec3 c = mode == 1 ? textureLod(texA, TexCd, 0.0).rgb : mode == 2 ? textureLod(texB, TexCd, 0.0).rgb : tint;
    c = mixer * c;
    c.rg += offset;
    if (flip) c = c.bgr;
    mre_write(vec4(c * gain + weights[0] * 0.0, 1.0));
}
#endif
"""
VSM_VARIANT = '#define MRE_SHADOW 1\n#include "Param_MRT.glsl"\n'
PLAIN_SHADER = '#include "front.glsl"\n#ifdef MRE_FRAGMENT\nvoid main() { mre_write(cAmb); }\n#endif\n'
TEXEL_A, TEXEL_B = (200, 100, 50), (30, 160, 240)


@pytest.fixture
def plugin(tmp_path):
    """A plugin folder with the material shaders, and the two solid textures beside the patch."""
    folder = tmp_path / "materials"
    folder.mkdir()
    (folder / "Param_MRT.glsl").write_text(PARAM_SHADER)
    (folder / "Param_MRT_VSM.glsl").write_text(VSM_VARIANT)
    (folder / "Plain_MRT.glsl").write_text(PLAIN_SHADER)
    for name, texel in (("a.png", TEXEL_A), ("b.png", TEXEL_B)):
        write_png8(tmp_path / name, np.broadcast_to(np.array(texel, np.uint8), (4, 4, 3)).copy())
    return folder


def test_declarations_become_typed_pins():
    found = shader_params(PARAM_SHADER.splitlines(), contract_uniforms())
    params = {p.name: p for p in found.params}
    assert list(params) == ["gain", "tint", "mode", "flip", "offset", "mixer", "texA", "texB"]
    assert {n: p.pin_type for n, p in params.items()} == {
        "gain": "float", "tint": "color", "mode": "int", "flip": "bool", "offset": "vec2", "mixer": "mat3",
        "texA": "path", "texB": "path"}
    assert (params["gain"].default, params["gain"].min, params["gain"].max) == (0.5, 0.0, 4.0)
    assert (params["mode"].default, params["mode"].min, params["mode"].max) == (0, 0, 2)
    assert params["tint"].default == (1.0, 0.5, 0.25) and params["offset"].default == (0.1, 0.2)
    assert params["mixer"].default == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert params["flip"].default is False and params["texA"].default is None
    assert params["texA"].srgb and not params["texB"].srgb
    assert params["gain"].doc == "multiplies the colour" and params["flip"].doc == "swaps red and blue"
    assert found.skipped == ("weights (array)",)
    # the contract's uniforms are the engine's, never a material's pins
    assert not shader_params(["uniform vec4 cAmb;", "uniform mat4 tV;", "uniform sampler2D tex0;"],
                             contract_uniforms()).params


def test_unsigned_integers_start_at_zero_and_defaults_lie_in_the_range():
    found = {p.name: p for p in shader_params(["uniform uint n = 3;", "uniform uint m;",
                                               "uniform float g = 9.0; // 0..4: clamped into its range"],
                                              frozenset()).params}
    assert (found["n"].default, found["n"].min, found["n"].max) == (3, 0, None)
    assert (found["m"].default, found["m"].min) == (0, 0)
    assert (found["g"].default, found["g"].min, found["g"].max) == (4.0, 0.0, 4.0)


def test_matrix_initialisers_are_read_column_by_column():
    found = shader_params(["uniform mat2 m = mat2(1.0, 2.0, 3.0, 4.0);"], frozenset())
    assert found.params[0].default == [[1.0, 3.0], [2.0, 4.0]]  # GLSL's columns are the written rows' columns


def test_a_node_type_per_material_shader_that_declares_parameters(plugin):
    registry = build_registry([plugin], installed=False)
    param = registry.get("Param_MRT")
    assert param is not None and param.category == "Material" and param.plugin == "materials/"
    assert list(param.pins.inputs) == ["gain", "tint", "mode", "flip", "offset", "mixer", "texA", "texB"]
    assert list(param.pins.outputs) == ["material"]
    assert "Param (MRT): a test material" in param.doc() and "weights (array)" in param.doc()
    variant = registry.get("Param_MRT_VSM")  # a variant that includes it has the same parameters
    assert variant is not None and list(variant.pins.inputs) == list(param.pins.inputs)
    assert registry.get("Plain_MRT") is None  # no parameters of its own: no node type
    assert all(registry.get(n) is None for n in ("PhongDirectional_MRT", "Constant_MRT"))  # nor the built-ins


def _patch(raster: str) -> str:
    """Three planes seen from above: material A (mode 0, every value set), material B (texture A
    or B), and a plain Constant object drawn in a batch beside them."""
    return textwrap.dedent(f"""\
        mre: 1
        settings: {{size: [96, 32]}}
        nodes:
          cam: {{type: Camera, position: [0, 10, 0.0001], target: [0, 0, 0], fov: 10.3}}
          matA: {{type: Param_MRT, gain: 1.5, tint: [0.2, 0.4, 0.6], offset: [0.05, 0.0],
                  mixer: [[0, 1, 0], [1, 0, 0], [0, 0, 1]], flip: true}}
          matB: {{type: Param_MRT, mode: 1, texA: a.png, texB: b.png, gain: 1.0, offset: [0, 0]}}
          left: {{type: Mesh, primitive: plane, size: [1.6, 0, 1.6], translate: [-1.7, 0, 0]}}
          middle: {{type: Mesh, primitive: plane, size: [1.6, 0, 1.6]}}
          right: {{type: Mesh, primitive: plane, size: [1.6, 0, 1.6], translate: [1.7, 0, 0], color: [0.3, 0.3, 0.9]}}
          group: {{type: Group}}
          front: {{type: FillFront, shader: Constant_MRT, raster: {raster}, background: [0, 0, 0, 1]}}
        links:
          - matA.material -> left.material
          - matB.material -> middle.material
          - left.scene -> group.input1
          - middle.scene -> group.input2
          - right.scene -> group.input3
          - group.scene -> front.scene
          - cam.camera -> front.camera
        outputs: {{color: front.color}}
        """)


def _expected_a() -> np.ndarray:
    c = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]], np.float64) @ np.array([0.2, 0.4, 0.6])
    c[:2] += [0.05, 0.0]
    return c[::-1] * 1.5


@pytest.mark.parametrize("raster", ["hardware", "compute"])
def test_parameters_reach_the_shader_object_by_object(plugin, tmp_path, gpu, raster, sessions):
    path = tmp_path / "patch.yaml"
    path.write_text(_patch(raster))
    session = sessions.open(path, plugins=[plugin])
    color = session.render("color")[..., :3].astype(np.float64)
    centres = {name: color[16, x] for name, x in (("left", 18), ("middle", 48), ("right", 78))}
    # fp16 storage of the colour buffer: 2^-11 relative. Texture A is decoded from sRGB by the
    # sampler, whose curve is a fit, not the exact formula: llvmpipe's measured 7.4e-4 off at 100/255
    np.testing.assert_allclose(centres["left"], _expected_a(), rtol=2e-3)
    np.testing.assert_allclose(centres["middle"], [srgb_to_linear(v / 255.0) for v in TEXEL_A], rtol=2e-3, atol=1e-3)
    np.testing.assert_allclose(centres["right"], [0.3, 0.3, 0.9], rtol=2e-3)  # the batched object is as before

    session.set("matB.mode", 2)  # the linear texture: its bytes as they are
    np.testing.assert_allclose(session.render("color")[16, 48, :3], [v / 255.0 for v in TEXEL_B], rtol=2e-3)
    path.write_text(_patch(raster).replace("mode: 1, texA: a.png, texB: b.png", "mode: 2, texA: a.png"))
    unset = sessions.open(path, plugins=[plugin])  # texture B unset: white, not another texture's unit
    np.testing.assert_allclose(unset.render("color")[16, 48, :3], [1.0, 1.0, 1.0], rtol=2e-3)


def test_defaults_are_the_declarations_initialisers(plugin, tmp_path, gpu, sessions):
    text = _patch("hardware").replace(
        "matA: {type: Param_MRT, gain: 1.5, tint: [0.2, 0.4, 0.6], offset: [0.05, 0.0],\n"
        "          mixer: [[0, 1, 0], [1, 0, 0], [0, 0, 1]], flip: true}", "matA: {type: Param_MRT}")
    path = tmp_path / "patch.yaml"
    path.write_text(text)
    color = sessions.open(path, plugins=[plugin]).render("color")
    np.testing.assert_allclose(color[16, 18, :3], (np.array([1.0, 0.5, 0.25]) + [0.1, 0.2, 0.0]) * 0.5, rtol=2e-3)


def test_bad_values_are_refused_naming_the_pin(plugin, tmp_path, mre):
    path = tmp_path / "patch.yaml"
    path.write_text(_patch("hardware").replace("gain: 1.5", "gain: 9"))
    result = mre("validate", path, "--plugins", plugin)
    assert result.returncode == 1
    assert "patch.yaml:5:" in result.stderr + result.stdout and "gain" in result.stderr + result.stdout
    assert "[0.0, 4.0]" in result.stderr + result.stdout
    path.write_text(_patch("hardware").replace("gain: 1.5", "gian: 1.5"))
    result = mre("validate", path, "--plugins", plugin)
    assert result.returncode == 1 and "did you mean 'gain'" in result.stderr + result.stdout
    path.write_text(_patch("hardware").replace("texA: a.png", "texA: missing.png"))
    result = mre("validate", path, "--plugins", plugin)
    assert result.returncode == 1 and "missing.png" in result.stderr + result.stdout


def test_a_material_link_only_takes_a_material(plugin, tmp_path, gpu):
    text = _patch("hardware").replace("- matA.material -> left.material", "- cam.camera -> left.material")
    with pytest.raises(MreError, match="camera"):
        Session.from_text(text, base_dir=tmp_path, plugins=[plugin]).close()


def test_mre_nodes_lists_the_parameters(plugin, mre):
    result = mre("nodes", "Param_MRT", "--plugins", plugin, "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    pins = {p["name"]: p for p in info["inputs"]}
    assert info["category"] == "Material" and pins["gain"]["min"] == 0.0 and pins["gain"]["max"] == 4.0
    assert pins["tint"]["type"] == "color" and "swaps red and blue" in pins["flip"]["doc"]
    listing = mre("nodes", "--plugins", plugin)
    assert "Material:" in listing.stdout and "[plugin materials/] Param (MRT)" in listing.stdout


def test_the_live_editor_offers_and_writes_the_parameters(plugin, tmp_path):
    from mre_graph.live.editor import Editor

    path = tmp_path / "patch.yaml"
    path.write_text(_patch("hardware"))
    editor = Editor(path, plugins=[plugin])
    offered = {t["type"]: t for t in editor.types()["types"]}
    assert "material" in {o["type"] for o in offered["Param_MRT"]["outputs"]}
    controls = {p["name"]: p for n in editor.pins()["nodes"] if n["id"] == "matA" for p in n["pins"]}
    assert (controls["gain"]["value"], controls["gain"]["min"], controls["gain"]["max"]) == (1.5, 0.0, 4.0)
    before = path.read_text()
    editor.set_pin("matA", "gain", 2.25, base=None)
    assert path.read_text() == before.replace("gain: 1.5", "gain: 2.25")  # that value's text alone
    with pytest.raises(MreError, match=r"in \[0.0, 4.0\]"):
        editor.set_pin("matA", "gain", 7, base=None)
    assert path.read_text() == before.replace("gain: 1.5", "gain: 2.25")  # refused: the file untouched
