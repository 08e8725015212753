"""Safe YAML loading that keeps where every value came from."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import Diagnostic, Location, PatchError

KeyPath = tuple  # ("nodes", "cam", "fov") or ("links", 3)


class Loader(yaml.SafeLoader):
    """The safe loader, also reading YAML 1.2 floats without a dot (``1e-6``) as numbers."""


Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                             list("-+0123456789"))


def parse_value(text: str):
    """A single YAML value (for ``--set NODE.PIN=VALUE``)."""
    return yaml.load(text, Loader=Loader)


@dataclass
class SourceDoc:
    """Plain Python data from a YAML file plus the location of each value and key."""

    data: Any
    file: str | None
    marks: dict[KeyPath, Location] = field(default_factory=dict)
    key_marks: dict[KeyPath, Location] = field(default_factory=dict)

    def where(self, path: KeyPath, key: bool = False) -> Location:
        """The location of a value (or its key), falling back to the nearest parent."""
        table = self.key_marks if key else self.marks
        path = tuple(path)
        while path:
            if path in table:
                return table[path]
            if path in self.marks:
                return self.marks[path]
            path = path[:-1]
        return self.marks.get((), Location(self.file, 1, 1))


def _loc(file: str | None, mark: yaml.Mark | None) -> Location:
    if mark is None:
        return Location(file)
    return Location(file, mark.line + 1, mark.column + 1)


def load_yaml_text(text: str, file: str | None = None) -> SourceDoc:
    """Parse YAML text with the safe loader, recording marks; duplicate keys are errors."""
    try:
        root = yaml.compose(text, Loader=Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid YAML"
        raise PatchError(Diagnostic(f"YAML syntax error: {problem}", _loc(file, mark), code="yaml-syntax")) from None
    except yaml.YAMLError as exc:
        raise PatchError(Diagnostic(f"YAML error: {exc}", Location(file), code="yaml-syntax")) from None
    doc = SourceDoc(None, file)
    errors: list[Diagnostic] = []
    constructor = Loader("")

    def build(node: yaml.Node, path: KeyPath) -> Any:
        doc.marks[path] = _loc(file, node.start_mark)
        if isinstance(node, yaml.MappingNode):
            constructor.flatten_mapping(node)
            out: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                key = constructor.construct_object(key_node, deep=True)
                if not isinstance(key, (str, int, float, bool)) or key is None:
                    errors.append(Diagnostic(f"mapping key must be a string, got {key!r}",
                                             _loc(file, key_node.start_mark), code="bad-key"))
                    continue
                key = str(key) if not isinstance(key, str) else key
                child = path + (key,)
                if key in out:
                    first = doc.key_marks[child]
                    errors.append(Diagnostic(f"duplicate key '{key}' (first defined at line {first.line})",
                                             _loc(file, key_node.start_mark), code="duplicate-key"))
                    continue
                doc.key_marks[child] = _loc(file, key_node.start_mark)
                out[key] = build(value_node, child)
            return out
        if isinstance(node, yaml.SequenceNode):
            return [build(item, path + (i,)) for i, item in enumerate(node.value)]
        try:
            return constructor.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            errors.append(Diagnostic(f"bad value: {exc}", _loc(file, node.start_mark), code="bad-value"))
            return None

    doc.data = build(root, ()) if root is not None else None
    if errors:
        raise PatchError(*errors)
    return doc


def load_yaml_file(path: str | Path) -> SourceDoc:
    """Read and parse a YAML file; a missing or unreadable file is a PatchError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PatchError(Diagnostic("file not found", Location(str(path)), code="file-not-found")) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PatchError(Diagnostic(f"cannot read file: {exc}", Location(str(path)), code="unreadable-file")) from None
    return load_yaml_text(text, str(path))
