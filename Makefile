# Two commands: `make run` reproduces the paper's comparison, `make test` runs the test suite (and `make docs` builds
# the documentation site). Each creates its own virtual environment (.venv) first. A CPU build of torch is installed before anything
# else so that nothing pulls a multi-GB CUDA build; with a GPU, set TORCH_SPEC (e.g. TORCH_SPEC=torch).
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin

.PHONY: run test bench docs venv clean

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

# the site into docs/_build/html: warnings are errors (-W, all of them reported: --keep-going), every page read
# anew (-E: an incremental build would not repeat the warnings of unchanged pages); internal links and anchors are
# checked, external ones are not (no network in CI). tests/test_docs_site.py builds it the same way.
DOCS_OUT ?= docs/_build/html
docs: venv
	$(BIN)/python -m sphinx -W --keep-going -E -q -b html -d docs/_build/doctrees docs $(DOCS_OUT)

clean:
	rm -rf $(VENV) results docs/_build docs/api docs/notebooks docs/jupyter_execute
	find docs/envs docs/robots -type f ! -name index.md -delete 2>/dev/null || true
