# Two commands do everything on a fresh machine: `make setup`, then `make test`.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup test lint bench smoke clean same docs

# Bytecode compiled once here: where PYTHONDONTWRITEBYTECODE is set (Docker images, this machine) Python
# never caches it itself, and every command would compile igps's modules again (0.1 s of its start-up).
# compileall only rewrites what is stale.
setup: $(BIN)/igps
	$(BIN)/python -m compileall -q igps_cli

# torch first and pinned: an unpinned torch (pulled by pytorch-kinematics) would fetch a multi-GB CUDA build.
# Where pip's own configuration offers no CPU wheel of it (this machine's wheel folder does), name PyTorch's
# CPU index: make setup TORCH_INDEX=https://download.pytorch.org/whl/cpu
TORCH_INDEX ?=
$(BIN)/igps: pyproject.toml
	@command -v $(PY) >/dev/null || { echo "make setup needs Python 3.11 as $(PY) (pybullet 3.2.7 and ur-analytic-ik publish wheels for 3.11, not 3.12); name another with make setup PY=/path/to/python3.11" >&2; exit 2; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0 $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(BIN)/igps

# On every core (pytest-xdist): the tests are independent runs in their own folders and processes.
test: setup
	$(BIN)/python -m pytest -n auto

lint: setup
	$(BIN)/ruff check igps_cli tests benchmarks
	$(BIN)/ruff format --check igps_cli tests benchmarks

# One OpenBLAS thread, as the igps command sets for itself and its workers (igps_cli.cli.main).
bench: setup
	OPENBLAS_NUM_THREADS=$${OPENBLAS_NUM_THREADS:-1} $(BIN)/python -m benchmarks

# A refactor or a speed-up proves itself: every shipped scenario x strategy byte-identical to REF.
REF ?= HEAD
same: setup
	$(BIN)/python scripts/same.py --ref $(REF)

# docs/scenario.md, the scenario reference, written from what `igps schema` prints (tests/test_docs.py
# fails when it is not current).
docs: setup
	$(BIN)/python scripts/scenario_reference.py

clean:
	rm -rf $(VENV) .pytest_cache
