"""The family DQN (baselines/dqn_family/dqn_family.py, baselines/dqn_family): each game slot is stepped
under its variant's rules, a short run is deterministic for its seed, the shipped policy loads.

The baselines are reached by path (the package never imports ``baselines``).
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib
import torch

from gs_marl import cli, kernel, rollout, suites, training
from gs_marl.variants import get_variant, list_variants

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
dqn_family = training.load_module(BASELINES / "dqn_family" / "dqn_family.py")  # as its train.py loads it

SLOTS = ["reference", "fast-red", "short-horizon", "noisy", "red-discrete"]


def tiny(**extra):
    fields = dict(
        seed=5,
        variants=",".join(SLOTS),
        total_steps=3000,
        num_games=20,
        hidden=(16,),
        learning_starts=500,
        batch_size=32,
        exploration_steps=1500,
        eval_every=1500,
        validation_size=10,
        hard_probe=16,
    )
    return dqn_family.FamilyArgs(**{**fields, **extra})


def test_every_variant_by_default_and_unknown_names_are_refused():
    assert dqn_family.variant_names(dqn_family.FamilyArgs()) == [v.name for v in list_variants()]
    assert dqn_family.variant_names(dqn_family.FamilyArgs(variants="noisy, paper")) == ["noisy", "paper"]
    with pytest.raises(ValueError, match="unknown variant"):
        dqn_family.variant_names(dqn_family.FamilyArgs(variants="reference,nosuch"))


def test_each_slot_is_stepped_under_its_variants_rules():
    configs = [get_variant(name).config() for name in SLOTS]
    games = dqn_family.FamilyGames(configs, 13, np.random.default_rng(0))
    assert [sl.stop - sl.start for sl in games.slices] == [3, 3, 3, 2, 2]
    before = games.state.copy()
    actions = np.random.default_rng(1).integers(0, 10, 13)
    blue_seen = games.seen(np.random.default_rng(2))
    red_seen = games.red_seen.copy()
    games.step(actions)
    for cfg, sl in zip(configs, games.slices):
        state, t = before[sl].copy(), np.zeros(sl.stop - sl.start, np.int64)
        outcome = np.zeros_like(t, dtype=np.int8)
        # the noisy slot: red aims from what it saw, blue acted on what it saw (noise drawn)
        red_turn = kernel.greedy_red_actions(red_seen[sl], cfg) if cfg.observation_noise else None
        kernel.step_actions_inplace(state, t, outcome, actions[sl].copy(), cfg, red_turn=red_turn)
        np.testing.assert_array_equal(games.state[sl], state)
        np.testing.assert_array_equal(games.outcome[sl], outcome)
        np.testing.assert_array_equal(games.blue_obs[sl], kernel.observe(state)[0])
        assert (np.abs(blue_seen[sl] - kernel.observe(before[sl])[0]).max() > 0) == cfg.observation_noise
    # red flies at its own variant's speed in its slot
    moved = np.hypot(*(games.state[:, 3:5] - before[:, 3:5]).T)
    np.testing.assert_allclose(moved[games.slices[1]], 0.12)
    np.testing.assert_allclose(moved[games.slices[0]], 0.1)


def test_restarts_draw_each_slots_training_starts_and_a_tie_ends_a_game():
    configs = [get_variant(name).config() for name in ("reference", "long-range")]
    games = dqn_family.FamilyGames(configs, 400, np.random.default_rng(0))
    games.t[:] = 7
    games.restart(np.arange(400), np.random.default_rng(3), None, 0.0)
    assert not games.t.any()
    for cfg, sl in zip(configs, games.slices):
        bf, rf = kernel.can_fire(games.state[sl], cfg)
        assert not (bf | rf).any()
    terminated, truncated = dqn_family.ended(np.array([0, 1, 2, 3, 4], np.int8))
    assert terminated.tolist() == [False, True, True, False, True]
    assert truncated.tolist() == [False, False, False, True, False]


def test_a_tiny_run_is_deterministic_from_its_seed():
    def run(**extra):
        res = dqn_family.train(tiny(**extra))
        return [p.detach().clone() for p in res["final_network"].parameters()], res["log"]

    w1, log1 = run()
    w2, log2 = run()
    for a, b in zip(w1, w2):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    drop = ["seconds", "cpu_seconds"]
    pd.testing.assert_frame_equal(
        pd.DataFrame(log1).drop(columns=drop), pd.DataFrame(log2).drop(columns=drop)
    )
    assert {f"val_{name}" for name in SLOTS} <= set(log1[0])
    w3, _ = run(seed=6)
    assert any(not torch.equal(a, b) for a, b in zip(w1, w3))


def test_train_command_writes_the_run(tmp_path, monkeypatch):
    written = []  # the files of each submission the run writes

    def write_submission(*args, **kwargs):
        written.append([Path(f).resolve() for f in kwargs["files"]])
        return real_write_submission(*args, **kwargs)

    real_write_submission = training.write_submission
    monkeypatch.setattr(training, "write_submission", write_submission)
    out = tmp_path / "run"
    argv = [
        "train",
        "dqn_family",
        "--baselines-dir",
        str(BASELINES),
        "--seed",
        "0",
        "--out",
        str(out),
        "--steps",
        "1500",
        "--no-progress",
        "--set",
        "variants=reference,agile-red",
        "--set",
        "hidden=16",
        "--set",
        "learning_starts=500",
        "--set",
        "batch_size=32",
        "--set",
        "eval_every=1500",
        "--set",
        "validation_size=10",
        "--set",
        "hard_probe=16",
    ]
    assert cli.main(argv) == 0
    for name in ("log.csv", "best.pt", "final.pt", "win_rate.png", "args.json"):
        assert (out / name).stat().st_size > 0
    # the submission's model.py is written from its one source, not from this folder's copy
    assert written == [[(BASELINES / "dqn" / "model.py").resolve()]]
    assert (out / "submission" / "model.py").read_bytes() == (BASELINES / "dqn" / "model.py").read_bytes()
    with pytest.raises(SystemExit, match="--preset"):
        cli.main(argv + ["--preset", "paper"])


# ------------------------------------------------------------------ the shipped policy
def test_shipped_policy_loads_is_batched_deterministic_and_wins_canonical():
    from gs_marl.submissions.loading import load_submission, read_manifest

    folder = BASELINES / "dqn_family"
    manifest = tomllib.loads((folder / "submission.toml").read_text())
    assert manifest["side"] == "blue" and manifest["variant"] == "reference"
    assert read_manifest(folder)["files"] == ["model.py", "policy.py", "weights.pt"]
    assert (folder / "model.py").read_bytes() == (BASELINES / "dqn" / "model.py").read_bytes()
    assert "import dqn" not in (folder / "policy.py").read_text()
    policy = load_submission(str(folder)).policy
    obs = suites.training_starts(np.random.default_rng(0), 9, get_variant("reference").config())[:, :3]
    a = policy.act(obs)
    assert a.dtype == np.int64 and a.shape == (9,)
    np.testing.assert_array_equal(a, policy.act(obs))
    np.testing.assert_array_equal(a[3:5], policy.act(obs[3:5]))
    out = rollout.play(suites.to_states(suites.canonical()), policy, get_variant("reference").config())
    assert int((out.outcome == kernel.Outcome.BLUE_WIN).sum()) == 80


def test_trainer_runs_as_a_script_with_the_train_commands_options():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, str(BASELINES / "dqn_family" / "dqn_family.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "--set" in out.stdout and "--steps" in out.stdout and "dqn_family" in out.stdout
