"""Spread slicing, as in vvvv: a node runs once per slice of its input spreads.

The slice count is the largest spread among the pins that take one value; shorter
spreads repeat (index modulo their length); any empty spread gives empty outputs.
Pins declared ``spread=True`` receive their whole spread in every slice.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping

from .pins import Input, Output


def slice_count(args: Mapping[str, list], decls: Mapping[str, Input]) -> int:
    lengths = [len(v) for k, v in args.items() if not decls[k].spread]
    if not lengths:
        return 1
    return 0 if min(lengths) == 0 else max(lengths)


def evaluate_spread(evaluate: Callable[..., Any], args: Mapping[str, list], decls: Mapping[str, Input],
                    outputs: Mapping[str, Output]) -> tuple[dict[str, list], int]:
    """Call ``evaluate`` per slice and gather each output's spread (``spread=True`` outputs are
    concatenated); returns them and the slice count. A single-output node may return the value
    instead of a dict."""
    results: dict[str, list] = {name: [] for name in outputs}
    only = next(iter(outputs)) if len(outputs) == 1 else None
    count = slice_count(args, decls)
    for i in range(count):
        kwargs = {k: (v if decls[k].spread else v[i % len(v)]) for k, v in args.items()}
        value = evaluate(**kwargs)
        if not isinstance(value, dict):
            if only is None:
                raise TypeError(f"evaluate must return a dict of outputs {list(outputs)}")
            value = {only: value}
        for name, v in value.items():
            if name not in outputs:
                raise TypeError(f"evaluate returned unknown output '{name}'")
            if outputs[name].spread:
                results[name].extend(v)
            else:
                results[name].append(v)
    return results, count
