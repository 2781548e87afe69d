# Two commands: `make run` reproduces the paper's comparison, `make test` runs the test suite.
# Both create their own virtual environment (.venv) first. A CPU build of torch is installed before anything
# else so that nothing pulls a multi-GB CUDA build; with a GPU, set TORCH_SPEC (e.g. TORCH_SPEC=torch).
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin

.PHONY: run test bench venv clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q "$(TORCH_SPEC)"

$(VENV)/.installed: $(BIN)/activate pyproject.toml
	$(BIN)/pip install -q -e ".[all]"
	touch $@

venv: $(VENV)/.installed

run: venv
	$(BIN)/uwmanip compare

# the layers first (import-linter, the contracts in pyproject.toml), then the suite on every CPU (-n auto: a worker
# per CPU, at most 4; worksteal: an idle worker takes queued tests)
test: venv
	$(BIN)/lint-imports --no-cache --no-logo
	$(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist worksteal

bench: venv
	$(BIN)/python benchmarks/bench_speed.py

clean:
	rm -rf $(VENV) results
