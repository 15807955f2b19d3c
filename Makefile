# armgen — every target bootstraps the virtual environment it needs.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.armgen-installed
BENCH_STAMP := $(VENV)/.armgen-bench-installed

.DEFAULT_GOAL := help
.PHONY: help setup derive check-generated test lint demo bench clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | expand -t 18

# constraints/generated.txt: the exact versions generated/ is made with (derive, check-generated, tests).
CONSTRAINTS := constraints/generated.txt

# setuptools prints a generic note at every editable install ("be careful with folders named like the
# package"): armgen maps its top-level folders into the armgen namespace, there is no such folder.
PIP := PYTHONWARNINGS="ignore:Editable installation" $(PY) -m pip

$(STAMP): pyproject.toml $(CONSTRAINTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -c $(CONSTRAINTS) -e '.[test,dev]'
	touch $@

$(BENCH_STAMP): $(STAMP)
	$(PIP) install --quiet -c $(CONSTRAINTS) -e '.[test,dev,bench]'
	touch $@

setup: $(STAMP)  ## create .venv and install armgen with its derive, test and dev (ruff) extras

derive: $(STAMP)  ## regenerate generated/ for every shipped robot
	$(PY) -m armgen.derive

check-generated: $(STAMP)  ## fail with a diff when generated/ is stale
	$(PY) -m armgen.derive --check
	@echo "generated/ is up to date"

test: $(STAMP)  ## run the test suite
	$(PY) -m pytest -q

lint: $(STAMP)  ## ruff, then the runtime's layering contract (import-linter, pyproject [tool.importlinter])
	$(PY) -m ruff check derive runtime testing tests bench
	$(VENV)/bin/lint-imports

demo: $(STAMP)  ## the main job on welding7: plan, simulate at 5 kHz and 166.67 Hz, size motors; writes out/
	$(PY) -m armgen.runtime.cli demo

bench: $(BENCH_STAMP)  ## benchmarks against CasADi SX C and Pinocchio (not part of test)
	$(PY) -m bench
	$(PY) -m bench --robot puma560 --only functions
	$(PY) -m bench --robot panda --only functions

clean:  ## remove the virtual environment and build caches (not generated/)
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
