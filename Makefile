# The two commands of a fresh clone: `make demo` and `make test`. Both create .venv and install
# the project from pyproject.toml (torch is pinned to the local CPU build 2.13.0).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: test demo lint install clean-cache

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip setuptools wheel
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

# The main job: learner + actors + evaluator over Zenoh on this machine, a 3-minute demo run
# on the embedded defaults (runs/demo/: checkpoints, metrics JSON, learning-curve PNG).
demo: $(STAMP)
	$(BIN)/python deploy/local_all.py --run-id demo

clean-cache:
	rm -rf .cache/ssag
