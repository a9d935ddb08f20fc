# Top-level entry points. README.md's two commands are `make demo` and `make test`.
# Both create/refresh a virtual environment in $(VENV) from pyproject.toml first.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
BENCHCTL := $(VENV)/bin/benchctl
PYTEST_ARGS ?=

.PHONY: venv demo test lint bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

venv: $(VENV)/.installed

## The main job: the USART baud sweep on the simulated paper bench, then its report.
demo: venv
	$(BENCHCTL) validate campaigns/baud_sweep.yaml
	$(BENCHCTL) run campaigns/baud_sweep.yaml --out results
	$(BENCHCTL) report results/baud_sweep/latest

## Lint + the whole test suite (python -m pytest; firmware tests build what they need).
test: venv lint
	$(PY) -m pytest $(PYTEST_ARGS)

lint: venv
	$(VENV)/bin/ruff check benchctl tests benchmarks

## Performance benchmarks (each prints ratios against a baseline measured in the same run).
bench: venv
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_capture.py
	$(PY) benchmarks/bench_oadev.py
	$(PY) benchmarks/bench_startup.py
	$(PY) benchmarks/bench_report.py
	$(PY) benchmarks/bench_report_cache.py

clean:
	rm -rf $(VENV) results firmware/build benchmarks/out
