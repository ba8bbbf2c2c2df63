# Two-command set-up:  make venv  &&  make test   (make sim runs the default scenario)
SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
# Touched after a successful install; anything it depends on changing re-installs.
STAMP  := $(VENV)/.installed

# -qq: errors only (this machine's pip config prints a warning per package otherwise).
PIP_QUIET ?= -qq
PYTEST_ARGS ?=
SIM_ARGS ?=
SIM_DURATION ?= 5.0
# make sim records to runs/<UTC date-time>.mcap; SIM_RECORD=path chooses the file,
# SIM_RECORD= (empty) records nothing.
ifeq ($(origin SIM_RECORD),undefined)
SIM_RECORD := runs/$(shell date -u +%Y%m%dT%H%M%SZ).mcap
endif

# Environment for anything that loads the ROS 2 wheels (rclpy, messages):
# - AMENT_PREFIX_PATH: the venv prefix holds the ament index and the .msg files;
#   ament_index_python raises without it (rclpy.init itself does not need it).
# - RMW_IMPLEMENTATION: Fast DDS is the only RMW installed; say so explicitly.
# - ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST keeps test traffic on this machine.
# - ROS_LOG_DIR: rclpy writes log files there instead of ~/.ros/log.
# Each can be overridden from the environment.
ROS_ENV_TARGETS := test test-fast sim bench
$(ROS_ENV_TARGETS): export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
$(ROS_ENV_TARGETS): export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
$(ROS_ENV_TARGETS): export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
$(ROS_ENV_TARGETS): export ROS_LOG_DIR ?= $(CURDIR)/log/ros
$(ROS_ENV_TARGETS): export MPLBACKEND ?= Agg

.PHONY: help venv sim test test-fast bench reproduce clean distclean

help:
	@echo "make venv       create .venv and install requirements-test.txt + this package (editable)"
	@echo "make sim        run the sim node on its defaults for SIM_DURATION s (default 5),"
	@echo "                recording to runs/<UTC date-time>.mcap (SIM_RECORD= records nothing)"
	@echo "make test       run the whole test suite (includes slow cases)"
	@echo "make test-fast  run the tests not marked slow"
	@echo "make bench      run every bench/*.py (each prints one JSON line)"
	@echo "make reproduce  run study paper, write docs/REPRODUCTION.md and docs/figures/"
	@echo "make clean      remove build/test output;  make distclean  also removes .venv"

venv: $(STAMP)

$(STAMP): requirements.txt requirements-test.txt setup.py setup.cfg package.xml
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install $(PIP_QUIET) --upgrade pip
	$(VPY) -m pip install $(PIP_QUIET) -r requirements-test.txt
	@# Editable install: the package imports from this checkout and .venv/bin/study exists.
	$(VPY) -m pip install $(PIP_QUIET) --no-build-isolation --no-deps -e .
	@touch $@

# The simulation node with its default parameters (realtime, 300 km/h, built-in controller)
# for SIM_DURATION s of sim time; it prints a summary line (real-time factor, peaks) and,
# recording, the file and the commands that replay and analyse it.
sim: venv
ifneq ($(strip $(SIM_RECORD)),)
	@mkdir -p $(dir $(SIM_RECORD))
	$(VENV)/bin/sim --ros-args -p duration:=$(SIM_DURATION) -p record:=$(SIM_RECORD) $(SIM_ARGS)
	@echo "recorded: $(SIM_RECORD)"
	@echo "replay:   $(VENV)/bin/replay $(SIM_RECORD)"
	@echo "analyse:  $(VENV)/bin/analyze $(SIM_RECORD) --out $(basename $(SIM_RECORD))"
else
	$(VENV)/bin/sim --ros-args -p duration:=$(SIM_DURATION) $(SIM_ARGS)
endif

test: venv
	$(VPY) -m pytest test/ $(PYTEST_ARGS)

test-fast: venv
	$(VPY) -m pytest test/ -m "not slow" $(PYTEST_ARGS)

bench: venv
	@set -e; shopt -s nullglob; files=(bench/[!_]*.py); \
	if [ $${#files[@]} -eq 0 ]; then echo "no bench/*.py yet" >&2; fi; \
	for f in "$${files[@]}"; do $(VPY) "$$f"; done

# the paper's results (docs/REPRODUCTION.md and docs/figures/) from one full run of study paper
reproduce: venv
	rm -rf build/paper && $(VPY) -m maglev_sim_ros.tools.study paper --out build/paper
	mkdir -p docs/figures && cp build/paper/*.png docs/figures/
	$(VPY) -m maglev_sim_ros.tools.report build/paper --output docs/REPRODUCTION.md --figures figures/

clean:
	rm -rf build install log out .pytest_cache .benchmarks *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
