"""Re-exports of a package imported on first use (PEP 562).

A package's ``__init__`` names its public objects without importing their modules, so that
importing one light submodule (e.g. the settings for ``benchctl validate``) does not load
scipy.signal, scipy.stats or numba.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(package: str, names: dict[str, str]) -> tuple[
        Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``; ``names`` maps each public name to
    the module that defines it, relative to ``package`` (``".deviation"``) or absolute."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> Any:
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__
