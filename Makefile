# Quick start:  make leaderboard   (set up, score the baselines on every track, print the board)
#               make test          (set up, run the test suite, the docs' examples, the docs build)
#               make docs          (set up, build the site into docs/_build/html)
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin

.PHONY: setup leaderboard test docs paper-figures bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev]"
	touch $@

leaderboard: setup
	$(BIN)/gs-marl submit baselines/* --quiet
	$(BIN)/gs-marl board --print

test: setup
	$(BIN)/python -m pytest -q

docs: setup
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html
	@echo "open docs/_build/html/index.html"

paper-figures: setup
	$(BIN)/python docs/_scripts/paper_figures.py

bench: setup
	$(BIN)/python benchmarks/engine.py

clean:
	rm -rf $(VENV) build *.egg-info docs/_build
