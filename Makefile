# quad_bsmc: set-up, demo, tests and benchmarks. Every target keeps DDS discovery on this
# machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the caller set it).
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := $(CURDIR)/.venv
PY := $(VENV)/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export HOME ?= $(CURDIR)
export ROS_LOG_DIR ?= $(CURDIR)/.ros_log
export AMENT_PREFIX_PATH := $(VENV)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH),)
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache
export MPLBACKEND ?= Agg
SOURCES := $(shell find quad_sim quad_bsmc config -name '*.py' -o -name '*.yaml' -o -name '*.xml') setup.py setup.cfg package.xml resource/quad_bsmc

.PHONY: setup demo test bench clean
setup: $(VENV)/.installed

$(VENV)/bin/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || PYTHON=python3; \
	  $(PYTHON) -m venv $(VENV) 2>/dev/null || { \
	    echo 'python -m venv failed: installing python3-venv (Debian)'; \
	    apt-get update -q && apt-get install -y -q python3-venv && $(PYTHON) -m venv $(VENV); }

# The installer first, pinned: Debian 12's python3 -m venv brings pip 23.0.1 and no wheel, with
# which `pip install .` fell back to `setup.py install` and put the console scripts only in
# lib/quad_bsmc/ (setup.cfg's place for colcon), not in .venv/bin/ (29 tests failed on a clean
# checkout built with /usr/bin/python3.11, 2026-12-25). The package is then built with these
# (--no-build-isolation), not with whatever setuptools the index serves that day.
BUILD_TOOLS := pip==25.3 setuptools==80.9.0 wheel==0.45.1
$(VENV)/.deps: requirements.txt Makefile | $(VENV)/bin/python
	$(PY) -m pip install -q --disable-pip-version-check $(BUILD_TOOLS)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	touch $@

# numba's on-disk cache does not notice a change in a kernel another module calls, so a new
# install starts from an empty cache: its files (*.nbi, *.nbc) go, from $(NUMBA_CACHE_DIR) and
# from the package's __pycache__ (where numba writes without NUMBA_CACHE_DIR). The bytecode pip
# compiled stays: with PYTHONDONTWRITEBYTECODE=1 (set on the CI machines) nothing would write it
# again, and every node process compiled the package's sources at start, 0.2-0.4 s of CPU each
# (measured 2026-12-25, importing the four nodes' modules: 1.02-1.08 s without, 0.60-0.65 s with).
$(VENV)/.installed: $(VENV)/.deps $(SOURCES)
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	rm -rf build quad_bsmc.egg-info $(NUMBA_CACHE_DIR)
	find $(VENV)/lib -path '*site-packages/quad_*/__pycache__/*' -name '*.nb[ic]' -delete
	touch $@

demo: setup
	$(VENV)/bin/quad_bringup --scenario circle --law bsmc --bag-dir $(CURDIR)/bags

test: setup
	$(PY) -P -m pytest -q test

bench: setup
	$(PY) -P -m quad_bsmc.apps.bench
	$(PY) -P -m quad_bsmc.apps.bench_ga
	$(PY) -P -m quad_bsmc.apps.bench_sweep

clean:
	rm -rf $(VENV) build *.egg-info .numba_cache .ros_log
