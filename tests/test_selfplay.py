"""PSRO self-play (baselines/selfplay): determinism, snapshots as submissions, meta-strategies."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gs_marl import get_variant, kernel, make_config, rollout, suites, training
from gs_marl.cli import main
from gs_marl.submissions.loading import load_submission

ROOT = Path(__file__).resolve().parents[1]
psro = training.load_module(ROOT / "baselines" / "selfplay" / "psro.py")
trainer = training.load_module(ROOT / "baselines" / "selfplay" / "train.py")

#: A run small enough for a test: one iteration, oracles of two kernel batches' worth of steps.
TINY = [
    "--iterations",
    "1",
    "--set",
    "oracle_steps=1024",
    "--set",
    "first_oracle_steps=1024",
    "--set",
    "eval_every=512",
    "--set",
    "learning_starts=256",
    "--set",
    "batch_size=64",
    "--set",
    "hidden=16,16",
    "--set",
    "validation_size=16",
    "--set",
    "payoff_size=8",
    "--set",
    "exploit_max_states=50",
    "--no-progress",
]
TIMING_COLUMNS = ("seconds", "seconds_with_exploit")


def selfplay(out: Path, *extra: str) -> pd.DataFrame:
    assert (
        main(["selfplay", "--out", str(out), "--baselines-dir", str(ROOT / "baselines"), *TINY, *extra]) == 0
    )
    return pd.read_csv(out / "log.csv")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("selfplay") / "a"
    selfplay(out, "--seed", "5")
    return out


def test_same_seed_same_run(tiny_run, tmp_path):
    first = pd.read_csv(tiny_run / "log.csv")
    second = selfplay(tmp_path / "b", "--seed", "5")
    pd.testing.assert_frame_equal(
        first.drop(columns=list(TIMING_COLUMNS)), second.drop(columns=list(TIMING_COLUMNS))
    )
    for name in ("selfplay_blue_s5_it1", "selfplay_red_s5_it1"):
        assert (tiny_run / name / "weights.pt").read_bytes() == (
            tmp_path / "b" / name / "weights.pt"
        ).read_bytes()
    for name in ("log.csv", "payoff.csv", "nash_conv.png", "payoff.png", "args.json"):
        assert (tiny_run / name).is_file()
    row = first.iloc[0]
    assert math.isclose(row["nash_conv"], row["blue_gain"] + row["red_gain"])
    assert 0 <= row["blue_canonical_vs_greedy"] <= 80 and 0 <= row["red_canonical_vs_dqn"] <= 80
    assert math.isfinite(row["blue_exploit_losses"])  # the best-response search ran
    payoff = pd.read_csv(tiny_run / "payoff.csv", index_col=0)
    assert list(payoff.index) == ["dqn", "blue_01"]
    assert list(payoff.columns) == ["greedy", "lead_pursuit", "red_01"]
    assert payoff.to_numpy().min() >= -1 and payoff.to_numpy().max() <= 1


def test_snapshots_are_submissions(tiny_run):
    config = make_config("reference")
    starts = suites.to_states(suites.canonical())
    red = load_submission(str(tiny_run / "selfplay_red_s5_it1"))
    blue = load_submission(str(tiny_run / "selfplay_blue_s5_it1"))
    assert (red.side, blue.side) == ("red", "blue")
    assert (red.name, blue.name) == ("selfplay_red_s5_it1", "selfplay_blue_s5_it1")
    assert red.authors == ["gs-marl user"]
    for side in ("red", "blue"):  # the network's one source, copied by write_submission
        snapshot = tiny_run / f"selfplay_{side}_s5_it1"
        assert (snapshot / "model.py").read_bytes() == (ROOT / "baselines" / "dqn" / "model.py").read_bytes()
        assert (snapshot / "policy.py").read_bytes() == (
            ROOT / "baselines" / "selfplay" / "snapshot_policy.py"
        ).read_bytes()
    turns = red.policy.act(kernel.observe(starts)[1])
    assert turns.dtype == np.float64 and np.all(np.abs(turns) <= config.red_turn_limit)
    assert set(np.round(turns / config.red_turn_limit * 4, 9)) <= set(range(-4, 5))
    actions = blue.policy.act(kernel.observe(starts)[0])
    assert actions.dtype == np.int64 and actions.min() >= 0 and actions.max() <= 9
    out = rollout.play(starts, blue.policy, config, red=red.policy)  # the checked play path
    assert out.outcome.shape == (80,) and np.all(out.outcome > 0)


def test_a_runs_snapshots_never_take_the_shipped_names(tiny_run):
    """Issue 30, item 3: a run wrote selfplay_blue and selfplay_red, the shipped entries'
    names, and submitting one replaced part of the shipped entry's rows."""
    names = {p.name for p in tiny_run.iterdir() if (p / "submission.toml").is_file()}
    names |= {p.name for p in (tiny_run / "pool").iterdir()}
    assert names == {"selfplay_blue_s5_it1", "selfplay_red_s5_it1"}
    for folder in [tiny_run / n for n in sorted(names)] + sorted((tiny_run / "pool").iterdir()):
        assert load_submission(str(folder)).name == folder.name


def test_the_printed_pick_says_why():
    rows = [
        dict(iteration=1, blue_canonical_vs_greedy=79, blue_exploit_losses=40.0, red_canonical_vs_dqn=42),
        dict(iteration=2, blue_canonical_vs_greedy=74, blue_exploit_losses=80.0, red_canonical_vs_dqn=36),
        dict(iteration=3, blue_canonical_vs_greedy=77, blue_exploit_losses=80.0, red_canonical_vs_dqn=42),
    ]
    assert trainer.blue_pick(rows) == (
        1,
        "iteration 1: 79/80 vs the greedy shooter, the most of 3; none reached 80/80",
    )
    assert trainer.red_pick(rows) == (
        3,
        "iteration 3: 42/80 wins vs the shipped DQN, the most of 3 (the latest of 2 with 42)",
    )
    rows[1]["blue_canonical_vs_greedy"] = 80
    assert trainer.blue_pick(rows) == (
        2,
        "iteration 2: 80/80 vs the greedy shooter (1 of 3 iterations reached it), "
        "80 losses to the capped best-response search: the fewest of those, then the latest",
    )


def test_symmetric_variant_red_flies_blue_actions(tmp_path, capsys):
    frame = selfplay(tmp_path, "--variant", "symmetric", "--set", "blue_start=fresh")
    assert frame["red_canonical_vs_dqn"].tolist() == [-1]  # the shipped DQN is a reference-preset blue
    out = capsys.readouterr().out
    assert (
        "red pick selfplay_red_s0_it1: iteration 1: the latest of 1 (no shipped DQN plays under this preset)"
        in out
    )
    assert "blue pick selfplay_blue_s0_it1: iteration 1: " in out
    red = load_submission(str(tmp_path / "selfplay_red_s0_it1"))
    assert red.variant == get_variant("symmetric").id
    actions = red.policy.act(kernel.observe(suites.to_states(suites.canonical()))[1])
    assert actions.dtype == np.int64 and actions.min() >= 0 and actions.max() <= 9
    pool = [m.name for m in psro.scripted_reds(psro.engagement("symmetric"))]
    assert pool == ["greedy", "lead_pursuit"]


def test_snapped_lead_pursuit_plays_the_discrete_forms():
    for name, first, count in (("red-discrete", 0, 9), ("symmetric", 5, 5)):
        config = psro.engagement(name)
        lead = psro.scripted_reds(config)[1].policy
        obs = kernel.observe(suites.to_states(suites.fair(50, 3)))[1]
        index = lead.act(obs)
        assert index.dtype == np.int64 and index.min() >= first and index.max() < first + count
        rollout.check_red_actions(index, 50, config)


def test_meta_strategies():
    rps = np.array([[0.0, -1, 1], [1, 0, -1], [-1, 1, 0]])
    blue, red = psro.nash(rps)
    np.testing.assert_allclose(blue, 1 / 3, atol=1e-9)
    np.testing.assert_allclose(red, 1 / 3, atol=1e-9)
    m = np.arange(6.0).reshape(2, 3)
    assert [s.tolist() for s in psro.uniform(m)] == [[0.5, 0.5], [1 / 3, 1 / 3, 1 / 3]]
    assert [s.tolist() for s in psro.latest(m)] == [[0, 1], [0, 0, 1]]
    np.testing.assert_allclose(psro.anchored(np.array([0.0, 0.5, 0.5]), 0.25), [0.25, 0.375, 0.375])
    with pytest.raises(ValueError, match="blue_anchor"):
        psro.check_args(psro.Args(blue_anchor=1.5))
    with pytest.raises(ValueError, match="meta must be one of"):
        psro.check_args(psro.Args(meta="best"))


def test_picks():
    rows = [
        dict(iteration=1, blue_canonical_vs_greedy=80, blue_exploit_losses=40.0, red_canonical_vs_dqn=50),
        dict(iteration=2, blue_canonical_vs_greedy=79, blue_exploit_losses=10.0, red_canonical_vs_dqn=61),
        dict(
            iteration=3,
            blue_canonical_vs_greedy=80,
            blue_exploit_losses=float("nan"),
            red_canonical_vs_dqn=61,
        ),
        dict(iteration=4, blue_canonical_vs_greedy=80, blue_exploit_losses=38.0, red_canonical_vs_dqn=12),
    ]
    assert trainer.pick_blue(rows) == 4  # 80/80 first, then the fewest found losses
    assert trainer.pick_red(rows) == 3  # the most wins against the DQN, then the latest
    assert trainer.pick_blue([dict(rows[1])]) == 2  # none at 80/80: the most canonical wins


def test_unknown_preset_and_missing_trainer(tmp_path, capsys):
    with pytest.raises(SystemExit, match="no-such"):
        main(
            [
                "selfplay",
                "--variant",
                "no-such",
                "--out",
                str(tmp_path),
                "--baselines-dir",
                str(ROOT / "baselines"),
            ]
        )
    assert main(["selfplay", "--baselines-dir", str(tmp_path)]) == 2
    assert "no trainer 'selfplay'" in capsys.readouterr().err


def test_the_options_moved_to_the_command_line_and_the_old_module_still_imports():
    import argparse
    import importlib
    import sys

    from gs_marl.cli import selfplay as command

    parser = argparse.ArgumentParser()
    trainer.configure(parser)  # the trainer's options are the command's
    assert {a.dest for a in parser._actions} >= {"seed", "preset", "iterations", "meta", "set", "out"}
    sys.modules.pop("gs_marl.selfplay", None)
    with pytest.warns(DeprecationWarning, match="gs_marl.selfplay moved to gs_marl.cli.selfplay"):
        old = importlib.import_module("gs_marl.selfplay")
    assert old.add_arguments is command.add_arguments and old.TRAINER == "selfplay"
