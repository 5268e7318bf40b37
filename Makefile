# `make demo` and `make test` work on a fresh machine with only python3 and make.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Package downloads resume and retry: a dropped connection to the index is not a failed build.
PIP_NET := --retries 10 --timeout 60 --resume-retries 20

.PHONY: demo test test-slow lint docs notebooks-run bench bench-quick crocoddyl-env clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --retries 10 --timeout 60 --upgrade pip
	for attempt in 1 2 3; do \
	  $(PY) -m pip install -q $(PIP_NET) -e '.[dev]' && break; \
	  test $$attempt -lt 3 || exit 1; \
	  echo "pip install failed (attempt $$attempt of 3); retrying"; sleep 10; \
	done
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m gaitgeo paper --out paper-out

lint: $(STAMP)
	$(VENV)/bin/ruff check gaitgeo tests benchmarks
	$(VENV)/bin/ruff format --check gaitgeo tests benchmarks

# The docs site (mkdocs-material + mkdocstrings), strictly: a broken cross-reference fails.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet

# One pytest invocation: the tests and the notebooks (01-07 in one kernel), two workers;
# files in collection order, which conftest.py starts with the longest (the notebooks).
test: $(STAMP) lint docs
	$(PY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder --durations=20 -m "not slow"

# The slow tests (minutes each, a program of their own): the walk's design gradient
# against finite differences, its mirror symmetry, the walking spec's run, and the Talos
# sole over a box from the command line.
test-slow: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile -m slow

# The notebooks' stored computations done again (`make test` reads them): 03's two design
# studies and 04's Talos swing (a minute each), 05's optimality study (2 minutes), 06's and 07's studies (benchmarks/
# clearance_study.py and walking_study.py, 15-20 minutes each on two cores).
notebooks-run: $(STAMP)
	cd notebooks && GAITGEO_NOTEBOOK_RUN=1 MPLBACKEND=Agg ../$(VENV)/bin/jupyter-execute *.ipynb

# Crocoddyl's own environment, for the optimal-control benchmark's second reference
# (benchmarks/crocoddyl_reference.py: crocoddyl 3.1.0 with its Pinocchio 3.8; the PyPI
# pair crocoddyl 3.2.1 + Pinocchio 4.1 computes wrong forward dynamics).
CROCODDYL_ENV := .venv-crocoddyl
crocoddyl-env: $(CROCODDYL_ENV)/.installed
$(CROCODDYL_ENV)/.installed: benchmarks/crocoddyl-requirements.txt
	test -x $(CROCODDYL_ENV)/bin/python || $(PYTHON) -m venv $(CROCODDYL_ENV)
	$(CROCODDYL_ENV)/bin/python -m pip install -q --retries 10 --timeout 60 --upgrade pip
	$(CROCODDYL_ENV)/bin/python -m pip install -q $(PIP_NET) -r benchmarks/crocoddyl-requirements.txt
	touch $@

bench: $(STAMP) crocoddyl-env
	$(PY) benchmarks/bvp_throughput.py
	$(PY) benchmarks/energy_methods.py
	$(PY) benchmarks/sweep_scaling.py
	$(PY) benchmarks/design_study.py
	$(PY) benchmarks/urdf_rhs.py
	$(PY) benchmarks/optimal_control.py --crocoddyl-python $(CROCODDYL_ENV)/bin/python
	$(PY) benchmarks/clearance.py
	$(PY) benchmarks/soak.py

bench-quick: $(STAMP)
	$(PY) benchmarks/bvp_throughput.py --sizes 1 64 1024 --grad-sizes 64 --scipy-rows 16
	$(PY) benchmarks/energy_methods.py --segments 32 64 --batches 256
	$(PY) benchmarks/sweep_scaling.py --sizes 1000 10000

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache site
