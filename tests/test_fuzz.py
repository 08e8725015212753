"""Fuzzing (hypothesis): the patch loader on random and hostile documents, and every node type
with links into each pin, extreme values, and spreads on each pin, at tiny sizes.

The invariant everywhere: a patch either renders, or fails with MreError whose problems are
each one sanitised line naming a location — never another exception, never an internal error
of a node. CI runs a short profile; ``pytest -m fuzz`` runs the long one
(``MRE_FUZZ_EXAMPLES`` sets the count).
"""
from __future__ import annotations

import math
import os
import textwrap

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mre_graph.errors import MreError
from mre_graph.graph import build_graph
from mre_graph.patch import load_patch_text
from mre_graph.registry import build_registry
from mre_graph.session import Session

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")  # numpy warnings leaking = a defect
REGISTRY = build_registry()
SHORT = int(os.environ.get("MRE_FUZZ_EXAMPLES", "30"))
LONG = SHORT * 40
SETTINGS = dict(deadline=None, suppress_health_check=list(HealthCheck), derandomize=False)

# -- documents ------------------------------------------------------------------------------------
TAGS = ["", "!!int ", "!!float ", "!!bool ", "!!str ", "!!null ", "!!timestamp ", "!!binary ", "!!python/tuple ",
        "!local ", "!!set ", "!!map ", "!!seq "]
SCALARS = st.one_of(
    st.integers(-2 ** 70, 2 ** 70).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["true", "no", "~", ".nan", "-.inf", "0x1f", "1_000", "''", "'#ff0000'", "[]", "{}"]),
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12).map(repr))


def _scalar(draw) -> str:
    return draw(st.sampled_from(TAGS)) + draw(SCALARS)


@st.composite
def values(draw, depth=0):
    kind = draw(st.integers(0, 4 if depth < 4 else 1))
    if kind <= 1:
        return _scalar(draw)
    items = [draw(values(depth + 1)) for _ in range(draw(st.integers(0, 3)))]
    if kind == 2:
        return "[" + ", ".join(items) + "]"
    keys = draw(st.lists(st.sampled_from(["type", "value", "a", "b", "op", "kind", "stops", "x", "<<", "&k x",
                                          "!!binary aGk=", "[1]"]), max_size=len(items), min_size=len(items)))
    return "{" + ", ".join(f"{k}: {v}" for k, v in zip(keys, items)) + "}"


@st.composite
def documents(draw):
    types = st.sampled_from(sorted(REGISTRY.types) + ["Nope", "modules/x.yaml", "VSMShadow"])
    nodes = []
    for i in range(draw(st.integers(0, 4))):
        pins = ", ".join(f"{k}: {draw(values())}" for k in draw(st.lists(st.sampled_from(
            ["value", "a", "b", "op", "stops", "kind", "size", "radius", "period", "path", "seed", "color_a"]),
            max_size=3, unique=True)))
        nodes.append(f"  n{i}: {{type: {draw(types)}{', ' + pins if pins else ''}}}")
    ids = [f"n{i}" for i in range(len(nodes))] + ["zz"]
    pin = st.sampled_from(["output", "input", "a", "value", "xyz", "scene", "color"])
    links = [f"  - {draw(st.sampled_from(ids))}.{draw(pin)} -> {draw(st.sampled_from(ids))}.{draw(pin)}"
             for _ in range(draw(st.integers(0, 3)))]
    anchor = draw(st.sampled_from(["", "x: &a [1, 2]\ny: *a\n", "x: &a [*a]\n", "z: *nowhere\n"]))
    text = (draw(st.sampled_from(["mre: 1\n", "mre: 2\n", "", "mre: !!python/int 1\n"])) + anchor
            + ("nodes:\n" + "\n".join(nodes) + "\n" if nodes else "")
            + ("links:\n" + "\n".join(links) + "\n" if links else "")
            + f"outputs: {{o: {draw(st.sampled_from(ids))}.{draw(pin)}}}\n")
    if draw(st.booleans()):  # damage: truncate, or splice in noise
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.sampled_from(["", "\t", "\0", "{", "]", ": :", "\n  - ", "\u2028", "\x1b[2J"]))
    return text


def _check_problems(exc: MreError) -> None:
    assert exc.diagnostics
    for d in exc.diagnostics:
        text = str(d)
        assert "\n" not in text and "\x1b" not in text and len(text) <= 400, text
        assert d.code != "node-exception", text  # a node's own bug surfacing as an internal error
        assert d.location is not None or d.code in ("unknown-output", "bad-argument"), text


def check_document(text: str) -> None:
    try:
        build_graph(load_patch_text(text, "fuzz.yaml"), REGISTRY)
    except MreError as exc:
        _check_problems(exc)


@settings(max_examples=SHORT, **SETTINGS)
@given(documents())
def test_loader_on_random_documents(text):
    check_document(text)


@pytest.mark.fuzz
@settings(max_examples=LONG, **SETTINGS)
@given(documents())
def test_loader_on_random_documents_long(text):
    check_document(text)


# -- every node type: links into every pin, extreme values, spreads ---------------------------------
SOURCES = {  # a node that gives each link-only type
    "texture": "{type: Pattern, kind: noise}", "scene": "{type: Mesh, primitive: sphere, segments: 6}",
    "camera": "{type: Camera, position: [2, 2, 3], target: [0, 0, 0]}", "light": "{type: DirectionalLight}",
    "cubemap": "{type: Cubemap, size: 4}",
}
OUT_PIN = {"texture": "output", "scene": "scene", "camera": "camera", "light": "light", "cubemap": "cubemap"}
SKIP_TYPES = {"LoadImage"}  # needs a file: covered by the I/O and reliability tests
NODE_TYPES = sorted(n for n in REGISTRY.types if n not in SKIP_TYPES)


def node_patch(type_name: str, pins: dict[str, str], links: dict[str, str]) -> str:
    """A patch that feeds every link-only input of ``type_name`` and outputs its first output."""
    cls = REGISTRY.types[type_name]
    nodes, link_lines = {}, []
    for name, decl in cls.pins.inputs.items():
        kind = decl.type.name
        if kind in SOURCES and name not in links and name not in pins and (decl.required or decl.lazy or
                                                                            not decl.type.literal):
            nodes[f"src_{name}"] = SOURCES[kind]
            link_lines.append(f"src_{name}.{OUT_PIN[kind]} -> it.{name}")
    for name, value in links.items():
        nodes[f"val_{name}"] = value[0]
        link_lines.append(f"val_{name}.{value[1]} -> it.{name}")
    pin_text = "".join(f", {k}: {v}" for k, v in pins.items())
    body = "\n".join(f"  {k}: {v}" for k, v in nodes.items())
    output = next(iter(cls.pins.outputs))
    return (f"mre: 1\nsettings: {{size: [5, 3]}}\nnodes:\n  it: {{type: {type_name}{pin_text}}}\n{body}\n"
            f"links: [{', '.join(link_lines)}]\noutputs: {{o: it.{output}}}\n")


def run_patch(text: str) -> None:
    try:
        session = Session.from_text(text, base_dir=".")
    except MreError as exc:
        _check_problems(exc)
        return
    with session:
        try:
            for frame in (0, 1):
                session.render(frame=frame)
        except MreError as exc:
            _check_problems(exc)


EXTREMES = [0.0, -0.0, 1e-38, -1e-30, 1e-8, 0.5, 1.0, 3.0, 6.5e4, 1e9, -1e9, 3.3e38, -3.3e38]


def _literal_for(decl, draw) -> str:
    kind = decl.type.name
    if kind in ("float", "int"):
        lo = decl.min if decl.min is not None else -3.3e38
        hi = decl.max if decl.max is not None else 3.3e38
        pick = draw(st.sampled_from([lo, hi, *[v for v in EXTREMES if lo <= v <= hi]]))
        return str(int(pick) if kind == "int" else float(pick)) if math.isfinite(pick) else "0"
    if kind in ("vec2", "vec3", "vec4", "color"):
        n = 4 if kind == "color" else int(kind[-1])
        lo = decl.min if decl.min is not None else (0.0 if kind == "color" else -1e9)
        hi = decl.max if decl.max is not None else 1e9
        return "[" + ", ".join(str(draw(st.sampled_from([lo, hi, 0.0, 1.0] if lo <= 0 <= hi else [lo, hi]))
                                    ) for _ in range(n)) + "]"
    if kind == "enum":
        return draw(st.sampled_from(decl.choices))
    if kind == "bool":
        return draw(st.sampled_from(["true", "false"]))
    return ""


@st.composite
def node_cases(draw):
    type_name = draw(st.sampled_from(NODE_TYPES))
    cls = REGISTRY.types[type_name]
    literal = {n: d for n, d in cls.pins.inputs.items() if d.type.name in
               ("float", "int", "vec2", "vec3", "vec4", "color", "enum", "bool")}
    pins, links = {}, {}
    for name in draw(st.lists(st.sampled_from(sorted(literal) or ["-"]), max_size=4, unique=True)):
        if name == "-":
            continue
        decl = literal[name]
        mode = draw(st.sampled_from(["value", "spread", "link"]))
        value = _literal_for(decl, draw)
        if not value:
            continue
        if mode == "spread":  # a spread of two: each slice must keep its own resources
            pins[name] = f"[{value}, {_literal_for(decl, draw) or value}]"
        elif mode == "link" and decl.type.name in ("float", "int"):
            extreme = draw(st.sampled_from([0.0, -1.0, 1e30, -1e30, 1e-30, 7.0]))
            links[name] = (f"{{type: Value, value: {extreme}}}", "output")
        else:
            pins[name] = value
    return type_name, pins, links


@settings(max_examples=SHORT * 4, **SETTINGS)
@given(node_cases())
def test_every_node_with_extreme_values_links_and_spreads(gpu, case):
    run_patch(node_patch(*case))


@pytest.mark.fuzz
@settings(max_examples=LONG * 4, **SETTINGS)
@given(node_cases())
def test_every_node_with_extreme_values_links_and_spreads_long(gpu, case):
    run_patch(node_patch(*case))


@pytest.mark.parametrize("type_name", NODE_TYPES)
def test_every_node_type_renders_with_defaults(gpu, type_name):
    run_patch(node_patch(type_name, {}, {}))


@pytest.mark.parametrize("type_name", NODE_TYPES)
def test_every_node_type_with_a_spread_on_each_literal_pin(gpu, type_name):
    """Two slices on every literal pin at once: no slice may free what another still uses."""
    cls = REGISTRY.types[type_name]
    pins = {}
    for name, decl in cls.pins.inputs.items():
        if decl.spread or not decl.type.literal or decl.required or decl.default is None:
            continue
        if decl.type.name in ("float", "int", "vec2", "vec3", "vec4", "color", "bool", "enum"):
            one = decl.default
            other = decl.choices[-1] if decl.choices else one
            pins[name] = textwrap.shorten(f"[{_yaml(one)}, {_yaml(other)}]", 400)
    run_patch(node_patch(type_name, pins, {}))


def _yaml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    return str(value)
