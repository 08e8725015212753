"""JSON Schema of the patch format, with one variant per node type (for YAML editors)."""
from __future__ import annotations

from typing import Any

from .patch import ID_PATTERN, LAYOUT_KEY, PatchModel

LAYOUT = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2,
          "description": "where the live page's graph draws the node, [x, y]; the engine ignores it"}
from .registry import Registry


def node_schema(cls) -> dict[str, Any]:
    props: dict[str, Any] = {"type": {"const": cls.type_name, "description": cls.summary()}, LAYOUT_KEY: LAYOUT}
    for name, decl in cls.pins.inputs.items():
        if decl.type.literal:
            props[name] = decl.schema()
    return {"title": cls.type_name, "type": "object", "properties": props, "required": ["type"],
            "additionalProperties": False}


def patch_schema(registry: Registry) -> dict[str, Any]:
    schema = PatchModel.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "MRE patch"
    variants = [node_schema(registry.types[name]) for name in registry.names()]
    module_types = {"anyOf": [{"pattern": r"(\.ya?ml$)|/"}]}
    names = sorted(registry.modules())
    if names:
        module_types["anyOf"].append({"enum": names})
    variants.append({"title": "module", "type": "object", "required": ["type"],
                     "properties": {"type": dict(type="string", **module_types,
                                                 description="a module: patch file path or module name"),
                                    LAYOUT_KEY: LAYOUT}})
    schema["properties"]["nodes"] = {
        "type": "object", "description": "node id -> {type, pin values}",
        "propertyNames": {"pattern": f"^{ID_PATTERN}$"},
        "additionalProperties": {"oneOf": variants},
    }
    pin = r"[A-Za-z_][A-Za-z0-9_\-]*\.[A-Za-z_][A-Za-z0-9_]*"
    schema["properties"]["links"]["items"] = {"type": "string", "pattern": rf"^\s*{pin}\s*->\s*{pin}\s*$"}
    return schema
