# Two commands on a fresh machine: `make demo` and `make test`. Everything lands in .venv
# (Python) and node_modules (the MicroPython WebAssembly port), installed from the registries.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PY     := $(BIN)/python
STAMP  := $(VENV)/.installed
NODE_STAMP := node_modules/.installed

.PHONY: venv test test-mpy test-wasm demo bench flash clean

PORT  ?= /dev/ttyACM0
BOARD ?= pico
LUT   ?= $(wildcard lut0.bin)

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

test-mpy: venv
	MICROPYPATH=$(CURDIR):.frozen $(BIN)/micropython tests/core/runner.py

test-wasm: venv
	node tests/wasm/run.mjs tests/core/runner.py

flash: venv
	$(PY) host/flash.py --port $(PORT) --board $(BOARD) $(foreach f,$(LUT),--lut $(f))

demo: venv
	$(PY) -m sim.demo

bench: venv
	$(PY) tools/bench.py --out BENCHMARKS.md

clean:
	rm -rf $(VENV) node_modules results build .pytest_cache .hypothesis
