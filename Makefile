# fosplan developer targets. Every target creates .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The demo needs fosplan's runtime dependencies only (about 20 s less to install on a
# fresh checkout than the development tools); the other targets install those too.
RUNTIME_STAMP := $(VENV)/.installed-runtime
# An editable install leaves fosplan's own modules uncompiled; with
# PYTHONDONTWRITEBYTECODE set, every process (each demo worker, each `fosplan` command)
# would then compile them from source again: about 0.2 s per process (65 modules for
# `fosplan simulate`). Compiling them once at install takes 0.5 s; an edited module's
# stale bytecode is detected by Python and recompiled in memory.
COMPILE_SRC := $(BIN)/python -m compileall -q src
# Installs go through uv (installed into .venv by the venv's own pip) and fall back to
# pip when uv cannot be installed or fails. Both take the version ranges of
# pyproject.toml and, on the same package index, resolve the same versions; uv
# downloads and unpacks in parallel. pip byte-compiles what it installs, uv only when
# asked (--compile-bytecode): without it, and with PYTHONDONTWRITEBYTECODE set, every
# process compiled numpy, scipy, numba and the rest from source again at import. The
# runtime install of a fresh checkout, venv included, took 49 s with uv (its cache
# warm; 17 s without the byte-compilation) against 87 and 94 s with pip (its cache
# warm; 2026-12-18, README "Quick start").
UV_VERSION := uv>=0.13,<0.14
install = { $(BIN)/python -m pip install --quiet '$(UV_VERSION)' \
	  && $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python $(1); } \
	|| { echo "uv failed; installing with pip" >&2; \
	  $(BIN)/python -m pip install --quiet --upgrade pip \
	  && $(BIN)/python -m pip install --quiet $(1); }

.PHONY: demo test test-all bench lint clean default-model mutate

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(call install,-e '.[dev]')
	$(COMPILE_SRC)
	touch $(STAMP) $(RUNTIME_STAMP)

$(RUNTIME_STAMP): pyproject.toml | $(BIN)/python
	$(call install,-e .)
	$(COMPILE_SRC)
	touch $(RUNTIME_STAMP)

demo: $(RUNTIME_STAMP)
	$(BIN)/fosplan demo

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/lint-imports

# Two pytest-xdist workers: 3 min 46 s / 4 min 11 s against 6 min 5 s serial on an idle
# 2-core machine (same tests). PYTEST_WORKERS=0 runs them in one process.
PYTEST_WORKERS ?= 2
ONE_THREAD := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
# With several workers, one BLAS thread each: two workers of two BLAS threads on two
# cores took 415 s for the suite, one thread each 304 s (1705 tests, the same run of a
# slower machine, 2026-12-18); the real-data leave-one-run-out test went from 53 s to
# under 9 s.
TEST_ENV := $(if $(filter 0 1,$(PYTEST_WORKERS)),,$(ONE_THREAD))

test: lint
	$(TEST_ENV) $(BIN)/python -m pytest -n $(PYTEST_WORKERS)

test-all: lint
	$(BIN)/python -m pytest -m ''

# Mutation testing of the safety-critical modules ([tool.mutmut] in pyproject.toml);
# long (an hour or more on 2 cores). MUTANTS narrows it, e.g.
# make mutate MUTANTS='fosplan.planning.planner.x__final_check*'
mutate: $(STAMP)
	$(BIN)/mutmut run $(MUTANTS)
	$(BIN)/mutmut results

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py --out benchmarks/results.md

# The model shipped in src/fosplan/models/default (used when --model is omitted):
# the training campaign with seed 0 (with the generated paths and measured margins, so
# that both the paper's Model 3 and the margin model are fitted), trained with seed 0.
# One BLAS thread keeps the floating-point sums in a fixed order, so a rebuild from the
# same code reproduces the predictions. The shipped model was built at d76be67; the
# planner has since timed the generated family's paths 0.1-1.1 % longer (636 of the 1316
# experiments have 1-9 more frames, no outcome changed), so a rebuild today gives
# another model (margin offset 0.550 against 0.645, measured 2026-12-18): shipping it
# would change every figure measured with the embedded model, and it is less safe (1
# drop in 536 on the stress world's Table V seed 1, 3 in 153 on novel packages beyond
# Table I's ranges, where the embedded model drops none: docs/fos.md). DEFAULT_FOS_MODEL
# is the model that decides by default.
DEFAULT_MODEL_OUT ?= src/fosplan/models/default
DEFAULT_FOS_MODEL ?= margin
default-model: $(STAMP)
	rm -rf build/default-model-data
	$(ONE_THREAD) $(BIN)/fosplan simulate --campaign training --seed 0 --workers 1 \
		--with-generated --derate --out build/default-model-data
	$(ONE_THREAD) $(BIN)/fosplan train --data build/default-model-data --seed 0 --overwrite \
		--fos-model $(DEFAULT_FOS_MODEL) --out $(DEFAULT_MODEL_OUT)

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info .pytest_cache .ruff_cache mutants
