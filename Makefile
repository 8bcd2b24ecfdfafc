# Two commands for users: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
export MUJOCO_GL ?= egl

.PHONY: demo test install install-test lint bench clean

$(VENV)/bin/activate:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip >/dev/null

$(VENV)/.installed: $(VENV)/bin/activate pyproject.toml constraints.txt
	$(PIP) install -c constraints.txt -e ".[test,dev]"
	touch $@

install: $(VENV)/.installed

demo: install
	$(PY) -m pipelines.pick --scene clutter

test: install
	$(PY) -m pytest

lint: install
	$(PY) -m ruff check .

bench: install
	$(PY) -m pipelines.bench --json docs/bench.json

clean:
	rm -rf $(VENV) build *.egg-info
