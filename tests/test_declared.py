"""Declared resources: every node says each texture output's size and format before it runs,
at plan time (no GL) and again at run time, and what it makes is held to it."""
from __future__ import annotations

import pytest

import mre_graph.scheduler as scheduler
from mre_graph import Input, Node, Output, TextureSpec
from mre_graph.declared import DeclareEnv
from mre_graph.errors import MreError
from mre_graph.plan import declare_plan, pull_order
from mre_graph.registry import build_registry
from mre_graph.resources import resource_dir
from mre_graph.session import Session

PATCHES = resource_dir("patches")


def _record_made(monkeypatch) -> dict:
    """{(node, output): [TextureSpec]} of every texture the nodes hand out, as the engine checks them."""
    made: dict = {}
    real = scheduler.check_outputs

    def recording(node, declared, outputs):
        real(node, declared, outputs)
        for name, value in outputs.items():
            values = value if isinstance(value, list) else [value]
            specs = [TextureSpec.of(v) for v in values if hasattr(v, "format") and hasattr(v, "size")]
            if specs:
                made[(node.id, name)] = specs
    monkeypatch.setattr(scheduler, "check_outputs", recording)
    return made


@pytest.mark.parametrize("patch, size", [("mre.yaml", (96, 54)), ("ssao.yaml", (64, 48)), ("dof.yaml", (50, 30)),
                                         ("glare.yaml", (67, 41)), ("luminance_gpu.yaml", (33, 17))])
def test_plan_time_declarations_are_what_the_nodes_make(patch, size, sessions, monkeypatch):
    session = sessions.open(PATCHES / patch, size=size)
    plan = session.scheduler.plan(tuple(session.graph.outputs))
    declared = declare_plan(session.graph, plan, size)
    made = _record_made(monkeypatch)
    session.render()
    exact = {k: t for k, t in declared.lifetimes.items() if not t.estimated}
    assert exact, "no node could be declared at plan time"
    for key, lifetime in exact.items():
        assert key in made, f"{key} declared but not made"
        assert len(made[key]) == len(lifetime.specs)
        for spec, got in zip(lifetime.specs, made[key]):
            assert spec.format == got.format and (spec.size is None or spec.size == got.size), key
    # the front pass's targets are known before anything runs, at the render size
    front = [t for (n, _), t in declared.lifetimes.items() if session.graph.nodes[n].cls.type_name == "FillFront"]
    assert front and all(t.specs[0].size == size for t in front)
    # the declared outputs alive at once are a part of what the pool held
    assert 0 < declared.peak_bytes <= session.stats.texture_bytes["peak"]


def test_lifetimes_run_from_the_maker_to_the_last_reader(sessions):
    session = sessions.open(PATCHES / "mre.yaml", size=(32, 18))
    plan = session.scheduler.plan(("image",))
    declared = declare_plan(session.graph, plan, (32, 18))
    step = {n: i for i, n in enumerate(plan.order)}
    for (node, _), t in declared.lifetimes.items():
        readers = [step[n] for n in plan.order for _, src, _ in plan.inputs[n] + plan.lazy[n] if src == node]
        assert t.first == step[node]
        assert t.last == (len(plan.order) - 1 if node in plan.held else max(readers + [t.first]))
        assert t.nbytes == sum(s.size[0] * s.size[1] for s in t.specs if s.size) * {
            "rgba16f": 8, "rgba32f": 16, "r16f": 2, "r32f": 4, "rg32f": 8, "rg16f": 4, "depth32f": 4}[t.specs[0].format]
    assert declared.live_bytes(len(plan.order) - 1) <= declared.peak_bytes


@pytest.mark.parametrize("patch", ["mre.yaml", "mre_orbit.yaml", "luminance_pipet.yaml", "glare.yaml"])
def test_the_run_keeps_to_the_plan_order_so_lifetimes_are_the_runs(patch, sessions):
    session = sessions.open(PATCHES / patch, size=(24, 16))
    plan = session.scheduler.plan(tuple(session.graph.outputs))
    declared = declare_plan(session.graph, plan, (24, 16))
    made_at: dict[str, int] = {}
    session.scheduler.observer = lambda nid, outputs: made_at.setdefault(nid, len(made_at))
    for frame in range(3):  # the first frame runs every node, later ones what time changes
        session.render(frame=frame)
        ran = session.scheduler.stats.ran
        assert ran == [n for n in plan.order if n in ran], frame
    assert list(made_at) == list(plan.order)  # every node ran on the first frame, at its plan step
    for (node, _), t in declared.lifetimes.items():
        assert t.first == made_at[node]


def test_pull_order_makes_each_input_just_before_its_reader():
    # c reads a then b; a reads d; e reads c late (a FrameDelay-like link) and f early
    inputs = {"c": [("x", "a", "o"), ("y", "b", "o")], "a": [("x", "d", "o")], "b": [], "d": [],
              "e": [("x", "f", "o")], "f": []}
    lazy = {n: [] for n in inputs} | {"b": [("z", "g", "o")], "g": []}
    inputs["g"] = []
    delayed = {n: [] for n in inputs} | {"c": [("late", "e", "o")]}
    assert pull_order(["c"], inputs, lazy, delayed) == ("d", "a", "g", "b", "c", "f", "e")


class Undeclared(Node):
    """Halves nothing: an output it never declared."""
    input = Input("texture")
    output = Output("texture")

    def evaluate(self, ctx, input):
        return ctx.texture(input.size, input.format)


class Misdeclared(Undeclared):
    """Declares one size, makes another."""

    def declare(self, env, input):
        return {"output": env.like(input)}

    def evaluate(self, ctx, input):
        return ctx.texture((input.size[0] // 2, input.size[1]), input.format)


@pytest.mark.parametrize("cls, words", [(Undeclared, "does not declare output 'output'"),
                                        (Misdeclared, "output 'output': declared 16x8 rgba16f, evaluate made 8x8")])
def test_a_texture_the_node_did_not_declare_is_an_error_naming_node_and_pin(cls, words, gpu, tmp_path):
    registry = build_registry()
    registry.register(cls, "tests")
    text = (f"mre: 1\nsettings: {{size: [16, 8]}}\nnodes:\n  p: {{type: Pattern}}\n  n: {{type: {cls.__name__}}}\n"
            "links: [p.output -> n.input]\noutputs: {image: n.output}\n")
    with Session.from_text(text, base_dir=tmp_path, registry=registry) as session:
        with pytest.raises(MreError) as err:
            session.render("image")
    message = str(err.value)
    assert words in message and "node 'n'" in message and "\n" not in message


def test_specs_read_like_textures():
    env = DeclareEnv((640, 360))
    spec = env.render("rgba16f")
    assert spec == TextureSpec((640, 360), "rgba16f") and spec.nbytes == 640 * 360 * 8 and spec.components == 4
    half = env.like(spec, format="r16f", encoding="data")
    assert (half.size, half.format, half.encoding) == ((640, 360), "r16f", "data")
    assert env.like(half).encoding == "data" and TextureSpec.of(half) == half
    assert TextureSpec(None, "rgba32f").nbytes == 0 and str(TextureSpec(None, "rgba32f")) == "data-sized rgba32f"
    with pytest.raises(ValueError):
        TextureSpec((1, 1), "rgba12")


def test_a_plugin_written_for_node_api_1_is_told_to_declare(tmp_path):
    (tmp_path / "old.py").write_text('MRE_API = "1"\nfrom mre_graph import Node\n\n\nclass Old(Node):\n    """Old."""\n')
    with pytest.raises(MreError) as err:
        build_registry([tmp_path])
    message = str(err.value)
    assert "plugin needs node API 1, this engine has 2.1" in message and "add declare()" in message
