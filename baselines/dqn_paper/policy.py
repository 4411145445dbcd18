"""The DQN trained on the ``paper`` preset: ``make_policy()`` loads ``weights.pt`` beside this
file with the loader of ``baselines/dqn`` (found by path, next to this folder)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

HERE = Path(__file__).resolve().parent
WEIGHTS = HERE / "weights.pt"


def _dqn_policy_module():
    path = HERE.parent / "dqn" / "policy.py"
    spec = importlib.util.spec_from_file_location("_gs_marl_dqn_policy", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make_policy(weights: str | Path = WEIGHTS):
    """The greedy policy of the paper-preset Q-network (int64 argmax actions)."""
    return _dqn_policy_module().make_policy(weights)
