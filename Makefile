# Two commands on a fresh machine: `make demo` and `make test`. Everything lands in .venv
# (Python) and node_modules (the MicroPython WebAssembly port), installed from the registries.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PY     := $(BIN)/python
STAMP  := $(VENV)/.installed
NODE_STAMP := node_modules/.installed

.PHONY: venv test demo bench clean

venv: $(STAMP) $(NODE_STAMP)

$(STAMP): requirements.txt requirements-plots.txt requirements-dev.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check --upgrade pip
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	@touch $@

$(NODE_STAMP): package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	@touch $@

test: venv
	$(PY) -m pytest -q

demo: venv
	$(PY) -m sim.demo

bench: venv
	$(PY) tools/bench.py --out BENCHMARKS.md

clean:
	rm -rf $(VENV) node_modules results build .pytest_cache .hypothesis
