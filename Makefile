# formation-env: two commands on a fresh machine.
#   make demo   create .venv, install, run the expert baselines (quick) and the demo GIF
#   make test   install with every extra and run the whole test suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip

.PHONY: demo test bench lint typecheck clean install install-all

$(VENV)/.core: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install -e .
	touch $@

# torch==2.13.0 first: the CPU build on these machines' disk (a bare `torch` pulls CUDA)
$(VENV)/.all: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	$(PIP) install torch==2.13.0
	$(PIP) install -e ".[rl,bench,dev,distributed]"
	touch $@ $(VENV)/.core

install: $(VENV)/.core
install-all: $(VENV)/.all

demo: $(VENV)/.core
	$(PY) -m baselines.controllers --quick --out results/controllers-quick
	$(PY) examples/demo.py --out results/demo

test: $(VENV)/.all
	SDL_VIDEODRIVER=dummy $(PY) -m pytest

bench: $(VENV)/.all
	$(PY) benchmarks/bench_env.py

lint: $(VENV)/.all
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check formation_env

typecheck: $(VENV)/.all
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) results .pytest_cache .mypy_cache .ruff_cache
