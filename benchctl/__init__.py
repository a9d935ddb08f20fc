"""benchctl: declarative test-bench orchestration for MEMS accelerometer noise studies.

Data flows one way: campaign file -> run specs -> bench (transport -> protocol -> device)
-> run files (HDF5) -> analysis results -> report.
"""

__version__ = "0.1.0"
