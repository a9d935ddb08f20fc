"""The report's figures as inline SVG: run (per-run figures), sweep (update rate vs ODR, comb
spacing vs baud), campaign (across runs) and filters (noise-reduction filters); spectra are
reduced to plot size by mean power (:mod:`benchctl.report.reduce`).
"""
