"""The report's result cache: each run's analysed result, stored beside the run files.

``key`` (what a result depends on: run file identity, effective settings, code), ``codec``
(a RunReport as JSON + arrays, no pickle) and ``store`` (entries in ``<results dir>/.cache``,
atomic writes, every entry checked before use). docs/report.md, *Result cache*.
"""
