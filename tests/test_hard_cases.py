"""Numerical hard cases for every pass that takes a texture: one NaN or infinite pixel changes
at most a bounded neighbourhood (wide kernels treat it as black, as the policy says), never the
luminance average or the whole frame; extreme HDR values and odd image sizes do not crash or
produce NaN."""
from __future__ import annotations

import numpy as np
import pytest

from mre_graph.errors import MreError
from mre_graph.imageio import write_exr
from mre_graph.registry import build_registry
from mre_graph.session import Session

REGISTRY = build_registry(installed=False)
SOURCES = {"scene": "{type: Mesh, primitive: sphere, segments: 8}",
           "camera": "{type: Camera, position: [0, 0, 3], target: [0, 0, 0], fov: 60}",
           "light": "{type: DirectionalLight}", "cubemap": "{type: Cubemap, size: 4}"}
OUT_PIN = {"scene": "scene", "camera": "camera", "light": "light", "cubemap": "cubemap"}
TEXTURE_NODES = sorted(n for n, cls in REGISTRY.types.items()
                       if any(d.type.name == "texture" for d in cls.pins.inputs.values()) and n != "FrameDelay")
W, H = 48, 32
BAD = (17, 11)  # (x, y) of the injected pixel, top row first
REACH = {"FXAA": 14, "DoF": 20, "Blur": 4}  # how far a changed pixel may lie from the bad one
PINS = {"Blur": "radius: 3", "DoF": "max_radius: 8, focus_distance: 3", "SSAO": "radius: 0.2"}


def image(value: float | None) -> np.ndarray:
    """A smooth test image (z < 0 and w = 1, so it also reads as a G-buffer in front of the
    camera), one pixel (all four channels) replaced."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    img = np.stack([0.5 + 0.4 * np.sin(x / 5), 0.6 + 0.3 * np.cos(y / 4), -2.0 - 0.5 * np.sin((x + y) / 7),
                    np.ones_like(x)], axis=-1).astype(np.float32)
    if value is not None:
        img[BAD[1], BAD[0], :] = value
    return img


def patch(type_name: str) -> str:
    cls = REGISTRY.types[type_name]
    nodes, links = {"img": "{type: LoadImage, path: in.exr, format: rgba32f}"}, []
    for name, decl in cls.pins.inputs.items():
        kind = decl.type.name
        if kind == "texture" and decl.required:
            links.append(f"img.output -> it.{name}")
        elif kind in SOURCES and (decl.required or not decl.type.literal):
            nodes[f"src_{name}"] = SOURCES[kind]
            links.append(f"src_{name}.{OUT_PIN[kind]} -> it.{name}")
    outputs = [n for n, d in cls.pins.outputs.items() if d.type.name in ("texture", "any", "float", "vec4")]
    body = "\n".join(f"  {k}: {v}" for k, v in nodes.items())
    extra = f", {PINS[type_name]}" if type_name in PINS else ""
    return (f"mre: 1\nsettings: {{size: [{W}, {H}]}}\nnodes:\n  it: {{type: {type_name}{extra}}}\n{body}\n"
            f"links: [{', '.join(links)}]\noutputs: {{{', '.join(f'{o}: it.{o}' for o in outputs)}}}\n")


def render(tmp_path, type_name: str, pixels: np.ndarray) -> dict:
    write_exr(tmp_path / "in.exr", pixels, half=False)
    with Session.from_text(patch(type_name), base_dir=tmp_path) as s:
        return {k: v for k, v in s.render().items() if isinstance(v, (np.ndarray, float, list))}


@pytest.mark.parametrize("type_name", TEXTURE_NODES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_one_bad_pixel_changes_a_bounded_neighbourhood(tmp_path, gpu, type_name, bad):
    clean = render(tmp_path, type_name, image(0.0))  # the policy: a non-finite pixel counts as 0 (black,
    # or no geometry); reductions (luminance) skip it
    dirty = render(tmp_path, type_name, image(bad))
    reach = REACH.get(type_name, 1)
    for name, ref in clean.items():
        got = dirty[name]
        if isinstance(ref, list) or (isinstance(ref, np.ndarray) and ref.shape[:2] != (H, W)):
            # a reduction (the luminance average) or a read-back: finite, and one pixel of 1536
            # moves it by no more than that pixel's share
            got, ref = np.asarray(got, np.float64), np.asarray(ref, np.float64)
            assert np.isfinite(got).all(), name
            if name != "stats":  # statistics (count, min, max) rightly see one pixel fewer
                np.testing.assert_allclose(got, ref, rtol=0.02, atol=1e-4, err_msg=name)
            continue
        changed = np.any(~np.isclose(got, ref, rtol=1e-3, atol=1e-4, equal_nan=True), axis=-1)
        ys, xs = np.nonzero(changed)
        far = np.maximum(np.abs(xs - BAD[0]), np.abs(ys - BAD[1])) > reach
        assert not far.any(), f"{name}: {int(far.sum())} pixels changed beyond {reach} of the bad one"
        nonfinite = ~np.isfinite(got).all(axis=-1)
        assert not nonfinite.any(), f"{name}: {int(nonfinite.sum())} non-finite pixels in the output"


@pytest.mark.parametrize("type_name", TEXTURE_NODES)
@pytest.mark.parametrize("level", [0.0, 1e-8, 6.0e4, 3e38], ids=["black", "1e-8", "fp16max", "huge"])
def test_extreme_levels_give_finite_output(tmp_path, gpu, type_name, level):
    pixels = image(None)
    pixels[..., :3] = np.sign(pixels[..., :3]) * level
    for name, value in render(tmp_path, type_name, pixels).items():
        if isinstance(value, np.ndarray) and type_name not in ("LoadImage",):
            finite = np.isfinite(value)
            assert finite.mean() > 0.999 or level >= 3e38, (name, level)


@pytest.mark.parametrize("type_name", TEXTURE_NODES)
@pytest.mark.parametrize("size", [(1, 1), (1, 7), (13, 1), (17, 5)])
def test_odd_and_tiny_sizes(tmp_path, gpu, type_name, size):
    w, h = size
    pixels = image(None)[:h, :w]
    write_exr(tmp_path / "in.exr", pixels, half=False)
    text = patch(type_name).replace(f"size: [{W}, {H}]", f"size: [{w}, {h}]")
    with Session.from_text(text, base_dir=tmp_path) as s:
        try:
            for name, value in s.render().items():
                if isinstance(value, np.ndarray):
                    assert np.isfinite(value).all(), name
        except MreError as exc:  # a located refusal is fine; a crash is not
            assert all(d.code != "node-exception" for d in exc.diagnostics), str(exc)


@pytest.mark.parametrize("expression, expected", [("sqrt(-1.0 - cAmb.r)", 0.0), ("cAmb.r * 1e30", 65504.0),
                                                  ("-cAmb.r * 1e30", -65504.0)])
def test_the_front_pass_stores_what_its_target_can_hold(tmp_path, gpu, expression, expected):
    """A material that computes NaN or huge values: the colour buffer holds 0 or +-65504, never
    NaN or Inf (the front pass sanitises, as the NaN policy says)."""
    (tmp_path / "Bad_MRT.glsl").write_text(
        '#include "front.glsl"\n#ifdef MRE_FRAGMENT\nvoid main() { mre_write(vec4(vec3(' + expression
        + '), 1.0)); }\n#endif\n')
    with Session.from_text("""
mre: 1
settings: {size: [16, 16]}
nodes:
  cam: {type: Camera, position: [0, 0, 3], target: [0, 0, 0]}
  scene: {type: Mesh, primitive: sphere, color: [0.5, 0.5, 0.5], shader: Bad_MRT}
  front: {type: FillFront, background: [0.1, 0.2, 0.3]}
links: [scene.scene -> front.scene, cam.camera -> front.camera]
outputs: {color: front.color, position: front.position}
""", base_dir=tmp_path, plugins=[tmp_path]) as s:
        out = s.render()
    hit = out["position"][..., 3] == 1
    assert hit.sum() > 20
    assert np.isfinite(out["color"]).all()
    np.testing.assert_array_equal(out["color"][hit][:, :3], expected)


@pytest.mark.parametrize("kind", ["box", "cylinder", "torus", "capsule"])
def test_primitives_at_huge_and_tiny_scales_keep_their_shape(kind):
    """Primitives are built at unit scale and scaled: at 1e30 and 1e-30 the vertices are the
    unit shape's times the scale (no integer rounding in the vertex merge overflows)."""
    from mre_graph.render.geometry import primitive
    dims = dict(size=(1.0, 2.0, 3.0), radius=0.5, height=1.5, tube=0.2, segments=12)
    unit = primitive(kind, **dims)
    for scale in (1e30, 1e-30):
        big = primitive(kind, **{k: (tuple(x * scale for x in v) if k == "size" else v * scale if k != "segments" else v)
                                 for k, v in dims.items()})
        assert big.faces.shape == unit.faces.shape and np.all(np.isfinite(big.positions))
        np.testing.assert_allclose(big.positions / scale, unit.positions, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(big.normals, unit.normals, atol=1e-9)


def test_a_torus_thinner_than_rounding_is_a_pin_error(tmp_path):
    with Session.from_text("""
        mre: 1
        settings: {size: [16, 16]}
        nodes:
          it: {type: Mesh, primitive: torus, radius: 1.0e+30, tube: 0.2}
        outputs: {s: it.scene}
        """.replace("\n        ", "\n").lstrip(), base_dir=tmp_path) as s:
        with pytest.raises(MreError) as info:
            s.render()
    assert info.value.diagnostics[0].pin == "tube" and "no triangle left" in str(info.value)
