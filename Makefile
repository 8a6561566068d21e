# The two commands of the README: `make demo` and `make test`. Each creates .venv and installs
# the package with the pinned versions of constraints.txt before it runs.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test generate clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $@

demo: $(STAMP)
	$(BIN)/python designs/cart_pendulum.py

test: $(STAMP)
	$(BIN)/python -m pytest -q

generate: $(STAMP)
	for d in designs/*.py; do $(BIN)/python $$d --quiet || exit 1; done

clean:
	rm -rf $(VENV) build .pytest_cache
