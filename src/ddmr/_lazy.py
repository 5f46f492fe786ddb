"""Names of a package imported on first use (PEP 562), written once for every package that
has them: ``__getattr__, __dir__ = exports(__name__, {name: submodule})``."""

from __future__ import annotations

import importlib
import sys


def exports(package: str, where: dict[str, str], modules: tuple[str, ...] = (), *, keep: bool = True):
    """``(__getattr__, __dir__)`` for ``package``: ``NAME`` is ``package.where[NAME].NAME``,
    imported when first asked for (and kept in the package's namespace unless ``keep`` is
    False), and each of ``modules`` is the subpackage of that name."""
    names = sorted(set(where) | set(modules))

    def __getattr__(name: str):
        if name in modules:
            return importlib.import_module(f".{name}", package)
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module}", package), name)
        if keep:
            setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return names

    return __getattr__, __dir__
