"""The report's figures as inline SVG: run (per-run figures), campaign (across runs) and
filters (noise-reduction filters); spectra are reduced to plot size by mean power
(:mod:`benchctl.report.reduce`).
"""
