# fuzzytune: `make test` and `make demo` set everything up from nothing (Python >= 3.11 and
# the package registry), pinned by constraints.txt; `make lock` refreshes the pins.
PYTHON      ?= python3
VENV        := .venv
BIN         := $(VENV)/bin
PIP         := $(BIN)/python -m pip
STAMP       := $(VENV)/.installed
LAB_STAMP   := $(VENV)/.installed-lab
BENCH_STAMP := $(VENV)/.installed-bench
CONSTRAINTS := constraints.txt
# Test oracle only (GPL, never imported by the package); it pins numpy<2 but runs on
# numpy 2, hence --no-deps.
ORACLE      := pyfuzzylite==8.0.6
LOCK_VENV   := .venv-lock
# pytest-xdist workers: one per core, at most 4 (`make test TEST_WORKERS=0` runs in one process).
# Each test file runs whole on one worker (--dist loadfile), so module fixtures run once.
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ "$$n" -gt 4 ] && n=4; echo $$n)

.PHONY: test typecheck demo lab notebooks lint format bench lock clean

$(STAMP): pyproject.toml setup.py $(CONSTRAINTS) Makefile
	@echo "==> [1/4] $(VENV): a virtual environment with $$($(PYTHON) --version)"
	$(PYTHON) -m venv $(VENV)
	@echo "==> [2/4] pip itself, at the version of $(CONSTRAINTS)"
	$(PIP) install --disable-pip-version-check -c $(CONSTRAINTS) --upgrade pip
	@echo "==> [3/4] fuzzytune (editable) with every extra and the dev tools: numpy, scipy,"
	@echo "          pandas, pyarrow, OpenCV, scikit-image, matplotlib, dask, python-can,"
	@echo "          canopen, scikit-fuzzy, numba, gymnasium, python-control, FMPy; pytest,"
	@echo "          hypothesis, ruff, mypy, nbclient (~130"
	@echo "          packages, ~1 GB, exact versions from $(CONSTRAINTS); about a minute from"
	@echo "          pip's cache, several from the network)"
	$(PIP) install --disable-pip-version-check -c $(CONSTRAINTS) -e '.[dev]'
	@echo "==> [4/4] $(ORACLE): the tests' second reference engine (not used by fuzzytune)"
	$(PIP) install --disable-pip-version-check -c $(CONSTRAINTS) --no-deps $(ORACLE)
	touch $(STAMP)
	@echo "==> $(VENV) is ready: the tools are in $(BIN) ($(BIN)/fuzzytune --help)"

test: $(STAMP)
	@$(BIN)/python tests/_machine.py
	@echo "==> ruff (lint and format)"
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	@$(MAKE) --no-print-directory typecheck
	@echo "==> numba: the engine's kernels compiled once into numba's cache (the workers load it)"
	$(BIN)/python -c "from fuzzytune.engines import _kernels; _kernels.ensure_compiled()"
	@echo "==> pytest (the whole suite, $(TEST_WORKERS) workers: about 5 minutes on 2 cores)"
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile --durations=15

typecheck: $(STAMP)
	@echo "==> mypy (configuration in pyproject.toml)"
	$(BIN)/mypy

demo: $(STAMP)
	$(BIN)/fuzzytune demo

$(LAB_STAMP): $(STAMP)
	@echo "==> JupyterLab (pinned by $(CONSTRAINTS)) for notebooks/"
	$(PIP) install --disable-pip-version-check -c $(CONSTRAINTS) -e '.[notebooks]'
	touch $(LAB_STAMP)

# Starts JupyterLab on notebooks/ (it prints the URL to open; Ctrl-C stops it).
lab notebooks: $(LAB_STAMP)
	$(BIN)/jupyter lab notebooks/ $(LAB_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

format: lint

# The benchmarks' peers (scikit-learn, pyFUME, vega_datasets), pinned like the rest.
$(BENCH_STAMP): $(STAMP)
	$(PIP) install --disable-pip-version-check -c $(CONSTRAINTS) -e '.[bench]'
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

# Rewrites constraints.txt from a fresh venv holding everything the targets above install.
lock:
	rm -rf $(LOCK_VENV)
	@echo "==> [1/3] a fresh $(LOCK_VENV) with $$($(PYTHON) --version)"
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --disable-pip-version-check --upgrade pip
	@echo "==> [2/3] the newest releases pyproject.toml allows, every extra (dev, notebooks)"
	$(LOCK_VENV)/bin/python -m pip install --disable-pip-version-check -e '.[dev,notebooks,bench]'
	$(LOCK_VENV)/bin/python -m pip install --disable-pip-version-check --no-deps $(ORACLE)
	@echo "==> [3/3] $(CONSTRAINTS)"
	{ sed -n '/^#/p' $(CONSTRAINTS); \
	  $(LOCK_VENV)/bin/python -m pip freeze --all --exclude-editable \
	    | grep -viE '^(setuptools|wheel)=='; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	rm -rf $(LOCK_VENV)
	@echo "==> $(CONSTRAINTS): $$(grep -c '==' $(CONSTRAINTS)) pinned packages; now run make test"

clean:
	rm -rf $(VENV) $(LOCK_VENV) build dist *.egg-info
