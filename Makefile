# Quick start:  make leaderboard   (set up, check every stored row by replay, score what changed,
#                                  print the board; make leaderboard-full scores everything)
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

.PHONY: setup leaderboard leaderboard-full test test-integrations docs paper-figures bench clean

setup: $(VENV)/.installed

# The package alone (no torch): what the main job needs while no learned entry is scored
# (--no-compile: modules are byte-compiled when first imported, not all at install: 57 s ->
# 25 s here; make setup compiles them all).
$(VENV)/.installed-core: pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-compile -c constraints.txt -e .
	touch $@

# Torch on top, for the learned baselines.
$(VENV)/.installed-run: $(VENV)/.installed-core
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[torch]"
	touch $@

# make test and make docs: the dev extra (test and docs tools) on top, and every module
# byte-compiled (the core was installed without; with PYTHONDONTWRITEBYTECODE set nothing
# would compile them, and each process of the tests would compile its imports again).
$(VENV)/.installed: $(VENV)/.installed-run
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev]"
	$(BIN)/python -m compileall -q -j 0 $(VENV)/lib > /dev/null || true  # (a test file of torch's is 3.12 syntax)
	touch $@

# The main job: every stored row re-played and checked; only an entry whose content, suite,
# configuration or package version changed is scored again (docs/leaderboard.md). Torch is
# installed only if scoring needs it (a learned entry changed and failed without it).
LEADERBOARD_SUBMIT = $(BIN)/gs-marl submit $(SUBMISSIONS) --quiet --only-changed --replace
leaderboard: $(VENV)/.installed-core
	$(LEADERBOARD_SUBMIT) || { test -f $(VENV)/.installed-run && exit 1; \
	  echo "make leaderboard: installing the torch extra and scoring again"; \
	  $(MAKE) $(VENV)/.installed-run && $(LEADERBOARD_SUBMIT); }
	$(BIN)/gs-marl board --print

# Every baseline scored again on every track.
leaderboard-full: $(VENV)/.installed-run
	$(BIN)/gs-marl submit $(SUBMISSIONS) --quiet --replace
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
	$(INTEGRATIONS_BIN)/python -m pytest -q -rs -m workflow tests/test_doc_commands.py

docs: setup
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html
	@echo "open docs/_build/html/index.html"

paper-figures: setup
	$(BIN)/python docs/_scripts/paper_figures.py

bench: setup
	$(BIN)/python benchmarks/engine.py

clean:
	rm -rf $(VENV) $(INTEGRATIONS_VENV) build *.egg-info docs/_build
