"""The report's figures as inline SVG: run (per-run figures), campaign (across runs), filters
(noise-reduction filters) and reduce (spectra reduced to plot size by mean power).
"""
