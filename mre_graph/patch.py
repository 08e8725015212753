"""The patch file format (version 1): nodes with pin values, links and outputs.

    mre: 1
    settings: {size: [640, 360], fps: 30}
    nodes:
      img: {type: LoadImage, path: photo.exr}
      exp: {type: Exposure, stops: 1.5}
    links:
      - img.output -> exp.input
    outputs:
      image: exp.output

A module is a patch that also declares ``inputs`` (exposed input name -> the
inner pin(s) it feeds) and ``outputs``; it is used as a node type by file path
or by name.
"""
from __future__ import annotations

import math

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import Code, Diagnostic, Location, PatchError
from .yamldoc import SourceDoc
from .yamlsrc import load_yaml_file, load_yaml_text

FORMAT_VERSION = 1
ID_PATTERN = r"[A-Za-z_][A-Za-z0-9_\-]*"
_ID = re.compile(rf"^{ID_PATTERN}$")
_PIN_REF = re.compile(rf"^\s*({ID_PATTERN})\.([A-Za-z_][A-Za-z0-9_]*)\s*$")
_LINK = re.compile(rf"^\s*({ID_PATTERN})\.([A-Za-z_][A-Za-z0-9_]*)\s*->\s*({ID_PATTERN})\.([A-Za-z_][A-Za-z0-9_]*)\s*$")
# a link with another arrow ('=>', '-->', '>', '→'): read as meant, reported once
_ARROW_LINK = re.compile(rf"^\s*({ID_PATTERN})\.([A-Za-z_][A-Za-z0-9_]*)\s*([-=~]*[>→]|=)\s*"
                         rf"({ID_PATTERN})\.([A-Za-z_][A-Za-z0-9_]*)\s*$")


MAX_SIZE = 16384  # pixels a side, for every render size
Dim = Annotated[int, Field(ge=1, le=MAX_SIZE)]


class Settings(BaseModel):
    """Patch-wide settings."""

    model_config = ConfigDict(extra="forbid")
    size: tuple[Dim, Dim] = Field((640, 360), description="render size [width, height] in pixels")
    fps: float = Field(30.0, gt=0, allow_inf_nan=False, description="frames per second (Time, LFO)")
    frames: int | None = Field(None, ge=1, description="default number of frames for `mre render`")


class PatchModel(BaseModel):
    """The top level of a patch file (for validation and the JSON Schema)."""

    model_config = ConfigDict(extra="forbid")
    mre: Literal[1] = Field(description="patch format version")
    description: str = ""
    settings: Settings = Settings()
    nodes: dict[str, dict[str, Any]] = Field(default_factory=dict, description="node id -> {type, pin values}")
    links: list[str] = Field(default_factory=list, description="'src.pin -> dst.pin'")
    inputs: dict[str, str | list[str]] = Field(default_factory=dict,
                                               description="(modules) exposed input -> inner node.pin(s)")
    outputs: dict[str, str] = Field(default_factory=dict, description="output name -> node.pin")


@dataclass
class NodeSpec:
    id: str
    type: str
    values: dict[str, Any]
    loc: Location
    at: tuple[float, float] | None = None  # where the live page's graph draws it; the engine ignores it


LAYOUT_KEY = "at"  # a node's place in the page's graph: [x, y], kept in the patch, not a pin

@dataclass
class LinkSpec:
    src: str
    src_pin: str
    dst: str
    dst_pin: str
    loc: Location

    def __str__(self) -> str:
        return f"{self.src}.{self.src_pin} -> {self.dst}.{self.dst_pin}"


@dataclass
class PinRef:
    node: str
    pin: str
    loc: Location


@dataclass
class PatchSpec:
    """A parsed (not yet type-checked) patch or module."""

    doc: SourceDoc
    file: Path | None
    base_dir: Path
    settings: Settings
    description: str
    nodes: dict[str, NodeSpec] = field(default_factory=dict)
    links: list[LinkSpec] = field(default_factory=list)
    inputs: dict[str, list[PinRef]] = field(default_factory=dict)
    outputs: dict[str, PinRef] = field(default_factory=dict)
    errors: list[Diagnostic] = field(default_factory=list)  # reported with the graph's own

    def where(self, *path: Any, key: bool = False) -> Location:
        return self.doc.where(path, key=key)


def parse_patch(doc: SourceDoc, base_dir: Path | None = None) -> PatchSpec:
    """Check the top-level structure of a patch document; all problems are reported together."""
    errors: list[Diagnostic] = []
    data = doc.data
    if not isinstance(data, dict):
        raise PatchError(Diagnostic("a patch must be a mapping with keys mre, nodes, links, outputs",
                                    doc.where(()), code=Code.BAD_STRUCTURE))
    try:
        model = PatchModel.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors():
            loc = tuple(err["loc"])
            is_key = err["type"] == "extra_forbidden"
            if loc and loc[0] == "mre" and err["type"] in ("missing", "literal_error"):
                msg = f"the patch must start with 'mre: {FORMAT_VERSION}' (format version)"
            elif is_key:
                msg = f"unknown key '{loc[-1]}'"
            else:
                msg = _expected(loc, data)
            code = "format-version" if loc and loc[0] == "mre" else "unknown-key" if is_key else "bad-structure"
            errors.append(Diagnostic(msg, doc.where(loc, key=is_key), code=code))
        raise PatchError(*errors) from None

    file = Path(doc.file) if doc.file else None
    spec = PatchSpec(doc, file, base_dir or (file.parent if file else Path.cwd()),
                     model.settings, model.description)
    for node_id, body in model.nodes.items():
        loc = doc.where(("nodes", node_id), key=True)
        if not _ID.match(node_id):
            errors.append(Diagnostic(f"bad node id '{node_id}': use letters, digits, '_' and '-'", loc,
                                     code=Code.BAD_NODE_ID))
            continue
        type_name = body.get("type")
        if not isinstance(type_name, str) or not type_name:
            errors.append(Diagnostic("missing 'type' (the node type name or a module path)",
                                     doc.where(("nodes", node_id)), node=node_id, code=Code.MISSING_TYPE))
            continue
        values = {k: v for k, v in body.items() if k not in ("type", LAYOUT_KEY)}
        spec.nodes[node_id] = NodeSpec(node_id, type_name, values, loc, _layout(body, doc, node_id, errors))

    for i, text in enumerate(model.links):
        loc = doc.where(("links", i))
        match = _LINK.match(text)
        arrow = None if match else _ARROW_LINK.match(text)
        if arrow:  # kept as the link it means, so that its destination reports no missing input
            src, src_pin, sign, dst, dst_pin = arrow.groups()
            errors.append(Diagnostic(f"bad link '{text}': the arrow is '->', not '{sign}' "
                                     f"(write '{src}.{src_pin} -> {dst}.{dst_pin}')", loc, code=Code.BAD_LINK))
            spec.links.append(LinkSpec(src, src_pin, dst, dst_pin, loc=loc))
            continue
        if not match:
            errors.append(Diagnostic(f"bad link '{text}': write 'src_node.pin -> dst_node.pin'", loc,
                                     code=Code.BAD_LINK))
            continue
        spec.links.append(LinkSpec(*match.groups(), loc=loc))

    for name, target in model.inputs.items():
        targets = [target] if isinstance(target, str) else target
        refs = []
        for j, t in enumerate(targets):
            loc = doc.where(("inputs", name) if isinstance(target, str) else ("inputs", name, j))
            ref = _pin_ref(t, loc, errors, f"exposed input '{name}'")
            if ref:
                refs.append(ref)
        spec.inputs[name] = refs

    for name, target in model.outputs.items():
        ref = _pin_ref(target, doc.where(("outputs", name)), errors, f"output '{name}'")
        if ref:
            spec.outputs[name] = ref
    spec.errors = errors
    return spec


EXPECTED = {  # what each top-level field takes, said the way pin errors say it
    ("settings",): "a mapping of settings (size, fps, frames)",
    ("settings", "size"): "[width, height]: two whole numbers of pixels in 1..16384",
    ("settings", "fps"): "a finite number of frames per second > 0",
    ("settings", "frames"): "a whole number of frames >= 1",
    ("nodes",): "a mapping of node id -> {type: ..., pin: value}",
    ("links",): "a list of 'src_node.pin -> dst_node.pin' strings",
    ("inputs",): "a mapping of exposed input name -> 'node.pin' (or a list of them)",
    ("outputs",): "a mapping of output name -> 'node.pin'",
    ("description",): "a string",
}


def _layout(body: dict, doc: SourceDoc, node_id: str, errors: list[Diagnostic]) -> tuple[float, float] | None:
    """A node's ``at: [x, y]`` (two finite numbers), else a located error."""
    if LAYOUT_KEY not in body:
        return None
    at = body[LAYOUT_KEY]
    if (isinstance(at, list) and len(at) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                      and math.isfinite(v) for v in at)):
        return float(at[0]), float(at[1])
    errors.append(Diagnostic(f"'{LAYOUT_KEY}' is where the page's graph draws the node: two finite numbers "
                             f"[x, y], got {at!r}", doc.where(("nodes", node_id, LAYOUT_KEY)), node=node_id,
                             code=Code.BAD_STRUCTURE))
    return None


def _expected(loc: tuple, data: dict) -> str:
    """A structure error in the voice of pin errors: field, what it takes, what it got."""
    keys = tuple(p for p in loc if isinstance(p, str))
    what = EXPECTED.get(keys[:2]) or EXPECTED.get(keys[:1]) or "another value"
    got = data
    for part in keys[:2]:
        got = got.get(part) if isinstance(got, dict) else None
    shown = repr(got)
    return f"{'.'.join(keys[:2]) or 'patch'}: expected {what}, got {shown if len(shown) <= 60 else shown[:57] + '...'}"


def _pin_ref(text: str, loc: Location, errors: list[Diagnostic], what: str) -> PinRef | None:
    match = _PIN_REF.match(text)
    if not match:
        errors.append(Diagnostic(f"{what}: bad pin reference '{text}': write 'node.pin'", loc,
                                 code=Code.BAD_PIN_REF))
        return None
    return PinRef(match.group(1), match.group(2), loc)


def load_patch_file(path: str | Path) -> PatchSpec:
    return parse_patch(load_yaml_file(path))


def load_patch_text(text: str, file: str | None = None, base_dir: Path | None = None) -> PatchSpec:
    return parse_patch(load_yaml_text(text, file), base_dir)
