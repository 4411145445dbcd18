"""The documentation site builds with warnings as errors (what `make docs` runs).

The pages' `>>>` examples run as doctests through pytest itself (`--doctest-glob=*.md` with
docs/ in `testpaths`, pyproject.toml), so this file only builds the site: a broken link
between pages, a page left out of every toctree, a missing figure or a docstring that is not
valid reStructuredText fails here.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def test_site_builds_without_warnings(tmp_path):
    pytest.importorskip("sphinx", reason="sphinx is not installed: pip install -e '.[docs]'")
    pytest.importorskip("myst_parser", reason="myst-parser is not installed: pip install -e '.[docs]'")
    pytest.importorskip("furo", reason="furo is not installed: pip install -e '.[docs]'")
    out = tmp_path / "html"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            "-d",
            str(tmp_path / "doctrees"),
            str(DOCS),
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, f"sphinx-build failed:\n{done.stderr[-6000:]}"
    for page in (
        "index",
        "getting_started",
        "rules",
        "environments",
        "leaderboard",
        "board",
        "selfplay",
        "baselines",
        "dqn",
        "planner",
        "paper",
        "benchmarks",
        "api",
        "changelog",
    ):
        assert (out / f"{page}.html").is_file(), f"{page}.html was not built"
    # the board page holds the tables of leaderboard/README.md as generated (issue 30, item 5)
    board_page = (out / "board.html").read_text(encoding="utf-8")
    readme = (ROOT / "leaderboard" / "README.md").read_text(encoding="utf-8")
    rules = [
        line for line in readme.split("## Submissions")[0].splitlines() if re.fullmatch(r"\|[-:|]+\|", line)
    ]
    assert board_page.count("<table") == len(rules) > 0
    assert "selfplay_blue" in board_page and "_images/front.png" in board_page
    api = (out / "api.html").read_text(encoding="utf-8")
    for name in (
        "gs_marl.config.make_config",
        "gs_marl.kernel.step_actions_inplace",
        "gs_marl.envs.parallel.GreedyShooterParallelEnv",
        "gs_marl.rollout.play",
        "gs_marl.submissions.loading.load_policy",
        "gs_marl.testing.check_policy",
    ):
        assert f'id="{name}"' in api, f"the API reference has no entry for {name}"
