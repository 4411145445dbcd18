"""The code is formatted and linted as pyproject.toml's [tool.ruff] says (what `make test` checks)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    pytest.importorskip("ruff", reason="ruff is not installed: pip install -e '.[dev]'")
    exe = shutil.which("ruff", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "ruff"]


def test_ruff_lint_passes():
    done = subprocess.run([*_ruff(), "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, (
        f"ruff check found problems (run `ruff check --fix .`):\n{done.stdout[-6000:]}"
    )


def test_ruff_format_is_clean():
    done = subprocess.run(
        [*_ruff(), "format", "--check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, f"files need formatting (run `ruff format .`):\n{done.stdout[-6000:]}"
