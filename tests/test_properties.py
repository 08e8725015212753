"""Property-based checks (hypothesis): pin validation and vvvv spread slicing."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from mre_graph.pins import Input, PinValueError
from mre_graph.session import Session

FLOAT = Input("float", 0.0, min=-10.0, max=10.0)
VEC3 = Input("vec3", (0.0, 0.0, 0.0))


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_float_pins_take_exactly_the_finite_numbers_in_range(x):
    if math.isfinite(x) and -10.0 <= x <= 10.0:
        assert FLOAT.validate_spread(x) == [x]
    else:
        with pytest.raises(ValueError):
            FLOAT.validate_spread(x)


@given(st.lists(st.tuples(*[st.floats(-1e6, 1e6)] * 3), max_size=6))
def test_vector_spreads_round_trip(vectors):
    as_lists = [list(v) for v in vectors]
    assert VEC3.validate_spread(as_lists) == [tuple(v) for v in vectors]


@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=5).filter(lambda v: len(v) != 3))
def test_a_vector_pin_rejects_wrong_lengths(values):
    with pytest.raises(ValueError):
        VEC3.validate_spread(values)


def test_the_bad_slice_of_a_spread_is_named():
    with pytest.raises(PinValueError) as info:
        FLOAT.validate_spread([1.0, 2.0, "x"])
    assert info.value.path == (2,)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(-50, 50), max_size=5), st.lists(st.integers(-50, 50), max_size=5))
def test_spread_slicing_is_vvvv_modulo(a, b):
    with Session.from_text(f"mre: 1\nnodes:\n  m: {{type: Math, op: subtract, a: {a}, b: {b}}}\n"
                           "outputs: {x: m.output}\n", base_dir=".") as s:
        got = s.render(["x"])["x"]
    n = 0 if not a or not b else max(len(a), len(b))
    expected = [float(a[i % len(a)] - b[i % len(b)]) for i in range(n)]
    assert (got if isinstance(got, list) else [got]) == expected
