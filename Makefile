# The two set-up commands of the README are `make run` and `make test`; both install on first use.
# Versions that move results are pinned in constraints.txt (README: "Pinned versions").
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

CHROMIUM := /usr/bin/chromium

.PHONY: install run test lint docs bench clean chromium

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@echo "millsim: creating $(VENV) and installing millsim with its pinned dependencies (first time: about a minute)"
	@$(PYTHON) -m venv $(VENV)
	@$(BIN)/pip install --quiet --upgrade pip
	@$(BIN)/pip install --quiet --progress-bar off -c constraints.txt -e '.[test]'
	@touch $(STAMP)
	@echo "millsim: installed; the commands are in $(BIN)/ (source $(VENV)/bin/activate to use them as 'millsim ...')"

# the live mill, with Foxglove live on loopback (millsim serve alone leaves Foxglove off)
run: $(STAMP)
	@echo "millsim: starting the live mill"
	@$(BIN)/millsim serve --foxglove-listen 127.0.0.1:8765

# the browser tests drive Debian's chromium; CI runs as root on a fresh machine, so install it when missing
chromium:
	@test -x $(CHROMIUM) || { echo "millsim: installing chromium for the browser tests"; \
		apt-get update -q && apt-get install -y -q chromium; }

lint: $(STAMP)
	$(BIN)/ruff format --check --quiet .
	$(BIN)/ruff check --quiet .
	$(BIN)/mypy millsim

test: lint chromium
	$(BIN)/python -m pytest -q

docs: $(STAMP)
	$(BIN)/millsim docs

bench: $(STAMP)
	$(BIN)/python benchmarks/engine.py

clean:
	rm -rf $(VENV) build *.egg-info
