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


def node_info(cls: type[Node], registry=None) -> dict[str, Any]:
    help_patch = registry.help_patch(cls.type_name) if registry is not None else None
    return {"type": cls.type_name, "category": cls.category, "doc": cls.doc(), "source": cls.source,
            "plugin": cls.plugin,
            "help_patch": _str(help_patch),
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


def node_help(cls: type[Node], registry=None) -> str:
    info = node_info(cls, registry)
    lines = [f"{info['type']} ({info['category']})"]
    lines += ["  " + _terminal_line(ln) for ln in info["doc"].splitlines()] or []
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
    if info["help_patch"]:
        lines.append(f"Help patch: {info['help_patch']}  (mre render it, or open it to see the node in use)")
    return "\n".join(lines)


def module_info(name: str, path, registry) -> dict[str, Any]:
    """A module's exposed inputs (with the inner pins' types, defaults and docs) and outputs."""
    from .patch import load_patch_file

    spec = load_patch_file(path)
    inputs = []
    for exposed, refs in spec.inputs.items():
        decl = _inner_input(spec, refs[0], registry) if refs else None
        info = _pin_info(exposed, decl) if decl is not None else {"name": exposed, "type": "?", "doc": ""}
        inner = spec.nodes.get(refs[0].node) if refs else None
        if inner is not None and refs[0].pin in inner.values:  # the module's own setting
            info["default"] = _plain(inner.values[refs[0].pin])
        info["feeds"] = [f"{r.node}.{r.pin}" for r in refs]
        inputs.append(info)
    outputs = []
    for exposed, ref in spec.outputs.items():
        inner = spec.nodes.get(ref.node)
        cls = registry.get(inner.type) if inner else None
        decl = cls.pins.outputs.get(ref.pin) if cls else None
        info = _pin_info(exposed, decl) if decl is not None else {"name": exposed, "type": "?", "doc": ""}
        info["from"] = f"{ref.node}.{ref.pin}"
        outputs.append(info)
    return {"type": name, "category": "Module", "doc": spec.description.strip(), "source": str(path),
            "module": True, "inputs": inputs, "outputs": outputs, "help_patch": _str(registry.help_patch(name))}


def _inner_input(spec, ref, registry):
    node = spec.nodes.get(ref.node)
    cls = registry.get(node.type) if node else None
    return cls.pins.inputs.get(ref.pin) if cls else None


def _str(path) -> str | None:
    return str(path) if path else None


def module_help(info: dict[str, Any]) -> str:
    lines = [f"{info['type']} (module)"] + ["  " + ln for ln in info["doc"].splitlines()]
    for title, key, via in (("Inputs", "inputs", "feeds"), ("Outputs", "outputs", "from")):
        lines.append(f"{title}:")
        width = max((len(p["name"]) for p in info[key]), default=0)
        for p in info[key]:
            where = ", ".join(p[via]) if isinstance(p[via], list) else p[via]
            default = f"default {p['default']!r}" if "default" in p and not p.get("required") else ""
            lines.append(f"  {p['name']:<{width}}  {p['type']:<8}  {default:<18}  -> {where}  {p['doc']}".rstrip())
        if not info[key]:
            lines.append("  (none)")
    lines.append(f"Source: {info['source']}")
    if info["help_patch"]:
        lines.append(f"Help patch: {info['help_patch']}")
    return "\n".join(lines)


def _terminal_line(line: str) -> str:
    """A docstring line as a terminal shows it: reStructuredText's "::" that opens a literal
    block ends the sentence with a single colon."""
    return line[:-1] if line.endswith("::") else line
