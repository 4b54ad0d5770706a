# The README's commands: `make demo` (main job) and `make test` (whole test suite);
# `make test-fast` (unit tier) and `make lint` (ruff, mypy) for quick checks while changing code.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo test test-fast lint bench bench-peers clean

venv: $(STAMP)

# Re-installs only when the packaging files change.
$(STAMP): setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lint]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hrpqp demo

test: $(STAMP)
	$(BIN)/python -m pytest test

test-fast: $(STAMP)
	$(BIN)/python -m pytest test -m unit -q

# Checks only: the formatter's changes are applied by `ruff format` run by hand.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/hrpqp bench

# The peer controllers of `hrpqp bench --peers`, in their own venvs under .venv-peers/.
bench-peers:
	bash hrp_qp_control/bench/peers/setup_peers.sh

clean:
	rm -rf $(VENV) build install log .pytest_cache
