# The two set-up commands of the README are `make run` and `make test`; both install on first use.
# Versions that move results are pinned in constraints.txt (README: "Pinned versions").
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install run test lint docs bench clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@echo "millsim: installing into $(VENV) (first time: about a minute)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/millsim serve

lint: $(STAMP)
	$(BIN)/ruff format --check --quiet .
	$(BIN)/ruff check --quiet .
	$(BIN)/mypy millsim

test: lint
	$(BIN)/python -m pytest -q

docs: $(STAMP)
	$(BIN)/millsim docs

bench: $(STAMP)
	$(BIN)/python benchmarks/engine.py

clean:
	rm -rf $(VENV) build *.egg-info
