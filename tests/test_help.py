"""Help patches, as in vvvv: every node type and shipped module has one, it renders, and
`mre nodes TYPE` points at it."""
from __future__ import annotations

import pytest

from mre_graph.registry import build_registry
from mre_graph.resources import resource_dir


@pytest.fixture
def mre(mre_here):
    """This module's commands run in-process (tests/helpers.run_cli_here)."""
    return mre_here

REGISTRY = build_registry(installed=False)  # the built-in nodes (an installed plugin has its own help)
HELP = resource_dir("patches") / "help"
NAMES = sorted([*REGISTRY.types, *REGISTRY.modules()])


def test_every_node_type_and_module_has_a_help_patch():
    missing = [n for n in NAMES if not (HELP / f"{n}.yaml").is_file()]
    assert missing == []
    extra = sorted(p.stem for p in HELP.glob("*.yaml") if p.stem not in NAMES)
    assert extra == []


@pytest.mark.parametrize("name", [n for n in NAMES if (HELP / f"{n}.yaml").is_file()])
def test_help_patch_renders_an_image_using_its_node(sessions, name):
    session = sessions.open(HELP / f"{name}.yaml", size=(64, 36))
    types = {g.cls.type_name for g in session.graph.nodes.values()}
    modules = {_module_of(session, nid) for nid in session.graph.nodes if "/" in nid}
    assert name in types or name in modules, f"{name}.yaml does not use {name}"
    assert session.graph.spec.description.strip(), "a help patch says what it shows"
    first = session.outputs[0]
    image = session.render(first, frame=2)
    assert image.ndim == 3 and image.shape[2] in (1, 2, 3, 4), f"first output '{first}' is not an image"


def _module_of(session, nid: str) -> str:
    spec = session.graph.spec.nodes.get(nid.split("/")[0])
    return spec.type if spec else ""


def test_mre_nodes_shows_the_help_patch(mre):
    r = mre("nodes", "Blur")
    assert r.returncode == 0 and "Help patch:" in r.stdout and "Blur.yaml" in r.stdout
    r = mre("nodes", "VSMShadow")
    assert r.returncode == 0 and "VSMShadow.yaml" in r.stdout.split("Help patch:")[1]
    r = mre("nodes")
    assert "Modules:" in r.stdout and "SSAOCubemap" in r.stdout
    assert "::" not in mre("nodes").stdout  # reST markers do not leak into summaries
    assert "::" not in mre("nodes", "Scene").stdout  # nor into a node's page


def test_every_shipped_patch_names_the_shipped_schema_and_it_is_current():
    import json

    from mre_graph.schema import patch_schema
    root = resource_dir("patches")
    schema = root / "mre-patch.schema.json"
    assert json.loads(schema.read_text()) == patch_schema(REGISTRY), \
        "regenerate it: mre schema --builtin -o patches/mre-patch.schema.json"
    for patch in root.rglob("*.yaml"):
        first = patch.read_text().split("\n", 1)[0]
        assert first.startswith("# yaml-language-server: $schema="), patch
        assert (patch.parent / first.split("=", 1)[1]).resolve() == schema.resolve(), patch
