"""gs-marl crossplay: every blue against every red, its rows, re-play check and ratings."""

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gs_marl import make_config, suites
from gs_marl.cli import main
from gs_marl.crossplay import (
    ROW_COLUMNS,
    Player,
    baseline_players,
    crossplay_rows,
    player_from_spec,
    ratings,
    scripted_red,
    verify_records,
    win_rate_matrix,
)
from gs_marl.policies import GreedyShooter
from gs_marl.rollout import play
from gs_marl.sandbox import Limits, isolation_available

ROOT = Path(__file__).resolve().parents[1]
CASES = 8
PURE_PURSUIT = str(ROOT / "baselines" / "pure_pursuit")
RANDOM = str(ROOT / "baselines" / "random")


def red_submission(root: Path, name: str, act_body: str) -> str:
    """A red submission directory whose act() returns ``act_body`` (an expression in obs)."""
    directory = root / name
    directory.mkdir()
    (directory / "submission.toml").write_text(
        textwrap.dedent(
            f"""\
            name = "{name}"
            authors = ["tests"]
            side = "red"
            entry_point = "policy.py:make_policy"
            description = "a test red"
            preset = "reference"
            """
        )
    )
    (directory / "policy.py").write_text(
        textwrap.dedent(
            f"""\
            import numpy as np


            class Red:
                side = "red"

                def act(self, obs):
                    obs = np.asarray(obs)
                    return {act_body}


            def make_policy():
                return Red()
            """
        )
    )
    return str(directory)


def players(*specs, side):
    return [player_from_spec(s, side) for s in specs]


def test_rows_match_direct_play():
    blues = players(PURE_PURSUIT, RANDOM, side="blue")
    reds = players("greedy", "lead-pursuit", side="red")
    rows, failures = crossplay_rows(blues, reds, cases=CASES, sandbox=False)
    assert failures == []
    assert tuple(rows.columns) == ROW_COLUMNS
    assert len(rows) == 2 * 2 * CASES
    assert set(rows["protection"]) == {"none"}
    config = make_config("reference")
    starts = suites.to_states(suites.canonical().iloc[:CASES])
    for red in ("greedy", "lead-pursuit"):
        direct = play(
            starts, GreedyShooter("blue", config=config, speed="fast"), config, red=scripted_red(red, config)
        )
        mine = rows[(rows.blue == "pure_pursuit") & (rows.red == red)].sort_values("case")
        np.testing.assert_array_equal(mine["steps"].to_numpy(), direct.steps)
        codes = {"blue_win": 1, "red_win": 2, "draw": 3, "tie": 4}
        np.testing.assert_array_equal(mine["outcome"].map(codes).to_numpy(), direct.outcome)


def test_rows_agree_with_the_board():
    # The board's canonical track is the shipped pure pursuit against the greedy shooter.
    board = pd.read_csv(ROOT / "leaderboard" / "results.csv")
    board = board[(board.track == "canonical") & (board.submission == "pure_pursuit")]
    rows, _ = crossplay_rows(players(PURE_PURSUIT, side="blue"), players("greedy", side="red"), cases=CASES)
    merged = rows.merge(board, on="case", suffixes=("", "_board"))
    assert len(merged) == CASES
    assert (merged["trajectory_hash"] == merged["trajectory_hash_board"]).all()
    assert (merged["outcome"] == merged["outcome_board"]).all()


def test_sandboxed_play_with_a_red_submission(tmp_path):
    straight = red_submission(tmp_path, "straight_red", "np.zeros(obs.shape[0])")
    blues = players(PURE_PURSUIT, side="blue")
    reds = players("greedy", straight, side="red")
    assert reds[1].name == "straight_red"
    contained, failures = crossplay_rows(blues, reds, cases=CASES, sandbox=True)
    assert failures == []
    if isolation_available():  # the red was loaded after the ruleset, its files allowed
        assert contained["protection"].str.startswith("isolated").all()
    in_process, _ = crossplay_rows(blues, reds, cases=CASES, sandbox=False)
    same = ["blue", "red", "case", "outcome", "steps", "trajectory_hash", "blue_hash", "red_hash"]
    pd.testing.assert_frame_equal(contained[same], in_process[same])
    assert (contained.loc[contained.red == "straight_red", "red_hash"] != "").all()


def test_relative_red_specs_are_found_from_the_working_directory(tmp_path, monkeypatch):
    red_submission(tmp_path, "straight_red", "np.zeros(obs.shape[0])")
    (tmp_path / "file_red.py").write_text(
        "import numpy as np\n\n\nclass Red:\n    side = 'red'\n\n"
        "    def act(self, obs):\n        return np.zeros(np.asarray(obs).shape[0])\n"
    )
    monkeypatch.chdir(tmp_path)
    reds = players("straight_red", "file_red.py:Red", side="red")
    rows, failures = crossplay_rows(players(PURE_PURSUIT, side="blue"), reds, cases=4)
    assert failures == []
    assert set(rows["red"]) == {"straight_red", "file_red.py:Red"}


def test_a_bad_red_fails_its_own_pairs_only(tmp_path):
    nan_red = red_submission(tmp_path, "nan_red", "np.full(obs.shape[0], np.nan)")
    blues = players(PURE_PURSUIT, side="blue")
    reds = players("greedy", nan_red, side="red")
    rows, failures = crossplay_rows(blues, reds, cases=CASES, sandbox=True)
    assert set(rows["red"]) == {"greedy"}
    assert len(failures) == 1 and "nan_red" in failures[0] and "INVALID" in failures[0]
    assert "not a finite turn" in failures[0]


def test_a_raising_or_hanging_red_fails_its_own_pair(tmp_path):
    raising = red_submission(tmp_path, "raising_red", "1 / 0")
    hanging = red_submission(tmp_path, "hanging_red", "__import__('time').sleep(20)")
    blues = players(PURE_PURSUIT, side="blue")
    reds = players(raising, "greedy", hanging, side="red")
    rows, failures = crossplay_rows(blues, reds, cases=CASES, limits=Limits(call_s=1.0))
    assert set(rows["red"]) == {"greedy"}
    assert len(failures) == 2
    assert "raising_red" in failures[0] and "ERROR" in failures[0] and "ZeroDivisionError" in failures[0]
    assert "hanging_red" in failures[1] and "TIMEOUT" in failures[1]


def test_a_blue_that_is_a_red_is_refused(tmp_path):
    straight = red_submission(tmp_path, "straight_red", "np.zeros(obs.shape[0])")
    rows, failures = crossplay_rows(
        [Player("straight_red", straight, "blue")], players("greedy", side="red"), cases=CASES, sandbox=True
    )
    assert rows.empty
    assert len(failures) == 1 and "side 'red'" in failures[0]


def test_tampered_records_do_not_replay():
    from gs_marl.crossplay import game_records

    config = make_config("reference")
    starts = suites.to_states(suites.canonical().iloc[:CASES])
    records = game_records(
        play(
            starts,
            GreedyShooter("blue", config=config, speed="fast"),
            config,
            red=scripted_red("greedy", config),
            record=True,
        )
    )
    verify_records(records, starts, config)
    records["outcome"][3] = 1 if records["outcome"][3] != 1 else 2
    with pytest.raises(ValueError, match="game 3 does not re-play"):
        verify_records(records, starts, config)


def test_ratings_order_and_gauge():
    blues = players(PURE_PURSUIT, RANDOM, side="blue")
    reds = players("greedy", "lead-pursuit", side="red")
    rows, _ = crossplay_rows(blues, reds, cases=16, sandbox=False)
    table = ratings(rows, n_boot=30, seed=1)
    assert list(table.columns) == [
        "player",
        "side",
        "games",
        "score",
        "bt_rating",
        "bt_low",
        "bt_high",
        "nash_rating",
        "nash_weight",
    ]
    by = table.set_index("player")
    assert by.loc["greedy", "bt_rating"] == 0.0  # the anchor
    assert by.loc["pure_pursuit", "bt_rating"] > by.loc["random", "bt_rating"]
    assert (table.bt_low <= table.bt_rating + 1e-9).all() and (table.bt_rating <= table.bt_high + 1e-9).all()
    for side in ("blue", "red"):
        assert table[table.side == side].nash_weight.sum() == pytest.approx(1.0)
    matrix = win_rate_matrix(rows)
    expected = rows[(rows.blue == "random") & (rows.red == "greedy")]["outcome"].map(
        {"blue_win": 1.0, "draw": 0.5, "tie": 0.5, "red_win": 0.0}
    )
    assert matrix.loc["random", "greedy"] == pytest.approx(expected.mean())


def test_default_players_are_the_baselines_by_side():
    blues, reds = baseline_players(ROOT / "baselines")
    assert [r.name for r in reds[:2]] == ["greedy", "lead-pursuit"]
    assert {"dqn", "ppo", "pure_pursuit"} <= {b.name for b in blues}
    assert all(p.side == "blue" for p in blues) and all(p.side == "red" for p in reds)


def test_command_writes_rows_heatmap_and_ratings(tmp_path, capsys):
    out = tmp_path / "report"
    code = main(
        [
            "crossplay",
            "--blues",
            PURE_PURSUIT,
            RANDOM,
            "--reds",
            "greedy",
            "lead-pursuit",
            "--cases",
            str(CASES),
            "--bootstrap",
            "10",
            "--no-sandbox",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    rows = pd.read_csv(out / "crossplay.csv")
    assert len(rows) == 2 * 2 * CASES
    table = pd.read_csv(out / "ratings.csv")
    assert set(table.player) == {"pure_pursuit", "random", "greedy", "lead-pursuit"}
    assert (out / "win_rate.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "2 blues x 2 reds on 8 cases" in capsys.readouterr().out


def test_snapshots_join_the_players(tmp_path, capsys):
    pool = tmp_path / "pool"
    pool.mkdir()
    red_submission(pool, "snapshot_red", "np.zeros(obs.shape[0])")
    (pool / "notes").mkdir()  # no manifest: skipped
    out = tmp_path / "report"
    args = ["crossplay", "--blues", PURE_PURSUIT, "--reds", "greedy", "--snapshots", str(pool)]
    assert main([*args, "--cases", "4", "--bootstrap", "5", "--no-sandbox", "--out", str(out)]) == 0
    assert set(pd.read_csv(out / "ratings.csv").player) == {"pure_pursuit", "greedy", "snapshot_red"}
    assert main([*args[:-1], str(tmp_path / "missing"), "--no-sandbox"]) == 2
    assert "argument --snapshots:" in capsys.readouterr().err


def test_command_refuses_duplicate_names(capsys):
    assert main(["crossplay", "--blues", PURE_PURSUIT, PURE_PURSUIT, "--no-sandbox"]) == 2
    assert "share a name" in capsys.readouterr().err


@pytest.mark.parametrize(
    "bad, message",
    [
        (["--cases", "0"], "argument --cases: expected an integer >= 1, got '0'"),
        (["--cases", "81"], "--cases must be 1..80"),
        (["--bootstrap", "0"], "argument --bootstrap: expected an integer >= 1, got '0'"),
        (["--prior-sd", "0"], "argument --prior-sd: expected a number > 0, got '0'"),
        (["--prior-sd", "nan"], "argument --prior-sd: expected a number > 0, got 'nan'"),
        (["--workers", "0"], "argument --workers: expected an integer >= 1, got '0'"),
    ],
)
def test_command_refuses_bad_numbers(bad, message, capsys):
    assert main(["crossplay", "--blues", PURE_PURSUIT, "--no-sandbox", *bad]) == 2
    assert message in capsys.readouterr().err


def test_unknown_blue_spec_is_named(tmp_path, capsys):
    out = tmp_path / "report"
    code = main(
        ["crossplay", "--blues", "no/such/dir", PURE_PURSUIT, "--reds", "greedy", "--cases", "4"]
        + ["--bootstrap", "5", "--out", str(out)]
    )
    assert code == 2  # refused where it is parsed, before anything plays
    err = capsys.readouterr().err
    assert "argument --blues: 'no/such/dir' does not exist" in err
    assert not out.exists()
