PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-kernels bench bench-smoke docs clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[test,docs]'
	@echo "compiling the shell kernels once (numba caches them; about 30 s)"
	$(BIN)/python -c "from rbc_ngs.mechanics.model import compile_kernels as c; print(f'shell kernels ready ({c():.1f} s)')"
	touch $(STAMP)

# the main job: electro-deformation (paper §5.3) on the packaged default configuration
demo: $(STAMP)
	$(BIN)/rbc-ngs electrodeform --config rbc_ngs/data/electrodeform_default.toml \
		--out results/demo --overwrite --json results/demo/electrodeform.json

# the suite in one single-threaded process per core (pytest-xdist, whole test files per worker):
# the cores share the work instead of the threads of NGSolve, OpenBLAS and numba contending; at
# most 4, since beyond that the documentation build (one file, about 100 s) is the critical path
ONE_THREAD := NGS_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
	NUMBA_NUM_THREADS=1

test: $(STAMP)
	$(ONE_THREAD) $(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist loadfile

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

# the mechanics and coupling tests under each OpenBLAS kernel the CPU can execute (tests/kernels.py)
test-kernels: $(STAMP)
	$(BIN)/python tests/kernels.py

# every benchmark in full, one after the other (hours; benchmarks/README.md): they rewrite
# their results pages (docs/validation/results/) and data (benchmarks/TOPIC/)
bench: $(STAMP)
	$(BIN)/python -m benchmarks

# each benchmark's quick mode, its outputs in a temporary folder: fails if the repository changed
bench-smoke: $(STAMP)
	@before="$$(git status --porcelain)"; \
	$(ONE_THREAD) $(BIN)/python -m benchmarks --smoke || exit 1; \
	after="$$(git status --porcelain)"; \
	if [ "$$before" != "$$after" ]; then \
		echo "bench-smoke changed the repository:"; git status --porcelain; exit 1; fi

# the documentation (warnings are errors); the tutorials' outputs are cached in docs/_build
docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -b html docs docs/_build/html

clean:
	rm -rf $(VENV) results build *.egg-info docs/_build docs/api
