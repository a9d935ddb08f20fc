"""SHOWING it: the campaign report, one room a stage of its own flow.

:mod:`.compute` (run files -> analysed RunReports and the campaign's judgements, in worker
processes), :mod:`.render` (html, plots, report.json/summary.csv, terminal: renders computed
data, never analyses), :mod:`.tools` (the side commands: analyze, compare, ls, export). Shared
below them: :mod:`.model` (what is rendered), :mod:`.metrics` (metric names and units),
:mod:`.tables` (which columns a table has), :mod:`.reduce` (spectra to plot size by mean power),
:mod:`.files` (atomic writing). :mod:`.service` is the ``benchctl report`` use-case that joins
them; :mod:`.progress` its progress line. Documentation: docs/report.md.
"""
