# The two commands: `make demo` and `make test`. Both create .venv/ and install on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast install bench clean doctor

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@echo "[setup] installing torch (CPU wheel), drake, open3d and the project into $(VENV)/ ..."
	$(BIN)/python -m pip install -q --disable-pip-version-check torch==2.13.0
	$(BIN)/python -m pip install -q --disable-pip-version-check -e ".[dev]"
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/jfto demo

# two pytest-xdist workers (one per core here), a test file at a time on each (module fixtures
# stay shared); TEST_WORKERS=0 runs in this process
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile)

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

doctor: $(STAMP)
	$(BIN)/jfto doctor

bench: $(STAMP)
	$(BIN)/jfto bench --quick --out benchmarks/results/quick

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
