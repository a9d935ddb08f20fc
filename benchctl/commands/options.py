"""Command-line options shared by several commands (one definition, one help text)."""

from __future__ import annotations

from typing import Annotated

import typer

#: ``--set KEY=VALUE`` (repeatable): one analysis setting
#: (benchctl.report.compute.options.parse_sets)
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="override an analysis setting: key=value (repeatable)"),
]

#: ``--filter NAME[:k=v,...]`` (repeatable): one noise-reduction filter, added after the
#: campaign's own ``analysis.filters`` (benchctl.report.compute.options.parse_filters)
FilterOption = Annotated[
    list[str] | None,
    typer.Option("--filter", help="add a noise-reduction filter NAME[:k=v,...] "
                 "(rls, lms, kalman, wavelet; repeatable), analysed after the "
                 "campaign's own analysis.filters (--set filters=[] drops those first)"),
]

#: ``--no-cache``: analyse every run again, neither reading nor writing the result cache
#: (benchctl.report.compute.cache)
NoCacheOption = Annotated[
    bool,
    typer.Option("--no-cache", help="analyse every run again: neither reuse nor store results "
                 "in RESULTS_DIR/.cache"),
]
