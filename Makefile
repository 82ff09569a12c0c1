# Two commands on a fresh clone:  make run  (the SIL stack, ready for a ground station)
#                                 make test (the whole test suite)
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/sil warm
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/sil up $(ARGS)

# pytest-xdist: TEST_WORKERS workers (the plugin's port leases keep their stacks apart), the
# tests that share a module-scoped fixture on one worker (tests/conftest.py); TEST_WORKERS=0
# runs the suite in this one process (docs/testing.md, "The project's own suite")
TEST_WORKERS ?= 2

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
