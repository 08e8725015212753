"""Import the built-in sub-packages from a source checkout.

Installed, ``nodes/``, ``shaders/`` and ``patches/`` are sub-packages of ``mre_graph``. In a
source checkout they sit beside it, so whenever the checkout itself comes first on ``sys.path``
(Python run in it without an install, or Ray's workers, which put the driver's working folder
first) ``mre_graph.nodes`` & co. would not resolve. This finder, consulted after the normal
ones, maps exactly those three names to the checkout's folders.
"""
from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from pathlib import Path

SUBPACKAGES = ("nodes", "shaders", "patches")


class CheckoutFinder(importlib.abc.MetaPathFinder):
    def __init__(self, checkout: Path):
        self.checkout = checkout

    def find_spec(self, fullname: str, path=None, target=None):
        package, _, sub = fullname.partition(".")
        if package != "mre_graph" or sub not in SUBPACKAGES:
            return None
        folder = self.checkout / sub
        return importlib.util.spec_from_file_location(fullname, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])


def install() -> None:
    """Add the finder when this package is the ``mre_graph/`` folder of a source checkout."""
    package_dir = Path(__file__).resolve().parent
    checkout = package_dir.parent
    if (package_dir / "nodes").exists() or not (checkout / "pyproject.toml").is_file():
        return
    if not all((checkout / sub / "__init__.py").is_file() for sub in SUBPACKAGES):
        return
    if not any(isinstance(f, CheckoutFinder) for f in sys.meta_path):
        sys.meta_path.append(CheckoutFinder(checkout))
