"""The PPO baseline: a tiny run learns, and the shipped model scores what its README says."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PPO_DIR = ROOT / "baselines" / "ppo"

from gs_marl import kernel, rollout, suites, training  # noqa: E402
from gs_marl.config import make_config  # noqa: E402
from gs_marl.policies import RandomPolicy  # noqa: E402

ppo = training.load_module(PPO_DIR / "ppo.py")  # as its train.py loads it

CFG = make_config("reference")
CANONICAL = suites.to_states(suites.canonical())


def canonical_score(policy) -> tuple[int, float]:
    out = rollout.play(CANONICAL, policy, CFG)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return int(win.sum()), float(out.steps[win].mean()) if win.any() else float("nan")


def test_gae_by_hand():
    # one game, 3 steps, a win at the last: advantages are discounted TD errors
    rewards = ppo.torch.tensor([[0.0], [0.0], [1.0]])
    values = ppo.torch.tensor([[0.5], [0.6], [0.7]])
    dones = ppo.torch.tensor([[0.0], [0.0], [1.0]])
    adv, ret = ppo.gae(rewards, values, dones, ppo.torch.tensor([9.0]), gamma=0.9, lam=0.5)
    d2 = 1.0 - 0.7  # terminal: no bootstrap from next_value
    d1 = 0.9 * 0.7 - 0.6
    d0 = 0.9 * 0.6 - 0.5
    a2, a1 = d2, d1 + 0.45 * d2
    a0 = d0 + 0.45 * a1
    np.testing.assert_allclose(adv[:, 0].numpy(), [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(ret.numpy(), (adv + values).numpy())


def test_tiny_run_beats_random():
    args = ppo.Args(
        seed=0, total_steps=98_304, num_games=256, num_steps=32, eval_every=98_304, validation_size=100
    )
    result = ppo.train(args)
    assert result["log"] and result["log"][-1]["steps"] == 98_304
    random_wins, _ = canonical_score(RandomPolicy("blue", seed=0))
    wins, _ = canonical_score(ppo.ArgmaxPolicy(result["best_model"]))
    assert wins >= random_wins + 20, (wins, random_wins)


def readme_score() -> tuple[int, float]:
    text = (PPO_DIR / "README.md").read_text()
    m = re.search(r"Canonical score: \*\*(\d+)/80\*\*, mean steps to win \*\*([\d.]+)\*\*", text)
    assert m, "README.md states no 'Canonical score: **W/80**, mean steps to win **S**' line"
    return int(m.group(1)), float(m.group(2))


def test_shipped_model_scores_what_the_readme_says():
    spec = importlib.util.spec_from_file_location("ppo_policy", PPO_DIR / "policy.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    policy = module.make_policy()
    first = policy.act(CANONICAL[:5, :3])
    assert first.dtype == np.int64 and np.array_equal(first, policy.act(CANONICAL[:5, :3]))
    wins, steps = canonical_score(policy)
    want_wins, want_steps = readme_score()
    assert wins == want_wins
    assert steps == pytest.approx(want_steps, abs=0.005)


def test_policy_imports_the_network_not_the_trainer():
    """policy.py loads model.py alone, so editing ppo.py leaves the submission's hash."""
    import subprocess
    import sys

    code = (
        "import sys, gs_marl; gs_marl.load_policy('baselines/ppo'); "
        "print(any(getattr(m, '__file__', '') and m.__file__.endswith('ppo.py') "
        "for m in list(sys.modules.values())))"
    )
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
