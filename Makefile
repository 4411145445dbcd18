# Quick start:  make leaderboard   (set up, score the baselines on every track, print the board)
#               make test          (set up, run the test suite, the docs' examples, the docs build)
#               make docs          (set up, build the site into docs/_build/html)
#               make test-integrations  (a second venv with the SB3, RLlib and TorchRL extras:
#                                  run examples/, the integration tests and the sweep's Ray
#                                  backend there)
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin
# Every submission directory under baselines/ (baselines/selfplay is a trainer, not an entry).
SUBMISSIONS = $(patsubst %/submission.toml,%,$(wildcard baselines/*/submission.toml))
# ray[rllib] pins gymnasium (1.2.2), so the integrations get a venv of their own and the
# core's venv keeps the newest gymnasium.
INTEGRATIONS_VENV ?= .venv-integrations
INTEGRATIONS_BIN = $(INTEGRATIONS_VENV)/bin

.PHONY: setup leaderboard test test-integrations docs paper-figures bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev]"
	touch $@

leaderboard: setup
	$(BIN)/gs-marl submit $(SUBMISSIONS) --quiet
	$(BIN)/gs-marl board --print

test: setup
	$(BIN)/python -m pytest -q

$(INTEGRATIONS_VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(INTEGRATIONS_VENV)
	$(INTEGRATIONS_BIN)/python -m pip install --quiet --upgrade pip
	$(INTEGRATIONS_BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev,integrations]"
	$(INTEGRATIONS_BIN)/python -m pip check
	touch $@

test-integrations: $(INTEGRATIONS_VENV)/.installed
	$(INTEGRATIONS_BIN)/python -m pytest -q -rs tests/test_examples.py tests/test_integrations.py tests/test_submission.py
	$(INTEGRATIONS_BIN)/python -m pytest -q -rs tests/test_sweep.py -k ray

docs: setup
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html
	@echo "open docs/_build/html/index.html"

paper-figures: setup
	$(BIN)/python docs/_scripts/paper_figures.py

bench: setup
	$(BIN)/python benchmarks/engine.py

clean:
	rm -rf $(VENV) $(INTEGRATIONS_VENV) build *.egg-info docs/_build
