"""Node documentation from pin declarations (``mre nodes TYPE``)."""
from __future__ import annotations

from typing import Any

import numpy as np

from .node import Node
from .pins import Input


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _pin_info(name: str, decl) -> dict[str, Any]:
    info: dict[str, Any] = {"name": name, "type": decl.type.name, "doc": decl.doc, "spread": decl.spread}
    if isinstance(decl, Input):
        info["required"] = decl.required
        if not decl.required:
            info["default"] = _plain(decl.default)
        if decl.min is not None:
            info["min"] = decl.min
        if decl.max is not None:
            info["max"] = decl.max
        if decl.choices:
            info["choices"] = list(decl.choices)
        info["link_only"] = not decl.type.literal
    elif decl.like:
        info["like"] = decl.like
    return info


def node_info(cls: type[Node]) -> dict[str, Any]:
    return {"type": cls.type_name, "category": cls.category, "doc": cls.doc(), "source": cls.source,
            "time_dependent": cls.time_dependent, "delayed_inputs": list(cls.delayed_inputs),
            "inputs": [_pin_info(n, d) for n, d in cls.pins.inputs.items()],
            "outputs": [_pin_info(n, d) for n, d in cls.pins.outputs.items()]}


def _type_text(p: dict[str, Any]) -> str:
    text = p["type"]
    if "choices" in p:
        text += " (" + "|".join(p["choices"]) + ")"
    if "min" in p or "max" in p:
        text += f" [{p.get('min', '-inf')}, {p.get('max', 'inf')}]"
    if p.get("spread"):
        text += " spread"
    return text


def node_help(cls: type[Node]) -> str:
    info = node_info(cls)
    lines = [f"{info['type']} ({info['category']})"]
    lines += ["  " + ln for ln in info["doc"].splitlines()] or []
    if info["time_dependent"]:
        lines.append("  Depends on time: re-runs every frame.")
    for title, pins in (("Inputs", info["inputs"]), ("Outputs", info["outputs"])):
        lines.append(f"{title}:")
        if not pins:
            lines.append("  (none)")
        width = max((len(p["name"]) for p in pins), default=0)
        twidth = max((len(_type_text(p)) for p in pins), default=0)
        for p in pins:
            if title == "Inputs":
                value = "link only" if p["link_only"] and p["required"] else \
                    "required" if p["required"] else f"default {p['default']!r}"
                if p["link_only"] and not p["required"]:
                    value = "optional link"
            else:
                value = f"type of {p['like']}" if "like" in p else ""
            lines.append(f"  {p['name']:<{width}}  {_type_text(p):<{twidth}}  {value:<18}  {p['doc']}".rstrip())
    lines.append(f"Source: {info['source']}")
    return "\n".join(lines)
