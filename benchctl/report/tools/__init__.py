"""benchctl.report.tools — the side commands: analyze_run (``benchctl analyze RUN.h5``),
analyze_csv and csv_columns (``benchctl analyze FILE.csv``), compare, listing (``benchctl ls``),
export and kalibr (``benchctl export``).
"""
