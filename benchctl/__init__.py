"""benchctl: declarative test-bench orchestration for MEMS accelerometer noise studies.

Data flows one way: campaign file -> run specs -> bench (transport -> protocol -> device)
-> run files (HDF5) -> analysis results -> report.

The Python API (docs/api.md), resolved on first use so that ``import benchctl`` stays light:
:func:`open_run` (a run file as an xarray Dataset), :func:`open_report` (report.json as a
pandas DataFrame), :func:`open_curves` (curves.h5 as xarray Datasets), and the analysis
library's :func:`analyze_samples` and :func:`analyze_run`.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["__version__", "analyze_run", "analyze_samples", "open_curves", "open_report",
           "open_run"]
_API = frozenset(__all__) - {"__version__"}


def __getattr__(name: str) -> Any:
    if name in _API:
        from benchctl import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
