"""Node registry: built-in and third-party nodes arrive the same way.

Sources, in order: the ``mre_graph.nodes`` entry-point group (the built-in nodes
are one of its entries), then plugin folders (``--plugins DIR`` and the
``MRE_PLUGIN_PATH`` variable). A plugin folder holds Python files with Node
subclasses, and may hold GLSL (in the folder or its ``shaders/``) and modules
(YAML, in the folder or its ``modules/``). Two sources defining one type name is
an error naming both.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import os
import pkgutil
import re
import shlex
import sys
import traceback
from importlib.metadata import entry_points
from pathlib import Path
from types import ModuleType
from typing import Iterable

from .errors import Code, Diagnostic, Location, MreError, display_path
from .node import API_VERSION, Node
from .resources import resource_dir

ENTRY_POINT_GROUP = "mre_graph.nodes"
BUILTIN = "mre_graph.nodes"  # the built-in nodes' package: loaded by name, like any plugin's
PLUGIN_PATH_ENV = "MRE_PLUGIN_PATH"


class Registry:
    """Node types by name, plus the shader and module search paths their sources bring."""

    def __init__(self) -> None:
        self.types: dict[str, type[Node]] = {}
        self.shader_dirs: list[Path] = [resource_dir("shaders")]
        self.module_dirs: list[Path] = [resource_dir("patches") / "modules"]
        self.plugin_dirs: list[Path] = []

    def register(self, cls: type[Node], source: str, plugin: str | None = None) -> None:
        """Add a node type found at ``source``; ``plugin`` names the plugin it came with (None:
        built in), as ``mre nodes`` shows it."""
        name = cls.type_name
        existing = self.types.get(name)
        if existing is cls:
            return
        if existing is not None:
            raise MreError(f"node type '{name}' is defined twice: by {existing.source} and by {source}",
                           code=Code.DUPLICATE_TYPE)
        cls.source = source
        cls.plugin = plugin
        self.types[name] = cls

    def get(self, name: str) -> type[Node] | None:
        return self.types.get(name)

    def __contains__(self, name: str) -> bool:
        return name in self.types

    def names(self) -> list[str]:
        return sorted(self.types)

    # -- discovery ------------------------------------------------------------------------
    def load_entry_points(self) -> set[str]:
        """Register the nodes of every installed plugin; returns the entry points' names."""
        names = set()
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: (e.name != "builtin", e.name)):
            where = f"entry point '{ep.name} = {ep.value}'"
            try:
                obj = ep.load()
            except (Exception, SystemExit) as exc:
                raise MreError(f"cannot load node plugin {where}: {type(exc).__name__}: {exc}") from None
            plugin = None if ep.name == "builtin" else ep.value.split(":")[0].split(".")[0]
            for cls in _classes_from(obj):
                self.register(cls, f"{where} ({cls.__module__})", plugin)
            names.add(ep.name)
        return names

    def load_plugin_dir(self, folder: str | Path) -> None:
        folder = Path(folder)
        if not folder.is_dir():
            raise MreError(Diagnostic("plugin folder not found", Location(str(folder)), code=Code.FILE_NOT_FOUND))
        folder = folder.resolve()
        if folder in self.plugin_dirs:
            return
        self.plugin_dirs.append(folder)
        for sub in (folder, folder / "shaders"):
            if sub.is_dir() and sub not in self.shader_dirs:
                self.shader_dirs.append(sub)
        for sub in (folder / "modules", folder):
            if sub.is_dir() and sub not in self.module_dirs:
                self.module_dirs.append(sub)
        self._load_materials(folder)
        tag = hashlib.sha1(str(folder).encode()).hexdigest()[:10]
        for path in sorted(folder.glob("*.py")):
            if path.name.startswith("_"):
                continue
            module = _import_file(path, f"mre_plugin_{tag}_{path.stem}")
            _check_api(module, str(path))
            for cls in _classes_from(module):
                self.register(cls, f"plugin file {path}", f"{folder.name}/")

    def _load_materials(self, folder: Path) -> None:
        """A node type for each material shader of the folder that declares parameters (unless
        a folder earlier on the shader path has a shader of that name: that one is drawn)."""
        from .gl.shaders import ShaderLibrary
        from .materials import material_node_types
        own = [d for d in (folder, folder / "shaders") if d in self.shader_dirs]
        earlier = {p.stem for d in self.shader_dirs if d not in own for p in d.glob("*.glsl")}
        for cls, path in material_node_types(own, ShaderLibrary(self.shader_dirs), skip=earlier):
            self.register(cls, f"material shader {path}", f"{folder.name}/")

    def modules(self) -> dict[str, Path]:
        """Module patches usable by name (a patch that exposes inputs or outputs), first found wins."""
        from .patch import load_patch_file
        found: dict[str, Path] = {}
        for folder in self.module_dirs:
            for path in sorted([*folder.glob("*.yaml"), *folder.glob("*.yml")]):
                if path.stem in found or path.stem in self.types:
                    continue
                try:
                    spec = load_patch_file(path)
                except MreError:
                    continue
                if spec.inputs or spec.outputs:
                    found[path.stem] = path
        return found

    def help_patch(self, name: str) -> Path | None:
        """The help patch of a node type or module: ``help/NAME.yaml`` beside the shipped patches,
        in a plugin folder, or in the package of the type's code (an entry-point plugin)."""
        for folder in [resource_dir("patches"), *self.plugin_dirs, *_package_dirs(self.types.get(name))]:
            candidate = folder / "help" / f"{name}.yaml"
            if candidate.is_file():
                return candidate
        return None

    def find_module(self, name: str) -> Path | None:
        """A module patch by name (``VSMShadow`` -> ``VSMShadow.yaml`` on the module path)."""
        for folder in self.module_dirs:
            for candidate in (folder / f"{name}.yaml", folder / f"{name}.yml"):
                if candidate.is_file():
                    return candidate
        return None


def _package_dirs(cls: type[Node] | None) -> list[Path]:
    """The folders of a node class's module and of the packages above it (innermost first)."""
    if cls is None:
        return []
    dirs: list[Path] = []
    parts = cls.__module__.split(".")
    for i in range(len(parts), 0, -1):
        module = sys.modules.get(".".join(parts[:i]))
        file = getattr(module, "__file__", None)
        if file and Path(file).parent not in dirs:
            dirs.append(Path(file).parent)
    return dirs


MAX_HINT_BYTES = 1024 * 1024  # plugin files larger than this are not searched for a hint


def unloaded_plugin_hint(name: str, base_dir: Path) -> str | None:
    """For an unknown node type: ' (defined in plugins/x.py: load it with --plugins plugins)'
    when a plugin file in ``base_dir`` or its ``plugins/`` (not loaded) has ``class NAME(``;
    a text search, nothing is imported."""
    pattern = re.compile(rf"^\s*class\s+{re.escape(name)}\s*\(", re.MULTILINE)
    for folder in (base_dir / "plugins", base_dir):
        try:
            files = sorted(folder.glob("*.py"))
        except OSError:
            continue
        for path in files:
            try:
                if path.name.startswith("_") or path.stat().st_size > MAX_HINT_BYTES:
                    continue
                text = path.read_text(encoding="utf-8", errors="replace")
            except OSError:
                continue
            if pattern.search(text):
                return (f" (defined in {display_path(path)}: load it with "
                        f"--plugins {shlex.quote(display_path(folder))})")
    return None


def _import_file(path: Path, module_name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(module_name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        del sys.modules[module_name]
        raise MreError(Diagnostic(f"cannot load plugin: syntax error: {exc.msg}",
                                  Location(str(path), exc.lineno, exc.offset), code=Code.PLUGIN_ERROR)) from None
    except BaseException as exc:  # SystemExit and KeyboardInterrupt at import time too
        del sys.modules[module_name]
        if isinstance(exc, KeyboardInterrupt):
            raise
        frame = next((f for f in reversed(traceback.extract_tb(exc.__traceback__))
                      if Path(f.filename) == path), None)
        loc = Location(str(path), frame.lineno if frame else None)
        what = f"it called sys.exit({exc.code!r})" if isinstance(exc, SystemExit) else f"{type(exc).__name__}: {exc}"
        raise MreError(Diagnostic(f"cannot load plugin: {what}", loc, code=Code.PLUGIN_ERROR)) from None
    return module


def _check_api(module: ModuleType, where: str) -> None:
    wanted = getattr(module, "MRE_API", None)
    if wanted is None:
        return
    if str(wanted).split(".")[0] != API_VERSION.split(".")[0]:
        since = (" (since 2.0 a node declares its texture outputs before it runs: add declare() to such "
                 "nodes, see docs/plugins.md, and set MRE_API = \"2\")" if str(wanted).split(".")[0] == "1" else "")
        raise MreError(Diagnostic(f"plugin needs node API {wanted}, this engine has {API_VERSION}{since}",
                                  Location(where), code=Code.PLUGIN_API))


def _classes_from(obj: object) -> Iterable[type[Node]]:
    """Node classes defined in a module (and its sub-modules, for a package) or listed directly."""
    if isinstance(obj, ModuleType):
        _check_api(obj, obj.__name__)
        found = [c for _, c in inspect.getmembers(obj, inspect.isclass)
                 if issubclass(c, Node) and c is not Node and c.__module__ == obj.__name__
                 and not c.__dict__.get("abstract", False)]
        if hasattr(obj, "__path__"):
            for info in pkgutil.iter_modules(obj.__path__, obj.__name__ + "."):
                if not info.name.rsplit(".", 1)[-1].startswith("_"):
                    found += list(_classes_from(importlib.import_module(info.name)))
        return found
    if isinstance(obj, (list, tuple)):
        return [c for c in obj if inspect.isclass(c) and issubclass(c, Node)]
    if inspect.isclass(obj) and issubclass(obj, Node):
        return [obj]
    if callable(obj):
        return _classes_from(obj())
    raise MreError(f"node plugin entry point gave {type(obj).__name__}, expected a module or node classes")


def build_registry(plugin_dirs: Iterable[str | Path] = (), installed: bool = True) -> Registry:
    """The registry of all installed nodes plus those in the given plugin folders
    (``installed=False``: the built-in nodes only, no entry points, no MRE_PLUGIN_PATH)."""
    registry = Registry()
    loaded = registry.load_entry_points() if installed else set()
    if "builtin" not in loaded:  # built-ins only, or a source checkout that was never installed
        for cls in _classes_from(importlib.import_module(BUILTIN)):
            registry.register(cls, f"built-in ({cls.__module__})")
    env = [p for p in os.environ.get(PLUGIN_PATH_ENV, "").split(os.pathsep) if p] if installed else []
    for folder in [*env, *plugin_dirs]:
        registry.load_plugin_dir(folder)
    return registry
