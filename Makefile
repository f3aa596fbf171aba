# Quick start:  make demo   (the simulated cup-rearrangement demo)
#               make test   (lint + the test suite)
# Both create .venv and install everything they need on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test test-icp lint demo bench clean

$(VENV)/.installed: pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# CPU build first: an unpinned torch would pull a multi-GB CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

install: $(VENV)/.installed

lint: install
	$(VENV)/bin/ruff check src tests benchmarks

test: lint
	$(PY) -m pytest -q -n 2

# The open3d ICP backend (extra `icp`, about 900 MB) is not in `dev`; CI runs its test here.
test-icp: install
	$(PY) -m pip install -q -e '.[icp]'
	$(PY) -m pytest -q -rs tests/perception/test_geometry.py -k open3d

demo: install
	$(VENV)/bin/afford demo

bench: install
	$(VENV)/bin/afford bench --help

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
