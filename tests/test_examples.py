"""Every script of examples/ runs at its smoke size where its extra is installed (skipped, with
the command that installs it, where not); .ci/run installs the extras so that CI runs them."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: script, its arguments, the modules it needs, the extra that installs them, what its output says
RUNS = [
    ("sb3_train.py", ["--algo", "dqn", "--side", "blue"], ["stable_baselines3"], "sb3", r"VALID: 1 track"),
    ("sb3_train.py", ["--algo", "ppo", "--side", "red"], ["stable_baselines3"], "sb3", r"red wins \d+/80"),
    (
        "sb3_train.py",
        ["--algo", "ppo", "--side", "blue", "--vec", "gymnasium"],
        ["stable_baselines3"],
        "sb3",
        r"VALID: 1 track",
    ),
    # plain ray (the sweep's extra) has ray.rllib but not its dependencies: import PPO itself
    (
        "rllib_selfplay.py",
        [],
        ["ray.rllib.algorithms.ppo", "torch"],
        "rllib",
        r"learned blue vs learned red \d+/80",
    ),
    (
        "torchrl_ippo.py",
        [],
        ["torchrl", "tensordict"],
        "torchrl",
        r"greedy shooter \(discrete red form\) \d+/80",
    ),
]


def installed(module: str) -> bool:
    """Whether ``module`` imports (in a fresh interpreter, where its package is there at all)."""
    try:
        if importlib.util.find_spec(module.split(".")[0]) is None:
            return False
    except ModuleNotFoundError:
        return False
    probe = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, timeout=300)
    return probe.returncode == 0


def test_every_example_is_run_here():
    scripts = {run[0] for run in RUNS}
    assert scripts == {p.name for p in EXAMPLES.glob("*.py")}


@pytest.mark.parametrize(
    ("script", "args", "modules", "extra", "expected"), RUNS, ids=[f"{r[0]}:{' '.join(r[1])}" for r in RUNS]
)
def test_example_runs_at_its_smoke_size(script, args, modules, extra, expected, tmp_path):
    missing = [m for m in modules if not installed(m)]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed: pip install -e '.[{extra}]' runs {script}")
    out = ["--out", str(tmp_path / "submission")] if script.startswith("sb3") else []
    env = dict(os.environ, OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args, *out, "--smoke"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert re.search(expected, result.stdout), result.stdout[-3000:]
