# Quick start: `make demo` and `make test`. Both create .venv when it is
# missing, install the package into it (editable, with the dev extra),
# Graphviz when `dot` is missing and Chromium (for the animation's browser
# test) when `chromium` is missing, the two only when we are root, then run.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint format graphviz chromium setup clean diagrams notebooks mutation coverage docs-figures

setup: $(STAMP) graphviz chromium

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade --quiet pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

graphviz:
	@if command -v dot >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Graphviz (Debian package graphviz)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq graphviz >/dev/null) \
	    || echo "warning: could not install graphviz; diagram rendering will write .dot files only"; \
	else \
	  echo "note: Graphviz 'dot' not found; install it with: sudo apt-get install graphviz"; \
	fi

chromium:
	@if command -v chromium >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Chromium (Debian package chromium) for the animation's browser test"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	    || echo "warning: could not install chromium; the browser test of the animation will be skipped"; \
	else \
	  echo "note: chromium not found (the animation's browser test is skipped); install it with: sudo apt-get install chromium"; \
	fi

demo: setup
	$(BIN)/bikebot demo --out out

diagrams: setup
	for c in C Cbar switching; do \
	  $(BIN)/bikebot diagram --config $$c --out diagrams --format svg,png || exit 1; \
	  for w in single double; do \
	    $(BIN)/bikebot diagram --style paper --width $$w --config $$c --out diagrams --format svg,pdf || exit 1; \
	  done; \
	done

# Every notebook executed in full into out/notebooks/ (their figures go to
# out/notebooks/<notebook>/ too); `$(BIN)/jupyter lab` opens them interactively.
notebooks: $(STAMP)
	MPLBACKEND=Agg $(BIN)/jupyter nbconvert --to notebook --execute --ExecutePreprocessor.timeout=3600 \
	  --output-dir out/notebooks notebooks/*.ipynb

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# The suite on TEST_WORKERS pytest-xdist processes (from the dev extra), 2 by
# default: the CI machine's cores (`-n auto` counts physical cores, 1 on a
# 2-vCPU machine with hyper-threads; say TEST_WORKERS=auto or 8 on a bigger
# one). --dist loadgroup keeps the tests that share a module-scoped fixture
# on one worker (tests/conftest.py), which also orders the groups longest first
# (tests/durations.json); --no-loadscope-reorder keeps that order (xdist would put
# the groups with most tests first). `make test TEST_WORKERS=0` runs the
# suite in this one process, and so does `make test` where pytest-xdist is
# missing (with a note). docs/testing.md, "Running the suite in parallel".
TEST_WORKERS ?= 2
XDIST = $(shell $(BIN)/python -c "import xdist" >/dev/null 2>&1 && echo yes)
PARALLEL = $(if $(filter-out 0,$(TEST_WORKERS)),$(if $(XDIST),-n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder))
# One OpenBLAS thread per test process (numpy's and scipy's): with a worker per
# core, BLAS's own threads only compete with the other worker, and after each
# call they spin-wait for tens of ms of CPU (docs/performance.md, bench_glue.py
# --parts blas). BLAS_THREADS= (empty) leaves OpenBLAS its default.
BLAS_THREADS ?= 1
BLAS_ENV = $(if $(BLAS_THREADS),OPENBLAS_NUM_THREADS=$(BLAS_THREADS))
# The suite starts a few hundred Pythons (the console scripts, Dask's workers, the
# notebooks' kernels, test_layers' imports): each would compile the package from
# source again where PYTHONDONTWRITEBYTECODE is set (as on the machines this
# project is built on), so the test run writes bytecode (an empty value is "not set").
TEST_ENV = $(BLAS_ENV) PYTHONDONTWRITEBYTECODE=
test: setup lint
	@$(if $(filter-out 0,$(TEST_WORKERS)),$(if $(XDIST),:,echo "note: pytest-xdist not found; running the suite in one process"),:)
	$(TEST_ENV) MPLBACKEND=Agg $(BIN)/python -m pytest $(PARALLEL)

# Mutation testing, not in CI (slow): every core module of [tool.mutmut], or
# one: make mutation MODULE=bikebot_drake/controllers/supervisor.py, which runs
# tools/mutation.py (mutmut on a scratch copy, out/mutation/<module>/, with only
# that module mutated and only the tests of tools/mutation.py's TESTS selected;
# TESTS="tests/a.py tests/b.py" overrides them). Results stay there (rerunning
# resumes); the last line is the module's score.
# GROUP=D: only that function group of the module (tools/mutation.py: GROUPS).
mutation: $(STAMP)
ifdef MODULE
	$(BIN)/python tools/mutation.py $(MODULE) $(if $(TESTS),--tests $(TESTS)) $(if $(GROUP),--group $(GROUP))
else
	$(BIN)/mutmut run
	$(BIN)/mutmut results
endif

# The figures the docs quote from runs, re-measured (not in CI: minutes):
# make docs-figures, or one doc: make docs-figures DOC=docs/gyro.md.
# tests/test_docs_figures.py checks only that the quoted figures' anchors are there.
docs-figures: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python tools/docs_figures.py $(if $(DOC),--doc $(DOC))

# Line coverage of the package with subprocesses (CLI, notebooks) counted; prints the total.
# On TEST_WORKERS pytest-xdist workers as `make test`: coverage.py's subprocess patch
# (pyproject.toml) starts coverage in each worker and in every Python they start.
coverage: $(STAMP)
	rm -rf out/coverage && mkdir -p out/coverage
	$(TEST_ENV) MPLBACKEND=Agg $(BIN)/python -m coverage run -m pytest -q -p no:cacheprovider $(PARALLEL)
	$(BIN)/python -m coverage combine -q
	$(BIN)/python -m coverage report
	@echo "total coverage: $$($(BIN)/python -m coverage report --format=total)%"

clean:
	rm -rf out .pytest_cache
