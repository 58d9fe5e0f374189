# One-command set-up: every target creates .venv and installs what it needs on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# The local CPU wheel; users with a GPU can override, e.g. `make TORCH_SPEC=torch test`.
TORCH_SPEC ?= torch==2.13.0
export MUJOCO_GL ?= egl

.PHONY: install test demo bench figures lint format clean

$(VENV)/.installed: pyproject.toml setup.py dijit_gym/sim/_tick_loop.c
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[rl,hardware,identify,dev,scale]"
	touch $@

install: $(VENV)/.installed

test: install
	$(PY) -m pytest -q

demo: install
	$(VENV)/bin/dijit demo --out out/demo

bench: install
	$(PY) benchmarks/run_all.py

# Every figure README.md and docs/agents.md quote, regenerated into benchmarks/results/figures.json
figures: install
	$(PY) benchmarks/figures.py

lint: install
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check .

format: install
	$(VENV)/bin/ruff check --fix . && $(VENV)/bin/ruff format .

clean:
	rm -rf $(VENV) out runs .pytest_cache
