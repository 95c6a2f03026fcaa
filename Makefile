# vfilc-book: the whole companion from nothing.
#   make reproduce            every chapter through papermill, then the book
#   make reproduce PROFILE=ci the same code on fewer trials, iterations, epochs
#   make reproduce WORKERS=2  worker processes for the sweeps (default 2)
#   make reproduce ADDRESS=tcp://host:8786  run the sweeps on a Dask cluster
#   make test                 lint, format check and the test suite
#   make system-deps          EGL/Mesa for the videos, Chromium for check-book (apt-get, as root)
#   make book                 rebuild the book from the executed chapters
#   make check-book           the built book in headless Chromium: clean consoles, videos play
#   make lab                  JupyterLab on the source notebooks (LAB_ARGS="--port=9999" adds options)
# Targets set themselves up: the first one creates .venv from requirements.txt.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PROFILE ?= full
WORKERS ?= 2
ADDRESS ?=
LAB_ARGS ?=
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.vfilc-installed
export PYTHONHASHSEED := 0

.PHONY: all reproduce chapters book check-book test lint lab clean freeze strip bench setup system-deps

all: reproduce

setup: $(STAMP)

# EGL and Mesa for MuJoCo's offscreen renders (the videos); apt-get where missing, as root
system-deps:
	bash .ci/system-deps

# the kernel's environment carries vfilc.core.determinism's pins (a notebook may import numpy first)
PINS = $(BIN)/python -c "from vfilc.core.determinism import main; main(['--env'])"
KERNEL_DIR := $(VENV)/share/jupyter/kernels/vfilc

$(STAMP): requirements.txt pyproject.toml vfilc/core/determinism.py
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python -m ipykernel install --sys-prefix --name vfilc --display-name "vfilc (.venv)"
	$(BIN)/python -c "from vfilc.core.determinism import main; main(['--kernel-spec', '$(KERNEL_DIR)'])"
	@touch $@

reproduce: $(STAMP)
	$(BIN)/python -m vfilc.book.reproduce all --profile "$(PROFILE)" --workers "$(WORKERS)" --address "$(ADDRESS)"

chapters: $(STAMP)
	$(BIN)/python -m vfilc.book.reproduce notebook notebooks/[0-9][0-9]_*.ipynb --profile "$(PROFILE)" --workers "$(WORKERS)" --address "$(ADDRESS)"

book: $(STAMP)
	$(BIN)/python -m vfilc.book.reproduce book

# every page of the built book opened in Debian's headless Chromium (make system-deps): no
# console error or warning, no script loaded twice, math typeset, every video playing and
# drawn at 85 % of its width or more on a 1280-px window (its labels legible)
check-book: $(STAMP)
	$(BIN)/python -m vfilc.book.browser book/_build/html --min-scale 0.85

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	env $$($(PINS)) $(BIN)/python -m pytest

bench: $(STAMP)
	env $$($(PINS)) $(BIN)/python benchmarks/bench_closed_loop.py
	env $$($(PINS)) $(BIN)/python benchmarks/bench_bilateral.py
	env $$($(PINS)) $(BIN)/python benchmarks/bench_protocol.py
	env $$($(PINS)) $(BIN)/python benchmarks/profile_iteration.py wiping
	env $$($(PINS)) $(BIN)/python benchmarks/bench_video.py
	$(BIN)/python benchmarks/bench_determinism.py
	$(BIN)/python benchmarks/bench_training.py
	$(BIN)/python benchmarks/profile_training.py
	$(BIN)/python benchmarks/targets.py

# JupyterLab refuses to run as root (as in a container) unless told --allow-root; the flag is
# added only then, so that a normal user keeps the server's guard against running as root.
LAB_ROOT := $(if $(filter 0,$(shell id -u)),--allow-root,)

lab: $(STAMP)
	env $$($(PINS)) $(BIN)/jupyter lab --notebook-dir=notebooks $(LAB_ROOT) $(LAB_ARGS)

strip: $(STAMP)
	$(BIN)/nbstripout --keep-id notebooks/*.ipynb

freeze: $(STAMP)
	$(BIN)/python -m pip freeze --exclude-editable | sed 's/^torch==2.13.0+cpu$$/torch==2.13.0/' > requirements.lock.txt
	@echo "wrote requirements.lock.txt; merge it into requirements.txt below the header"

clean:
	rm -rf book/_build book/chapters/*.ipynb book/chapters/.*.ipynb book/_static/videos data/results data/timings.csv
