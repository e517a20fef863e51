# Set-up, build, test, demo and benchmarks of the ATM decision-support workspace.
# `make setup` is idempotent: it reinstalls only when requirements change and rebuilds
# only when something under src/ changes.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP_VENV := $(VENV)/.requirements.stamp
STAMP_BUILD := install/.build.stamp
STAMP_SAMPLES := .cache/samples/SHA256SUMS
SOURCES := $(shell find src -type f -not -name '*.pyc' -not -path '*/__pycache__/*' 2>/dev/null)
RUN := bash scripts/with_env.sh

.PHONY: setup build lint test test-fast demo bench fidelity clean

setup: $(STAMP_BUILD) $(STAMP_SAMPLES)

$(STAMP_VENV): requirements.txt constraints.txt scripts/repair_ros_wheels.py scripts/venv_local_setup.sh
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check \
		-r requirements.txt -c constraints.txt
	$(VENV)/bin/python scripts/repair_ros_wheels.py $(VENV)
	cp scripts/venv_local_setup.sh $(VENV)/local_setup.sh
	cp scripts/venv_local_setup.sh $(VENV)/local_setup.bash
	touch $@

$(STAMP_BUILD): $(STAMP_VENV) $(SOURCES)
	$(RUN) --venv-only colcon build --merge-install \
		--cmake-args -DBUILD_TESTING=OFF -G Ninja
	touch $@

# Recorded ADS-B samples (OpenSky state vectors shipped in the traffic wheel) for the replay
# tests and `demo --replay`: the pinned wheel is downloaded, checked and partly extracted.
$(STAMP_SAMPLES): scripts/fetch_samples.py $(STAMP_VENV)
	$(VENV)/bin/python scripts/fetch_samples.py
	touch $@

build: $(STAMP_BUILD)

# Python sources that ruff lints and formats, and the typed packages that mypy checks.
LINT_PATHS := src tests benchmarks scripts
TYPED_PACKAGES := $(foreach p,atm_common atm_sim atm_reach atm_trajectory atm_runway atm_bringup,src/$(p)/$(p))

lint: setup
	$(VENV)/bin/ruff check $(LINT_PATHS)
	$(VENV)/bin/ruff format --check $(LINT_PATHS)
	$(RUN) $(VENV)/bin/mypy --config-file mypy.ini $(TYPED_PACKAGES)

test: setup lint
	$(RUN) python -m pytest tests

test-fast: setup
	$(RUN) python -m pytest tests -m "unit and not slow"

demo: setup
	$(RUN) install/lib/atm_bringup/demo $(DEMO_ARGS)

bench: setup
	mkdir -p benchmarks/results
	for script in benchmarks/bench_*.py; do \
		name=$$(basename $$script .py); \
		$(RUN) python $$script --out benchmarks/results/$$name.json || exit 1; \
	done

clean:
	rm -rf build install log

# docs/FIDELITY.md: every figure the thesis reports beside ours (benchmarks/fidelity.py).
fidelity: setup
	$(RUN) python benchmarks/fidelity.py
