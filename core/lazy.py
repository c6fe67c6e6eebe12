"""A package's names loaded when first used (PEP 562), so that a command importing one part of a
package does not pay for the rest at start-up (tests/test_startup.py)."""
from __future__ import annotations

import importlib
from collections.abc import Callable


def exports(package: str, where: dict[str, str], modules: tuple[str, ...] = ()) -> tuple[list[str], Callable,
                                                                                       Callable]:
    """(__all__, __getattr__, __dir__) for `package`: each name of `where` from the submodule it maps
    to, each of `modules` the submodule itself."""
    names = sorted(where) + sorted(modules)

    def __getattr__(name: str):
        if name in where:
            value = getattr(importlib.import_module(f".{where[name]}", package), name)
        elif name in modules:
            value = importlib.import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(importlib.import_module(package), name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(importlib.import_module(package))) | set(names))

    return names, __getattr__, __dir__
