# One command each: `make demo` runs the main job on the bundled sample, `make test` runs the tests.
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -ec
# pip's machine-wide config names find-links folders that may be absent; their warnings are noise.
QUIET_PIP := 2>&1 | { grep -v '^WARNING: Location' || true; }
VENV ?= .venv
PY := $(VENV)/bin/python
export PYOPENGL_PLATFORM := egl
export TMT_CACHE_DIR ?= $(CURDIR)/.cache/tmt

.PHONY: help setup setup-train demo test lint bench clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-12s %s\n", $$1, $$2}'

$(VENV)/.installed: requirements.lock pyproject.toml package.json scripts/setup-system.sh
	scripts/setup-system.sh
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip $(QUIET_PIP)
	$(PY) -m pip install -q -r requirements.lock $(QUIET_PIP)
	$(PY) -m pip install -q --no-deps --no-build-isolation -e . $(QUIET_PIP)
	npm ci --no-audit --no-fund --silent
	touch $@

setup: $(VENV)/.installed  ## install system packages, the venv (from the lock file) and npm tools

$(VENV)/.installed-train: $(VENV)/.installed requirements-train.lock
	$(PY) -m pip install -q -r requirements-train.lock $(QUIET_PIP)
	touch $@

setup-train: $(VENV)/.installed-train  ## add the training group (torch CPU wheel, onnx)

demo: setup  ## run the main job on the bundled sample
	$(VENV)/bin/tmt demo --out out/demo

test: setup-train  ## run the test suite (the training smoke tests need torch)
	$(PY) -m pytest -q

lint:  ## ruff on the package and tests
	$(VENV)/bin/ruff check tmt training services api worker export tests

bench: setup  ## world benchmarks: shapes/s, renders/s (JSON under out/bench/)
	$(VENV)/bin/tmt bench shapes
	$(VENV)/bin/tmt bench render

clean:  ## remove build outputs and caches (not the venv)
	rm -rf out .cache .pytest_cache
