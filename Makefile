# Two commands on a fresh machine:
#   make run   -- create .venv from the package registries, install pamsim, reproduce the paper into results/
#   make test  -- create .venv, install pamsim with its test tools, lint (ruff), run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= results

.PHONY: run test docs clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "pamsim needs Python >= 3.11; run make with PYTHON=/path/to/python3.11")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/pamsim paper --out $(OUT)
	@echo
	@echo "Done: the paper's figures, Table II and report are in $(OUT)/."
	@echo "The pamsim command is in $(BIN), which is not on your PATH. To use it, run"
	@echo "    . $(BIN)/activate"
	@echo "in each new shell (or call $(BIN)/pamsim), then e.g. pamsim run examples/knee_sine.toml --out run/"

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pamsim warm
	$(BIN)/python -m pytest -q

docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -b html docs docs/_build/html


clean:
	rm -rf $(VENV) $(OUT) build src/*.egg-info docs/_build docs/auto_gallery
