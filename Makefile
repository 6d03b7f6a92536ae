# Two commands set everything up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=
# pytest-xdist workers for `make test`: one per core, at most 4 (each holds its own session fixtures).
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)

.PHONY: demo test test-fast lint bench clean install
AV2_VENV := .venv-av2
AV2_STAMP := $(AV2_VENV)/.installed

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c constraints.txt torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt -e ".[dev,export,synth,nuscenes,av2]"
	touch $(STAMP)

install: $(STAMP)

# The official Argoverse 2 devkit, to check that it reads `holo synth --format av2`: av2 requires
# opencv-python, which would replace holo's headless OpenCV, so it gets a venv of its own that sees
# holo's packages (a .pth file) and installs av2 without its requirements, only what its readers import.
$(AV2_STAMP): $(STAMP)
	test -x $(AV2_VENV)/bin/python || $(PYTHON) -m venv $(AV2_VENV)
	$(PY) -c "import site; print(f'import site; site.addsitedir({site.getsitepackages()[0]!r})')" \
	  > "$$($(AV2_VENV)/bin/python -c 'import site; print(site.getsitepackages()[0])')/holo_venv.pth"
	$(AV2_VENV)/bin/python -m pip install -q --no-deps -c constraints.txt av2
	$(AV2_VENV)/bin/python -m pip install -q -c constraints.txt pandas universal-pathlib numba
	touch $(AV2_STAMP)

demo: $(STAMP)
	$(VENV)/bin/holo demo

# The whole suite, its tests spread over TEST_WORKERS processes; `make test-fast` skips the tests marked
# slow (2-process DDP, overfitting one batch, subprocess and real-extract renders).
test: $(STAMP) $(AV2_STAMP)
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m pytest -q -n $(TEST_WORKERS) $(PYTEST_ARGS)
	HOLO_REQUIRE_AV2=1 $(AV2_VENV)/bin/python -m pytest -q -p no:cacheprovider tests/data/test_av2.py -k official_av2

test-fast: $(STAMP)
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m pytest -q -n $(TEST_WORKERS) -m "not slow" $(PYTEST_ARGS)

lint: $(STAMP)
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m ruff format --check src tests benchmarks examples

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) $(AV2_VENV) build *.egg-info src/*.egg-info .pytest_cache .ruff_cache
