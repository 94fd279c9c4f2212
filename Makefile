# pairgrasp: `make demo` sets everything up and plans on the built-in demo; `make test` runs the tests.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup demo test bench clean

$(VENV)/.installed: pyproject.toml scripts/setup.sh
	sh scripts/setup.sh "$(PYTHON)" "$(VENV)"
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(VENV)/bin/pairgrasp demo --out demo-output

test: setup
	$(PY) -m pytest -q

bench: setup
	$(PY) benchmarks/bench_pairs.py

clean:
	rm -rf $(VENV) demo-output build *.egg-info
