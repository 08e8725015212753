"""Patching in place (mre_graph/patch_edits.py): nodes added, removed and renamed, links made
and cut. Each edit changes only its own characters, in the file's own style, and the result
reads back as the patch the edit means: checked on hand-written cases in both YAML styles and on
random sequences of edits against a model of the patch."""
from __future__ import annotations

import difflib
import random

import pytest

from mre_graph.errors import MreError
from mre_graph.patch import load_patch_text
from mre_graph.patch_edits import (EDITS, add_link_text, add_node_text, remove_link_text, remove_node_text,
                                   rename_node_text)

BLOCK = """\
# a comment at the top
mre: 1
settings: {size: [8, 8]}
nodes:
  # the source
  pattern: {type: Pattern, kind: checker}   # beside it
  gain:
    type: Exposure
    stops: 0.5      # half a stop
  mix: {type: Blend, amount: 0.3}
links:
  - pattern.output -> gain.input
  - 'gain.output -> mix.a'
  - "pattern.output -> mix.b"
outputs:
  image: mix.output
  raw: "gain.output"
"""

FLOW = """\
mre: 1
nodes: {pattern: {type: Pattern}, gain: {type: Exposure, stops: 0.5}, mix: {type: Blend}}
links: [pattern.output -> gain.input, gain.output -> mix.a, pattern.output -> mix.b]
outputs: {image: mix.output}
"""


def lines_changed(before: str, after: str) -> tuple[list[str], list[str]]:
    diff = list(difflib.ndiff(before.splitlines(), after.splitlines()))
    return [d[2:] for d in diff if d.startswith("- ")], [d[2:] for d in diff if d.startswith("+ ")]


def links_of(text: str) -> set[str]:
    return {str(link) for link in load_patch_text(text).links}


def test_a_node_is_added_as_one_entry_in_the_mappings_own_style():
    added = add_node_text(BLOCK, "blur", "Blur", at=(10, 20.25), links={"input": "gain.output"})
    assert lines_changed(BLOCK, added) == ([], ["  blur: {type: Blur, at: [10.0, 20.2]}",
                                                "  - gain.output -> blur.input"])
    spec = load_patch_text(added)
    assert spec.nodes["blur"].type == "Blur" and spec.nodes["blur"].at == (10.0, 20.2)
    assert "gain.output -> blur.input" in links_of(added)
    flow = add_node_text(FLOW, "v", "Value")
    assert flow == FLOW.replace("mix: {type: Blend}}", "mix: {type: Blend}, v: {type: Value}}")
    assert add_node_text("mre: 1\nnodes: {}\n", "v", "Value") == "mre: 1\nnodes: {v: {type: Value}}\n"


def test_a_removed_node_takes_its_lines_and_its_links_and_nothing_else():
    removed = remove_node_text(BLOCK, "gain")
    assert lines_changed(BLOCK, removed) == (["  gain:", "    type: Exposure", "    stops: 0.5      # half a stop",
                                              "  - pattern.output -> gain.input", "  - 'gain.output -> mix.a'"], [])
    assert links_of(removed) == {"pattern.output -> mix.b"}
    assert "# the source" in removed and "# beside it" in removed
    flow = remove_node_text(FLOW, "gain")
    assert flow == ("mre: 1\nnodes: {pattern: {type: Pattern}, mix: {type: Blend}}\n"
                    "links: [pattern.output -> mix.b]\noutputs: {image: mix.output}\n")
    assert remove_node_text(FLOW, "mix").startswith("mre: 1\nnodes: {pattern: {type: Pattern}, gain: {type: Exposure, "
                                                    "stops: 0.5}}\nlinks: [pattern.output -> gain.input]\n")


def test_a_rename_rewrites_the_key_and_every_reference_in_its_quoting():
    renamed = rename_node_text(BLOCK, "gain", "lift")
    assert renamed == BLOCK.replace("  gain:", "  lift:").replace("gain.", "lift.")
    spec = load_patch_text(renamed)
    assert "lift" in spec.nodes and "gain" not in spec.nodes
    assert (spec.outputs["raw"].node, spec.outputs["raw"].pin) == ("lift", "output")  # a quoted reference too
    escaped = BLOCK.replace('"pattern.output -> mix.b"', '"pattern\\x2eoutput -> mix.b"')
    out = rename_node_text(escaped, "pattern", "source")  # an escaped scalar is written again, whole
    assert links_of(out) == {"source.output -> gain.input", "gain.output -> mix.a", "source.output -> mix.b"}
    module = "mre: 1\nnodes: {a: {type: Value}}\ninputs: {x: [a.value, a.value]}\noutputs: {image: a.output}\n"
    assert rename_node_text(module, "a", "b") == module.replace("a.", "b.").replace("{a:", "{b:")


def test_a_link_is_added_after_the_last_and_replaces_the_one_into_the_same_input():
    linked = add_link_text(BLOCK, "pattern", "output", "mix", "a")
    assert lines_changed(BLOCK, linked) == (["  - 'gain.output -> mix.a'"], ["  - pattern.output -> mix.a"])
    more = add_link_text(BLOCK.replace("  mix: {type: Blend, amount: 0.3}\n", "  mix: {type: Blend, amount: 0.3}\n"
                                       "  v: {type: Value}\n"), "v", "output", "gain", "stops")
    assert more.splitlines()[-4] == "  - v.output -> gain.stops"
    assert add_link_text(FLOW, "gain", "output", "mix", "amount").count("gain.output -> mix.amount]") == 1
    assert add_link_text("mre: 1\nnodes: {}\nlinks: []\n", "a", "x", "b", "y") == \
        "mre: 1\nnodes: {}\nlinks: [a.x -> b.y]\n"
    assert add_link_text("mre: 1\nnodes: {}\n", "a", "x", "b", "y") == "mre: 1\nnodes: {}\nlinks:\n  - a.x -> b.y\n"
    assert add_link_text("mre: 1\nnodes: {}\nlinks:\noutputs: {}\n", "a", "x", "b", "y") == \
        "mre: 1\nnodes: {}\nlinks: [a.x -> b.y]\noutputs: {}\n"


def test_a_removed_link_takes_its_line_and_an_empty_list_stays_a_list():
    cut = remove_link_text(BLOCK, "gain", "output", "mix", "a")
    assert lines_changed(BLOCK, cut) == (["  - 'gain.output -> mix.a'"], [])
    one = "mre: 1\nnodes: {}\nlinks:\n  - a.x -> b.y\noutputs: {}\n"
    assert remove_link_text(one, "a", "x", "b", "y") == "mre: 1\nnodes: {}\nlinks: []\noutputs: {}\n"
    assert remove_link_text(FLOW, "gain", "output", "mix", "a") == FLOW.replace("gain.output -> mix.a, ", "")


@pytest.mark.parametrize("edit, message", [
    (lambda: add_node_text(BLOCK, "gain", "Value"), "has a node 'gain' already"),
    (lambda: add_node_text(BLOCK, "9lives", "Value"), "is not a node id"),
    (lambda: add_node_text(BLOCK, "v", "Value", at=("x", 1)), "a node's place is [x, y]"),
    (lambda: add_node_text(BLOCK, "v", "Blur", links={"input": "nowhere"}), "comes from node.pin"),
    (lambda: remove_node_text(BLOCK, "nope"), "has no node 'nope'"),
    (lambda: rename_node_text(BLOCK, "gain", "mix"), "has a node 'mix' already"),
    (lambda: add_link_text(BLOCK, "pattern", "output", "gain", "input"), "has the link"),
    (lambda: add_link_text(BLOCK, "pattern", "out put", "gain", "input"), "is not a link"),
    (lambda: remove_link_text(BLOCK, "mix", "output", "gain", "input"), "has no link"),
    (lambda: add_node_text("mre: [1\n", "v", "Value"), "does not parse"),
])
def test_refused_edits_say_why_in_one_line(edit, message):
    with pytest.raises(MreError) as caught:
        edit()
    text = str(caught.value)
    assert message in text and "\n" not in text, text


@pytest.mark.parametrize("style", ["block", "flow"])
@pytest.mark.parametrize("seed", range(6))
def test_random_edit_sequences_read_back_as_the_patch_they_mean(style, seed):
    """Random adds, renames, links, unlinks and removals against a model of nodes and links: after
    every edit the file parses to exactly the model's nodes (types kept) and links."""
    rng = random.Random(seed)
    text = BLOCK if style == "block" else FLOW
    spec = load_patch_text(text)
    nodes = {nid: node.type for nid, node in spec.nodes.items()}
    links = {(lk.src, lk.src_pin, lk.dst, lk.dst_pin) for lk in spec.links}
    fresh = iter(f"n{k}" for k in range(1000))
    for _ in range(40):
        op = rng.choice(list(EDITS))
        if op == "add_node":
            nid = next(fresh)
            text = add_node_text(text, nid, rng.choice(["Value", "Pattern", "Blur"]), at=(rng.randint(0, 500), 7))
            nodes[nid] = load_patch_text(text).nodes[nid].type
        elif op == "remove_node" and nodes:
            nid = rng.choice(sorted(nodes))
            text = remove_node_text(text, nid)
            del nodes[nid]
            links = {lk for lk in links if nid not in (lk[0], lk[2])}
        elif op == "rename_node" and nodes:
            old, new = rng.choice(sorted(nodes)), next(fresh)
            text = rename_node_text(text, old, new)
            nodes[new] = nodes.pop(old)
            links = {tuple(new if (i in (0, 2) and v == old) else v for i, v in enumerate(lk)) for lk in links}
        elif op == "add_link" and nodes:
            src, dst = rng.choice(sorted(nodes)), rng.choice(sorted(nodes))
            link = (src, "output", dst, rng.choice(["input", "a", "b", "stops"]))
            if link in links:
                continue
            text = add_link_text(text, *link)
            links = {lk for lk in links if lk[2:] != link[2:]} | {link}
        elif op == "remove_link" and links:
            link = rng.choice(sorted(links))
            text = remove_link_text(text, *link)
            links.discard(link)
        spec = load_patch_text(text)
        assert {nid: node.type for nid, node in spec.nodes.items()} == nodes, (op, text)
        assert {(lk.src, lk.src_pin, lk.dst, lk.dst_pin) for lk in spec.links} == links, (op, text)
    assert text.startswith("# a comment at the top\n") == (style == "block")  # the rest of the file kept
