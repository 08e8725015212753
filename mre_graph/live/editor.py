"""The live page's write path: pin edits written back into the patch file in place.

Every write needs the per-run token that ``mre watch --serve`` prints in its URL and an
``Origin`` that is the server's own (a page elsewhere can neither read the token nor forge
the header from a browser); bodies are small, writes are rate-limited, and an edit made
against text the file no longer holds is refused (``edit-conflict``) so that neither side is
lost. The file change then reaches the render loop like any save.
"""
from __future__ import annotations

import secrets
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..edits import text_digest, write_edit, write_pin
from ..patch_edits import EDITS
from ..errors import Code, Diagnostic, Location, MreError

MAX_BODY_BYTES = 16 * 1024
WRITES_PER_SECOND = 20.0
BURST = 40
FRAMES_PER_SECOND = 240.0  # time-control requests (a scrub sends one per move; the loop renders the latest)


@dataclass
class RateLimit:
    """A token bucket: ``rate`` takes a second, bursts of ``burst``."""

    rate: float
    burst: float
    allowance: float = -1.0  # starts full
    checked: float = field(default_factory=time.monotonic)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def __post_init__(self) -> None:
        if self.allowance < 0:
            self.allowance = self.burst

    def take(self) -> bool:
        with self._lock:
            now = time.monotonic()
            self.allowance = min(self.burst, self.allowance + (now - self.checked) * self.rate)
            self.checked = now
            if self.allowance < 1.0:
                return False
            self.allowance -= 1.0
            return True


@dataclass
class Editor:
    """Writes pin edits into one patch file (``plugins``: the run's plugin folders, for checking)."""

    path: Path
    plugins: list = field(default_factory=list)
    token: str = field(default_factory=lambda: secrets.token_urlsafe(18))
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    writes: RateLimit = field(default_factory=lambda: RateLimit(WRITES_PER_SECOND, BURST))
    frames: RateLimit = field(default_factory=lambda: RateLimit(FRAMES_PER_SECOND, FRAMES_PER_SECOND))
    _registry: Any = None

    @property
    def registry(self):
        if self._registry is None:
            from ..registry import build_registry
            self._registry = build_registry(self.plugins)
        return self._registry

    def authorised(self, token: str | None) -> bool:
        return token is not None and secrets.compare_digest(token.encode(), self.token.encode())

    def source(self) -> dict:
        text = self.path.read_text(encoding="utf-8")
        return {"file": self.path.name, "text": text, "sha256": text_digest(text)}

    def set_pin(self, node: str, pin: str, value: Any, base: str | None) -> dict:
        """Write the edit (MreError: refused, the file untouched); returns the new source's digest."""
        if not isinstance(node, str) or not isinstance(pin, str) or not node or not pin:
            raise MreError(Diagnostic("an edit names a node and a pin", Location(str(self.path)),
                                      code=Code.BAD_ARGUMENT))
        with self._lock:  # one write at a time: each edit is checked against what the last one wrote
            new = write_pin(self.path, node, pin, value, base=base, registry=self.registry)
        return {"ok": True, "sha256": text_digest(new)}

    def edit(self, op: str, fields: dict, base: str | None) -> dict:
        """Patch the file: ``op`` one of :data:`..patch_edits.EDITS` with its ``fields`` (add,
        remove or rename a node, add or remove a link); checked as ``mre validate`` checks a
        patch before anything is written (MreError: refused, the file untouched)."""
        entry = EDITS.get(op) if isinstance(op, str) else None
        if entry is None or not isinstance(fields, dict):
            raise MreError(Diagnostic(f"an edit's op is one of {', '.join(EDITS)}", Location(str(self.path)),
                                      code=Code.BAD_ARGUMENT))
        change, names = entry
        args = [fields.get(name) for name in names]
        about = fields.get("node") or fields.get("dst")
        with self._lock:
            new = write_edit(self.path, lambda text: change(text, *args, file=str(self.path)), base, self.registry,
                             node=about if isinstance(about, str) else None)
        return {"ok": True, "sha256": text_digest(new)}

    def types(self) -> dict:
        """The node types an edit may add (plugins' included, marked), with their help and pins,
        the modules by name, and which output types each input type takes (the engine's rule)."""
        from ..help import module_info, node_info
        from ..pins import TYPES

        registry = self.registry
        types = [node_info(registry.types[name], registry) for name in registry.names()]
        modules = [dict(module_info(name, path, registry), type=name, category="Modules")
                   for name, path in registry.modules().items()]
        accepts = {name: [other for other, t in TYPES.items() if pin_type.accepts(t)] for name, pin_type in TYPES.items()}
        return {"types": [{k: info.get(k) for k in ("type", "category", "doc", "plugin", "inputs", "outputs")}
                          for info in types + modules], "accepts": accepts}

    def pins(self) -> dict:
        """The patch's own nodes with their input pins as controls need them: type, value (the
        file's, else the default), range, choices, help, and the link that drives a linked pin."""
        from ..patch import load_patch_text

        text = self.path.read_text(encoding="utf-8")
        spec = load_patch_text(text, str(self.path), base_dir=self.path.parent)
        linked = {(link.dst, link.dst_pin): f"{link.src}.{link.src_pin}" for link in spec.links}
        nodes = []
        for node_id, node in spec.nodes.items():
            cls = self.registry.get(node.type)
            if cls is None:
                continue
            pins = []
            for name, decl in cls.pins.inputs.items():
                value = node.values.get(name, decl.default)
                pins.append({"name": name, "type": decl.type.name, "doc": decl.doc,
                             "value": _jsonable(value), "set": name in node.values,
                             "min": decl.min, "max": decl.max, "choices": list(decl.choices),
                             "linked": linked.get((node_id, name))})
            nodes.append({"id": node_id, "type": node.type, "pins": pins})
        return {"sha256": text_digest(text), "nodes": nodes}


    def graph(self, module: str | None = None) -> dict:
        """The patch file's nodes (with their pins, which outputs are textures, which pins are spreads,
        and ``at``), its links, and each node's layer for an automatic layout (the longest chain of
        links leading to it). ``module``: the inner patch of that module node instead (``a/b`` for a
        module inside a module), read-only, with the file it comes from."""
        from ..patch import load_patch_text

        text = self.path.read_text(encoding="utf-8")
        spec = load_patch_text(text, str(self.path), base_dir=self.path.parent)
        if not module:
            return dict(self._graph_of(spec), sha256=text_digest(text))
        for step in module.split("/"):
            node = spec.nodes.get(step)
            path = self._module_file(node.type, Path(spec.file).parent) if node is not None else None
            if path is None:
                raise MreError(Diagnostic(f"'{module}': '{step}' is not a module node of this patch",
                                          Location(str(self.path)), code=Code.BAD_ARGUMENT))
            spec = load_patch_text(path.read_text(encoding="utf-8"), str(path), base_dir=path.parent)
        return dict(self._graph_of(spec), sha256=text_digest(text), module=module, file=Path(spec.file).name)

    def _module_file(self, type_name: str, base_dir: Path) -> Path | None:
        """The patch file a module node's type names (a path beside its patch, or one by name)."""
        from ..graph import is_module_path
        if self.registry.get(type_name) is not None:
            return None
        if is_module_path(type_name):
            candidate = base_dir / type_name
            return candidate if candidate.is_file() else None
        return self.registry.find_module(type_name)

    def _graph_of(self, spec) -> dict:
        from ..pins import holds_gpu_value

        links = [{"src": link.src, "src_pin": link.src_pin, "dst": link.dst, "dst_pin": link.dst_pin}
                 for link in spec.links if link.src in spec.nodes and link.dst in spec.nodes]
        layer = {node_id: 0 for node_id in spec.nodes}
        for _ in range(len(spec.nodes)):  # longest path, by relaxation (a cycle stops at the bound)
            changed = False
            for link in links:
                if layer[link["dst"]] < layer[link["src"]] + 1:
                    layer[link["dst"]] = layer[link["src"]] + 1
                    changed = True
            if not changed:
                break
        nodes = []
        for node_id, node in spec.nodes.items():
            cls = self.registry.get(node.type)
            inputs = list(cls.pins.inputs) if cls else sorted({l["dst_pin"] for l in links if l["dst"] == node_id})
            outputs = list(cls.pins.outputs) if cls else sorted({l["src_pin"] for l in links if l["src"] == node_id})
            textures = [name for name, out in cls.pins.outputs.items() if holds_gpu_value(out.type.name)] if cls else []
            spreads = [name for name, d in [*cls.pins.inputs.items(), *cls.pins.outputs.items()] if d.spread] \
                if cls else []
            nodes.append({"id": node_id, "type": node.type, "module": cls is None, "layer": layer[node_id],
                          "at": list(node.at) if node.at else None, "inputs": inputs, "outputs": outputs,
                          "textures": textures, "spreads": spreads,
                          "output_types": {name: out.type.name for name, out in cls.pins.outputs.items()} if cls else {}})
        return {"nodes": nodes, "links": links}


def _jsonable(value: Any) -> Any:
    """A pin's value as JSON gives it (tuples as lists; a missing default as null)."""
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value if not (isinstance(value, float) and value != value) else None
    return None
