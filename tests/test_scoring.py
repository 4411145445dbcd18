"""Scoring: the board's scores of the scripted baselines equal an independent play-through of
the PettingZoo ParallelEnv; rows, stamps, summaries; the evaluate and show commands."""

import json

import numpy as np
import pandas as pd
import pytest

import gs_marl
from gs_marl import sandbox, suites
from gs_marl.cli import main
from gs_marl.policies import GreedyShooter
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import TRACKS, csv_track, get_track

OUTCOME = {1: "blue_win", 2: "red_win", 3: "draw"}


def play_through_parallel_env(spec: str, preset: str = "reference") -> pd.DataFrame:
    """The canonical suite through N ParallelEnvs in lockstep, one env step at a time.

    Blue's policy is asked once per step for all N games, finished ones included (their last
    observation, their action ignored): the batched protocol, so a seeded random policy draws
    the same stream as in the batched kernel. Red plays GreedyShooter("red") on its own
    observation, a float64 array of shape (1,).
    """
    blue = gs_marl.load_policy(spec)
    blue.reset()
    suite = suites.canonical()
    red = GreedyShooter("red", preset=preset)
    envs, obs = [], []
    for _, c in suite.iterrows():
        env = gs_marl.parallel_env(preset=preset)
        o, _ = env.reset(
            options={"blue": (c.blue_x, c.blue_y, c.blue_heading), "red": (c.red_x, c.red_y, c.red_heading)}
        )
        envs.append(env)
        obs.append(o)
    outcome = [0] * len(envs)
    steps = [0] * len(envs)
    while not all(outcome):
        actions = blue.act(np.stack([o["blue_0"] for o in obs]))
        for i, env in enumerate(envs):
            if outcome[i]:
                continue
            turn = red.act(obs[i]["red_0"][None])
            assert turn.dtype == np.float64 and turn.shape == (1,)
            obs[i], _, term, trunc, infos = env.step({"blue_0": int(actions[i]), "red_0": turn})
            if term["blue_0"] or trunc["blue_0"]:
                outcome[i] = infos["blue_0"]["outcome"]
                steps[i] = infos["blue_0"]["step"]
    finals = np.stack([env.state() for env in envs])
    return pd.DataFrame(
        {
            "case": suite["case"],
            "outcome": [OUTCOME[o] for o in outcome],
            "steps": steps,
            **{c: finals[:, j] for j, c in enumerate(evaluate.FINAL_COLUMNS)},
        }
    )


@pytest.mark.parametrize("baseline", ["baselines/random", "baselines/pure_pursuit"])
def test_scripted_baselines_match_parallel_env_play_through(baseline):
    result = sandbox.run(baseline, [get_track("canonical")])  # the path `gs-marl submit` takes
    assert result.verdict.ok, str(result.verdict)
    board_rows = result.rows.sort_values("case").reset_index(drop=True)
    env_rows = play_through_parallel_env(baseline)
    assert board_rows["outcome"].tolist() == env_rows["outcome"].tolist()
    assert board_rows["steps"].tolist() == env_rows["steps"].tolist()
    np.testing.assert_allclose(
        board_rows[list(evaluate.FINAL_COLUMNS)].to_numpy(),
        env_rows[list(evaluate.FINAL_COLUMNS)].to_numpy(),
        atol=1e-12,
    )


def test_rows_are_tidy_and_stamped():
    track = get_track("canonical")
    rows = evaluate.evaluate(GreedyShooter("blue"), track, {"name": "gs", "content_hash": "h", "spec": "s"})
    assert list(rows.columns) == list(evaluate.ROW_COLUMNS)
    assert len(rows) == 80 and rows["case"].tolist() == list(range(1, 81))
    assert set(rows["package_version"]) == {gs_marl.__version__}
    assert set(rows["suite_hash"]) == {suites.suite_hash(suites.canonical())}
    assert set(rows["config_hash"]) == {gs_marl.make_config("reference").config_hash()}
    assert set(rows["submission_hash"]) == {"h"}
    assert (rows["blue_actions"].str.len() == rows["steps"]).all()
    assert rows["trajectory_hash"].nunique() == 80


def test_summary_counts_and_wilson_interval():
    rows = pd.DataFrame(
        {
            "submission": "s",
            "track": "t",
            "case": range(1, 11),
            "outcome": ["blue_win"] * 7 + ["red_win"] * 2 + ["draw"],
            "steps": [10, 20, 30, 40, 50, 60, 70, 5, 5, 100],
        }
    )
    s = evaluate.summarize(rows).iloc[0]
    assert (s["n"], s["wins"], s["losses"], s["draws"]) == (10, 7, 2, 1)
    assert s["mean_steps_to_win"] == 40 and s["max_steps_to_win"] == 70
    # Wilson 95% for 7/10 (a textbook value): [0.3968, 0.8922]
    assert s["win_rate_low"] == pytest.approx(0.3968, abs=1e-4)
    assert s["win_rate_high"] == pytest.approx(0.8922, abs=1e-4)
    low, high = evaluate.wilson_interval([0, 80], [80, 80])
    assert low[0] == 0 and high[1] == pytest.approx(1)


def test_rank_by_wins_then_mean_steps():
    table = pd.DataFrame(
        {
            "track": "t",
            "submission": ["a", "b", "c", "d"],
            "wins": [5, 7, 7, 0],
            "mean_steps_to_win": [10.0, 30.0, 20.0, np.nan],
        }
    )
    assert evaluate.rank(table)["submission"].tolist() == ["c", "b", "a", "d"]


def test_tracks_are_defined():
    assert list(TRACKS) == ["canonical", "paper", "fair-1000", "lead-pursuit"]
    assert len(get_track("fair-1000").load_suite()) == 1000
    assert get_track("paper").config().name == "paper"
    assert get_track("lead-pursuit").red_policy().side == "red"
    with pytest.raises(ValueError, match="unknown track"):
        get_track("nope")


def test_evaluate_json_on_a_csv_suite(tmp_path, capsys):
    suite = suites.canonical()
    path = suites.save_csv(suite[suite["case"].isin([3, 50])], tmp_path / "two.csv")
    assert main(["evaluate", "baselines/pure_pursuit", "--suite", str(path), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["track"] == "csv:two" and payload["verdict"]["status"] == "VALID"
    assert [c["case"] for c in payload["cases"]] == [3, 50]
    assert payload["summary"]["n"] == 2
    assert set(payload["stamps"]) == {"package_version", "suite_hash", "config_hash", "submission_hash"}
    # same per-case results as the canonical track's rows for those cases
    rows = evaluate.evaluate(GreedyShooter("blue"), csv_track(path))
    assert [c["steps"] for c in payload["cases"]] == rows["steps"].tolist()


def test_show_draws_one_engagement(tmp_path, capsys):
    out = tmp_path / "case.png"
    assert main(["show", "baselines/pure_pursuit", "--case", "50", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "case" not in capsys.readouterr().err
    assert main(["show", "baselines/pure_pursuit", "--case", "81", "--out", str(out)]) == 2
