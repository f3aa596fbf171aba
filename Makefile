# Quick start:  make demo   (the simulated cup-rearrangement demo)
#               make test   (lint + the test suite)
# Both create .venv and install everything they need on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test test-icp lint demo bench clean lerobot-venv

$(VENV)/.installed: pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# CPU build first: an unpinned torch would pull a multi-GB CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

install: $(VENV)/.installed

# LeRobot in its own Python 3.12 environment (it cannot share afford's 3.11 one); the
# LeRobot tests (tests/data/test_data_lerobot.py, -m lerobot) run with it. Kept until
# scripts/lerobot-requirements.txt changes; `make clean` removes it.
LEROBOT_VENV ?= .venv-lerobot
PYTHON312 ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.12*/bin/python3.12) \
	$(shell python3.12 -c 'import sys; print(sys.executable)' 2>/dev/null))
$(LEROBOT_VENV)/.installed: scripts/lerobot-requirements.txt
	@test -n "$(PYTHON312)" || { echo "make lerobot-venv: no python3.12 found (set PYTHON312=/path/to/python3.12)"; exit 1; }
	rm -rf $(LEROBOT_VENV)
	$(PYTHON312) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -m pip install -q --upgrade pip
	$(LEROBOT_VENV)/bin/python -m pip install -q -r scripts/lerobot-requirements.txt
	touch $@

lerobot-venv: $(LEROBOT_VENV)/.installed

lint: install
	$(VENV)/bin/ruff check src tests benchmarks

test: lint lerobot-venv
	AFFORD_LEROBOT_PYTHON=$(abspath $(LEROBOT_VENV))/bin/python $(PY) -m pytest -q -n 2

# The open3d ICP backend (extra `icp`, about 900 MB) is not in `dev`; CI runs its test here.
test-icp: install
	$(PY) -m pip install -q -e '.[icp]'
	$(PY) -m pytest -q -rs tests/perception/test_geometry.py -k open3d

demo: install
	$(VENV)/bin/afford demo

bench: install
	$(VENV)/bin/afford bench --help

clean:
	rm -rf $(VENV) $(LEROBOT_VENV) .pytest_cache .ruff_cache
