"""benchctl.report.render — SHOWING the report: html (page, filters), plots (run, campaign,
filters, reduce), writers (report.json, summary.csv, atomic files) and terminal. Renderers take
computed data (:mod:`benchctl.report.model`) and never analyse.
"""
