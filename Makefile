# Two commands for users: `make demo` and `make test`.
# Installs are locked: requirements-lock.txt pins every direct and transitive dependency (the optional extras too)
# at exact versions with hashes; `make lock` refreshes it, `make test-latest` tries the newest versions.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
UV_VERSION := 0.13.8
UV := $(VENV)/bin/uv
LOCK := requirements-lock.txt
# The CPU build of torch (2.13.0+cpu) is a wheel on this kind of machine's disk, not on the package index.
WHEELS ?= /opt/wheels
FIND_LINKS := $(if $(wildcard $(WHEELS)),--find-links $(WHEELS))
LOCK_FLAGS := --extra test --extra dev -c constraints.txt $(FIND_LINKS) --python-version 3.11 \
	--python-platform x86_64-manylinux_2_28 --generate-hashes
# The tests a CPU without native bf16 takes other paths in (precision, runtime, oneDNN kernels).
ISA_TESTS := tests/ranet tests/pipelines/study/test_compare.py tests/pipelines/test_pick_evaluate.py
export MUJOCO_GL ?= egl

.PHONY: demo test test-isa test-latest install lock lint bench clean

$(UV):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q "uv==$(UV_VERSION)"

$(VENV)/.installed: $(UV) pyproject.toml $(LOCK)
	$(UV) pip sync --python $(PY) $(FIND_LINKS) $(LOCK)
	$(UV) pip install --python $(PY) --no-deps -e .
	touch $@

install: $(VENV)/.installed

demo: install
	$(PY) -m pipelines.pick --scene clutter

test: install
	$(PY) -m pytest

# The training and inference tests again, with oneDNN limited to AVX-512F and to AVX2: what a CPU without AMX or
# AVX512-BF16 runs (fp32 precision, OpenVINO fp32, other kernels), also on a machine that has AMX.
test-isa: install
	ONEDNN_MAX_CPU_ISA=AVX512_CORE $(PY) -m pytest $(ISA_TESTS)
	ONEDNN_MAX_CPU_ISA=AVX2 $(PY) -m pytest tests/ranet

lock: $(UV)
	$(UV) pip compile pyproject.toml $(LOCK_FLAGS) -o $(LOCK)

# Drift check (not in CI's gate): the newest release of every dependency, unpinned but for the CPU torch build.
test-latest:
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install -q "uv==$(UV_VERSION)"
	.venv-latest/bin/uv pip install --python .venv-latest/bin/python --upgrade $(FIND_LINKS) \
		--prerelease disallow -e ".[test,dev]" "torch==2.13.0+cpu"
	.venv-latest/bin/uv pip freeze --python .venv-latest/bin/python > .venv-latest/versions.txt
	MUJOCO_GL=$(MUJOCO_GL) .venv-latest/bin/python -m pytest

lint: install
	$(PY) -m ruff check .

bench: install
	$(PY) -m pipelines.bench --json docs/bench.json

clean:
	rm -rf $(VENV) .venv-latest build *.egg-info
