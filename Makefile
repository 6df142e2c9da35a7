# Two commands on a fresh machine (Python 3.11 + pip):
#   make demo   -- set up .venv, start the SITL and fly the RRT*-planned demo mission from a MAVSDK script
#   make test   -- set up .venv and run the test suite
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup demo test acceptance bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'

setup: $(BIN)/python

demo: setup
	$(BIN)/python -m gcs_scripts.demo

test: setup
	$(BIN)/python -m pytest -n 2 tests

acceptance: setup
	PATH=$(abspath $(BIN)):$$PATH SITL_CWD=$(CURDIR) bash ../shared/acceptance/run_all.sh

bench: setup
	$(BIN)/python bench/sim_speed.py
	$(BIN)/python bench/mission_upload.py

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
