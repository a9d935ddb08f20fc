"""The Python API (docs/api.md): run files, reports and curves as xarray / pandas objects.

The last stage of the flow: it may use every stage below it, and nothing but
``benchctl/__init__`` imports it. Names resolve on first use (xarray and pandas are imported
then), so ``import benchctl`` and the CLI's start-up stay light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["analyze_run", "analyze_samples", "open_curves", "open_report", "open_run"]


def __getattr__(name: str) -> Any:
    if name == "open_run":
        from benchctl.api.files import open_run as value
    elif name == "open_curves":
        from benchctl.api.files import open_curves as value
    elif name == "open_report":
        from benchctl.api.frame import open_report as value
    elif name == "analyze_samples":
        from benchctl.analysis import analyze_samples as value
    elif name == "analyze_run":
        from benchctl.analysis import analyze_run as value
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
