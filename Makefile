# hevems: `make demo` and `make test` each create the venv when it is missing.
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Python's default: each module is compiled once and kept in __pycache__/. A shell that sets
# PYTHONDONTWRITEBYTECODE (this project's sandboxes do) makes every `hev` process and every test
# worker compile the package and the test files again (measured: 0.25 CPU-s for a fresh process
# that imports the stages, 2-3.5 CPU-s for a worker's test collection)
unexport PYTHONDONTWRITEBYTECODE

.PHONY: install demo test test-fast lint bench reproduce reproduce-quick clean wheel docs docs-check

$(STAMP): pyproject.toml setup.py
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip "setuptools>=77"
	# torch first: a bare `torch` requirement would pull a multi-GB CUDA build
	$(BIN)/python -m pip install -q "$(TORCH_SPEC)"
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/hev demo

# the seed's experiments end to end (about 100 min on 2 cores; prints its plan and estimate first):
# outputs/reproduce/{results.md,results.json,figures/}, docs/results.md, everything logged to
# outputs/reproduce/reproduce.log. Re-run after a kill to resume. In the background:
#   nohup make reproduce > /dev/null 2>&1 &   then   tail -f outputs/reproduce/reproduce.log
# the peer library (Stable-Baselines3, the `peers` extra) is installed for the side-by-side table;
# `hev` itself never imports it
PEERS_STAMP := $(VENV)/.installed-peers
$(PEERS_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e ".[peers]"
	touch $(PEERS_STAMP)

reproduce: $(PEERS_STAMP)
	$(BIN)/hev experiment reproduce

# the same pipeline with a tiny budget (< 10 min): outputs/reproduce-quick/
reproduce-quick: $(STAMP)
	$(BIN)/hev experiment reproduce --quick

# dist/hevems-<version>-py3-none-any.whl: the package with conf/ and data/ inside (no dependencies);
# a fresh build/ so that files deleted from the tree do not linger in the wheel
wheel: $(STAMP)
	rm -rf build
	$(BIN)/python -m pip wheel --no-deps --no-build-isolation -w dist .

# the whole suite (tests/unit/ and tests/integration/), one pytest-xdist worker per CPU the process
# may use (-n logical; PYTEST_N=0: no workers, one process); CI runs it
# before `make reproduce-quick`. PYTEST_ARGS passes more, e.g. `make test PYTEST_ARGS="-x -k dp"`;
# loadgroup: a file marked xdist_group stays on one worker (its module fixture is built once);
# --durations=15: the slowest tests at the end, for whoever makes the suite faster
PYTEST_N ?= logical
XDIST := -n $(PYTEST_N) --dist loadgroup
test: $(STAMP)
	$(BIN)/python -m pytest -q $(XDIST) --durations=15 $(PYTEST_ARGS)

# the edit loop: the unit tier only (fast, in-process tests; tests/unit/)
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q $(XDIST) tests/unit $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/hev bench dp
	$(BIN)/hev bench sdp
	$(BIN)/hev bench ingest
	$(BIN)/hev bench train --quick
	$(BIN)/hev bench eval

# every generated block of README.md, BENCHMARKS.md and docs/*.md from fresh runs, the demo and the
# full benchmarks included (about an hour on 2 cores); `python -m hevems_dev.docs --help` for one block at a time
docs: $(STAMP)
	$(BIN)/python -m hevems_dev.docs --slow

# re-run the fast blocks (DP, simulate, ingest, CLI errors, config defaults; ~1 min) and fail on a
# difference beyond each block's stated tolerance (tests/integration/test_docs.py runs the same check)
docs-check: $(STAMP)
	$(BIN)/python -m hevems_dev.docs --check

clean:
	rm -rf outputs multirun mlartifacts mlflow.db .pytest_cache build dist
