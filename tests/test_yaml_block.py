"""The fast block-YAML reader (mre_graph/yamlblock.py) against libyaml's event builder: on every
document it takes, the same values of the same types and the same marks; everything else it
leaves to libyaml (returns None), so every error still comes from one place."""
from __future__ import annotations

import random
import sys
from pathlib import Path

import pytest

from mre_graph import yamlsrc
from mre_graph.errors import PatchError
from mre_graph.yamlblock import read_block
from mre_graph.yamldoc import Marks

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_validate import large_patch  # noqa: E402  (the benchmark's own 5000-object patch, smaller)

KEYS = ["a", "b", "node", "fov", "a-b", "a.b", "x_1", "n", "y", "e1", "_k", "Type", "c", "d"]
ODD_KEYS = ["true", "null", "on", "yes", "True", "1", "a b", "'q'", "<<"]  # not string keys, or not plain
# What a value may be written as: what patches hold (mostly), and what plain block YAML does not take.
COMMON = ["1", "-1.5", "+2", "1e-6", "1.0e+3", "0x1f", "0o17", "017", "1_000", ".inf", "-.inf", ".nan", "~", "null",
          "Null", "true", "False", "yes", "off", "y", "a", "a b", "a  b", "a#b", "a #c", "a:b", "-a", "--a", "'q'",
          "'it''s'", "''", "'a #b'", '"dq"', '""', '"a" # c', "[1, 2, 'x']", "[]", "[ ]", "[1,]", '["x", -1, .5]',
          "scene.scene -> fill.scene", "PhongDirectional_MRT", "1:20", "12:30:00", "=", "a[0]", "x]", "a # b # c"]
HOSTILE = ["a: b", "a:", "-", "- x", "?", "?a", ":a", "'open", '"e\\n"', "'a' b", "[1, [2]]", "[a b]", "[-]", "{}",
           "{a: 1}", "&a 1", "*a", "!!str 1", "!x y", "|", ">", "2001-12-14", "<<", "@x", "%x", "`x", "a,b"]


def slow(text: str):
    """libyaml's reading of ``text``: (data, marks) or the PatchError it raises."""
    original = yamlsrc.read_block
    yamlsrc.read_block = lambda *a: None
    try:
        doc = yamlsrc.load_yaml_text(text, "t.yaml")
        return doc.data, _marks(doc.marks)
    except PatchError as exc:
        return exc
    finally:
        yamlsrc.read_block = original


def _marks(m):
    """Marks as plain (line, column) tuples, collections as (mark, items, keys)."""
    if isinstance(m, Marks):
        items = [_marks(x) for x in m.items] if isinstance(m.items, list) else {k: _marks(v) for k, v in m.items.items()}
        return _marks(m.mark), items, None if m.keys is None else {k: _marks(v) for k, v in m.keys.items()}
    return m if isinstance(m, tuple) or m is None else (m.line, m.column)


def _typed(value):
    """A value with every scalar's type beside it (so 1, 1.0 and True differ)."""
    if isinstance(value, dict):
        return {k: _typed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_typed(v) for v in value]
    return type(value).__name__, repr(value)


def agree(text: str) -> bool:
    """Assert the fast reader agrees with libyaml on ``text``; True when it took the text."""
    fast = read_block(text, "t.yaml")
    expected = slow(text)
    if fast is None:
        return False
    assert not isinstance(expected, PatchError), f"took a document libyaml refuses:\n{text}\n{expected}"
    assert _typed(fast.data) == _typed(expected[0]), text
    assert _marks(fast.marks) == expected[1], text
    return True


def random_document(rng: random.Random) -> str:
    """A random block document: nested mappings and lists, indents of 1 to 4, indentless lists,
    lists in lists on one line, empty values, comments, blank lines and trailing spaces."""
    lines: list[str] = []
    step = rng.choice([1, 2, 2, 3, 4])

    def scalar() -> str:
        return rng.choice(COMMON if rng.random() < 0.97 else HOSTILE)

    def tail() -> str:
        return rng.choice(["", "", "", " ", "  # note", " #"])

    def mapping(indent: int, depth: int, first_prefix: str | None = None) -> None:
        keys = rng.sample(KEYS, rng.randint(1, 4)) if rng.random() > 0.03 else ["a", "a"]
        if rng.random() < 0.03:
            keys[0] = rng.choice(ODD_KEYS)
        for i, key in enumerate(keys):
            lead = first_prefix if (i == 0 and first_prefix is not None) else " " * indent
            kind = rng.random()
            if depth < 4 and kind < 0.25:
                lines.append(f"{lead}{key}:{tail()}")
                mapping(indent + step, depth + 1)
            elif depth < 4 and kind < 0.45:
                lines.append(f"{lead}{key}:{tail()}")
                sequence(indent + (0 if rng.random() < 0.2 else step), depth + 1)
            elif kind < 0.52:
                lines.append(f"{lead}{key}:{tail()}")  # empty: null
            else:
                lines.append(f"{lead}{key}: {scalar()}{tail()}")
            if rng.random() < 0.1:
                lines.append(rng.choice(["", "   ", "# c", " " * indent + "# c"]))

    def sequence(indent: int, depth: int) -> None:
        for _ in range(rng.randint(1, 4)):
            kind = rng.random()
            dash = " " * indent + "-" + " " * rng.choice([1, 1, 2])
            if depth < 4 and kind < 0.25:
                mapping(len(dash), depth + 1, first_prefix=dash)
            elif depth < 4 and kind < 0.4:
                inner = dash + "-" + " " * rng.choice([1, 2])
                lines.append(inner + scalar() + tail())
                for _ in range(rng.randint(0, 2)):
                    lines.append(" " * len(dash) + "- " + scalar())
            elif kind < 0.47:
                lines.append(" " * indent + "-" + tail())  # empty: null
            else:
                lines.append(dash + scalar() + tail())

    if rng.random() < 0.8:
        mapping(rng.choice([0, 0, 0, 1]), 0)
    else:
        sequence(0, 0)
    if rng.random() < 0.03:
        lines.insert(rng.randrange(len(lines) + 1), rng.choice(["---", "...", "%YAML 1.1", "\tx: 1", "a: caf\u00e9"]))
    return "\n".join(lines) + rng.choice(["\n", "", "\n\n"])


def test_random_documents_read_as_libyaml_reads_them():
    rng = random.Random(20261225)
    taken = sum(agree(random_document(rng)) for _ in range(3000))
    assert taken > 1000  # the fast reader takes a good share of them (not a check that never runs)


@pytest.mark.parametrize("text", [
    "a:\n  - 1\n  - 2\nb: x\n",                        # a list under a key
    "a:\n- 1\n- 2\nb: x\n",                            # the same list, indented as far as the key
    "- - 1\n  - 2\n- k: v\n  j: [1, 'a', \"b\"]\n",    # lists in lists; a mapping in an entry
    "a:\nb:\n  c:\n",                                  # empty values: null, marked after the ':'
    "- \n-\n- x\n",                                    # empty entries
    "# head\n\nnodes:   # trailing\n  cam: {}\n",       # a flow mapping: left to libyaml
    "a: 'x'#c\nb: \"y\"#c\nc: [1]#c\nd: z#c\n",          # a '#' right after a value is no comment
    "a: 'x' #c\nb: \"y\"  #c\nc: [1] #c\nd: z #c\n",      # comments after values
])
def test_hand_written_documents(text):
    agree(text)


@pytest.mark.parametrize("text, line", [
    ("a: 1\n  b: 2\n", 2),            # a nested mapping after a value: YAML's error
    ("a: 1\na: 2\n", 2),              # a duplicate key
    ("a:\n  - 1\n  b: 2\n", 3),       # a key inside a list
    ("a: b: c\n", 1),                 # a mapping value on the same line
    ("a: [1, 2\n", 2),                # an unclosed flow list
])
def test_what_libyaml_refuses_is_left_to_it(text, line):
    """The fast reader declines; the error is libyaml's, located as before."""
    assert read_block(text) is None
    with pytest.raises(PatchError) as info:
        yamlsrc.load_yaml_text(text, "t.yaml")
    assert info.value.diagnostics[0].location.line in (line - 1, line, line + 1)


def test_the_large_patch_and_the_repos_patches_dumped_in_block_style_are_read_fast_and_alike():
    """The benchmark's large Scene, and every patch in patches/ as PyYAML writes it in block style
    (as a tool writing a large patch would), agree with libyaml and are taken by the fast reader;
    the patches as written by hand (flow mappings, folded text) agree wherever it takes them."""
    import yaml
    assert agree(large_patch(40))
    patches = sorted((ROOT / "patches").rglob("*.yaml"))
    for path in patches:
        agree(path.read_text())
    dumped = {p.name: agree(yaml.safe_dump(_one_line(yaml.safe_load(p.read_text())), default_flow_style=False,
                                           sort_keys=False, width=10_000)) for p in patches}
    assert all(dumped.values()), dumped


def _one_line(value):
    """A patch's data without its multi-line texts (descriptions: YAML the fast reader leaves to libyaml)."""
    if isinstance(value, dict):
        return {k: _one_line(v) for k, v in value.items() if not (isinstance(v, str) and "\n" in v)}
    if isinstance(value, list):
        return [_one_line(v) for v in value]
    return value


def test_a_value_error_deep_in_a_fast_read_patch_is_located():
    """A bad pin value in block style, read by the fast reader, still names its line and column."""
    text = large_patch(3).replace("          segments: 12\n", "          segments: many\n", 1)
    assert read_block(text) is not None
    from mre_graph.graph import build_graph
    from mre_graph.patch import load_patch_text
    from mre_graph.registry import build_registry
    line = text.splitlines().index("          segments: many") + 1
    with pytest.raises(PatchError) as info:
        build_graph(load_patch_text(text, "big.yaml"), build_registry([]))
    loc = info.value.diagnostics[0].location
    assert (loc.file, loc.line, loc.col) == ("big.yaml", line, 21), str(info.value)
