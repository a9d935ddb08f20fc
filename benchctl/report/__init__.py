"""The campaign report: results of the analysis rendered as HTML, JSON, CSV and a terminal table.

Modules: :mod:`.model` (what is rendered), :mod:`.metrics` (metric names and units),
:mod:`.analyse`/:mod:`.compute` (run file -> analysis library -> named metrics),
:mod:`.build` (tables), :mod:`.plots` (SVG figures), :mod:`.html`, :mod:`.writers` (JSON/CSV),
:mod:`.terminal`, :mod:`.service` (the ``benchctl report`` use-case), :mod:`.single`
(``benchctl analyze``). The batch runner is :mod:`benchctl.report.compute.batch`; limits:
:mod:`benchctl.report.compute.limits`. Documentation: docs/report.md.
"""
