# The README's two commands: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint install bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m unified_net.cli.demo

# Two pytest workers (pytest-xdist), one thread each: the suite's long tests (a plugin trained,
# a handful of scenes overfitted) then run beside the rest; 11 minutes on 2 cores instead of 19.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(VENV)/bin/ruff check unified_net heads tasks tests
	OMP_NUM_THREADS=1 $(PY) -m pytest -q -n $(TEST_WORKERS)

lint: $(STAMP)
	$(VENV)/bin/ruff check unified_net heads tasks tests

bench: $(STAMP)
	$(VENV)/bin/unified-net bench --config configs/unified.yaml --json runs/bench.json --overwrite

clean:
	rm -rf runs .pytest_cache
