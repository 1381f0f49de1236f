# gsh-dolfinx developer entry points. `make demo` and `make test` work on a
# fresh Debian 12 machine: every target first runs scripts/setup.sh, which
# installs what is missing and is silent otherwise.

SHELL := /bin/bash
PYTHON := .venv/bin/python
MPIRUN := mpirun -n 2 --oversubscribe

# dolfinx keeps its JIT cache in $(XDG_CACHE_HOME)/fenics: keep it in the clone.
export XDG_CACHE_HOME ?= $(CURDIR)/.cache
# One MPI rank per core; no BLAS/OpenMP threads on top.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1

ifeq ($(shell id -u),0)
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
endif

# pytest exit code 5 means "no tests collected": not a failure here.
PYTEST_OK := || [ $$? -eq 5 ]

.PHONY: setup demo test test-slow bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	$(MPIRUN) $(PYTHON) demos/telegraph/telegraph.py

# Serial pass over everything not slow, then the mpi-marked tests on 2 ranks
# (tests/conftest.py skips unmarked tests there). No pytest cache under MPI:
# two ranks would write it at once. No colour: mpirun hands ranks a pty.
test: setup
	$(PYTHON) -m pytest -q -m "not slow" $(PYTEST_OK)
	$(MPIRUN) $(PYTHON) -m pytest -q -p no:cacheprovider --color=no -m "mpi and not slow" $(PYTEST_OK)

test-slow: setup
	$(PYTHON) -m pytest -q -m slow $(PYTEST_OK)

bench: setup
	$(PYTHON) benchmarks/run.py

clean:
	rm -rf results .venv .cache .pytest_cache build *.egg-info
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
