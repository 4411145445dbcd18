"""The board: failed submissions change nothing, re-submitting is idempotent, concurrent
submissions both land, the optional optimality-gap columns, the generated README."""

import multiprocessing
import os
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from gs_marl import board
from gs_marl.cli import main
from gs_marl.policies import GreedyShooter
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import get_track

FAST = ["--tracks", "canonical", "--no-figures", "--quiet"]


def make_submission(root: Path, name: str, body: str) -> Path:
    d = root / name
    d.mkdir()
    (d / "policy.py").write_text(textwrap.dedent(body))
    (d / "submission.toml").write_text(
        f'name = "{name}"\nside = "blue"\nentry_point = "policy.py:make_policy"\n'
    )
    return d


GOOD = """
    from gs_marl.policies import GreedyShooter
    def make_policy():
        return GreedyShooter("blue")
"""
SLOW = """
    from gs_marl.policies import GreedyShooter
    def make_policy():
        return GreedyShooter("blue", speed="slow")
"""
BAD = """
    import numpy as np
    class Bad:
        def act(self, obs):
            return np.full(len(obs), 12)
    def make_policy():
        return Bad()
"""


def snapshot(board_dir: Path) -> dict:
    return {
        p.name: p.read_bytes()
        for p in sorted(board_dir.iterdir())
        if p.is_file() and not p.name.startswith(".")
    }


def test_failed_submission_changes_nothing_and_resubmit_is_idempotent(tmp_path, capsys):
    board_dir = tmp_path / "leaderboard"
    good = make_submission(tmp_path, "good", GOOD)
    assert main(["submit", str(good), "--board-dir", str(board_dir), *FAST]) == 0
    before = snapshot(board_dir)
    assert set(before) == {"results.csv", "README.md"}

    bad = make_submission(tmp_path, "bad", BAD)
    assert main(["submit", str(bad), "--board-dir", str(board_dir), *FAST]) == 1
    assert "INVALID" in capsys.readouterr().err
    assert snapshot(board_dir) == before  # byte-identical

    assert main(["submit", str(good), "--board-dir", str(board_dir), *FAST]) == 0
    assert snapshot(board_dir) == before  # identical content: identical board

    results = board.read_results(board_dir)
    assert len(results) == 80 and set(results["submission"]) == {"good"}
    # every row says what contained the run that scored it
    (protection,) = set(results["protection"])
    assert protection.startswith(("detected only", "isolated (Landlock ABI "))
    assert (board_dir / "README.md").read_text().count("| 1 | [good]") == 1

    # new content under the same name is another policy: refused, unless --replace
    (good / "policy.py").write_text(textwrap.dedent(SLOW))
    board.generate(board_dir, figures=False)
    before = snapshot(board_dir)
    assert "[good](../good) (changed since scored: re-submit)" in before["README.md"].decode()
    capsys.readouterr()
    assert main(["submit", str(good), "--board-dir", str(board_dir), *FAST]) == 1
    err = capsys.readouterr().err
    assert "is another policy" in err and "--replace" in err
    assert snapshot(board_dir) == before
    assert main(["submit", str(good), "--board-dir", str(board_dir), *FAST, "--replace"]) == 0
    assert "new content" in capsys.readouterr().err
    after = board.read_results(board_dir)
    assert len(after) == 80 and after["submission_hash"].iloc[0] != results["submission_hash"].iloc[0]
    assert "changed since scored" not in (board_dir / "README.md").read_text()


def test_glob_litter_is_skipped_and_missing_manifest_is_an_error(tmp_path, capsys):
    board_dir = tmp_path / "leaderboard"
    (tmp_path / "README.md").write_text("notes")
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "wip").mkdir()
    good = make_submission(tmp_path, "good", GOOD)
    code = main(
        [
            "submit",
            str(tmp_path / "README.md"),
            str(tmp_path / "__pycache__"),
            str(tmp_path / "wip"),
            str(good),
            "--board-dir",
            str(board_dir),
            *FAST,
        ]
    )
    err = capsys.readouterr().err
    assert code == 1
    assert "skip" in err and "README.md" in err and "__pycache__" in err
    assert "wip" in err and "no submission.toml" in err
    assert set(board.read_results(board_dir)["submission"]) == {"good"}  # the good one landed


def _submit_after(barrier, args):
    barrier.wait()
    os._exit(main(args))


def test_two_concurrent_submissions_both_land(tmp_path):
    # Two runner processes (forks of this one, for speed) released together at a barrier,
    # each running `gs-marl submit` into the same board. They play in-process
    # (--no-sandbox): a fork cannot use its parent's sandbox server, and the sandbox is
    # tested on its own; what is under test here is the board's lock and atomic writes.
    board_dir = tmp_path / "leaderboard"
    subs = [make_submission(tmp_path, "fast", GOOD), make_submission(tmp_path, "slow", SLOW)]
    ctx = multiprocessing.get_context("fork")
    barrier = ctx.Barrier(2)
    procs = [
        ctx.Process(
            target=_submit_after,
            args=(barrier, ["submit", str(s), "--board-dir", str(board_dir), *FAST, "--no-sandbox"]),
        )
        for s in subs
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(240)
        assert p.exitcode == 0
    results = board.read_results(board_dir)
    assert sorted(results["submission"].unique()) == ["fast", "slow"]
    assert len(results) == 160
    assert not list(board_dir.glob(".*.tmp"))


@pytest.fixture(scope="module")
def canonical_rows():
    track = get_track("canonical")
    meta = {"name": "pursuit", "spec": "x", "content_hash": "abc", "link": "https://e.org"}
    return evaluate.evaluate(GreedyShooter("blue"), track, meta)


def test_optimality_gap_columns(tmp_path, canonical_rows):
    won = canonical_rows[canonical_rows["outcome"] == "blue_win"].sort_values("case")
    assert len(won) >= 3
    cases, steps = won["case"].tolist()[:3], won["steps"].tolist()[:3]
    optimal = pd.DataFrame(
        {
            "preset": ["reference"] * 4 + ["paper"],
            "case": cases + [1, cases[0]],
            "found_steps": [steps[0] - 2, steps[1], steps[2], 30, 1],
            "lower_bound": [steps[0] - 2, steps[1] - 1, steps[2], 30, 1],
            "certified": ["true", "false", "true", "true", "true"],
            "actions": ["7 7", "2", "2", "2", "2"],
        }
    )
    optimal.to_csv(tmp_path / board.OPTIMAL, index=False)
    table = board.board_table(canonical_rows, board.read_optimal(tmp_path))
    row = table[table["track"] == "canonical"].iloc[0]
    # only the three won cases the planner solved (case 1 is not won; paper rows don't apply)
    assert row["gap_mean"] == pytest.approx(2 / 3)
    assert row["optimal_wins"] == 2
    text = board.markdown_tables(table, tmp_path)
    assert "mean gap to optimal" in text and "0.67" in text


def test_board_without_optimal_file_has_no_gap_columns(tmp_path, canonical_rows):
    table = board.board_table(canonical_rows, board.read_optimal(tmp_path))
    assert "gap_mean" not in table.columns
    assert "mean gap" not in board.markdown_tables(table, tmp_path)


def test_rows_replay_from_recorded_actions(canonical_rows):
    track = get_track("canonical")
    hashes = []
    for _, row in canonical_rows.head(5).iterrows():
        rollout = evaluate.replay_row(row, track)
        hashes.append(evaluate.trajectory_hashes(rollout)[0])
        assert evaluate.OUTCOME_NAMES[int(rollout.outcome[0])] == row["outcome"]
    assert hashes == canonical_rows["trajectory_hash"].head(5).tolist()


def test_board_command_regenerates_readme_and_figures(tmp_path, canonical_rows, capsys):
    board_dir = tmp_path / "leaderboard"
    board.update(board_dir, canonical_rows, figures=False)
    (board_dir / "README.md").unlink()
    assert main(["board", "--board-dir", str(board_dir), "--print"]) == 0
    out = capsys.readouterr().out
    assert "== canonical ==" in out and "pursuit" in out
    readme = (board_dir / "README.md").read_text()
    assert "[pursuit](https://e.org)" in readme
    figures = sorted(p.name for p in (board_dir / "figures").iterdir())
    assert figures == ["heatmap_canonical.png", "trajectories_pursuit_canonical.png"]
    assert "stale" not in readme

    # rows scored on another definition of the track are flagged for re-submission
    old = canonical_rows.assign(suite_hash="0" * 16)
    board.update(board_dir, old, figures=False)
    assert "pursuit](https://e.org) (stale: re-submit)" in (board_dir / "README.md").read_text()


def test_held_out_tracks_on_the_board(tmp_path, capsys):
    """`gs-marl submit --tracks ... held-out@...` lands rows stamped with each track's variant
    and the submission's trained variant; the README and `board --print` show one held-out
    table, not a table per held-out track."""
    board_dir = tmp_path / "leaderboard"
    sub = make_submission(tmp_path, "fast", GOOD)
    with (sub / "submission.toml").open("a") as f:
        f.write('variant = "fast-red"\n')
    tracks = ["canonical", "held-out@reference", "held-out@fast-red", "held-out@noisy"]
    assert (
        main(
            [
                "submit",
                str(sub),
                "--board-dir",
                str(board_dir),
                "--tracks",
                *tracks,
                "--no-figures",
                "--quiet",
            ]
        )
        == 0
    )
    results = board.read_results(board_dir)
    assert sorted(results["track"].unique()) == sorted(tracks)
    by_track = results.groupby("track")["variant"].unique()
    assert by_track["held-out@noisy"].tolist() == [
        "gs_marl/GreedyShooter-NoisePosition0.02-NoiseHeading1deg-v0"
    ]
    assert by_track["canonical"].tolist() == ["gs_marl/GreedyShooter-v0"]
    assert set(results["trained_variant"]) == {"gs_marl/GreedyShooter-RedSpeed0.12-v0"}
    assert len(results[results["track"] == "held-out@reference"]) == 200
    readme = (board_dir / "README.md").read_text()
    assert "### held-out variants" in readme and "### `held-out@" not in readme
    table = board.held_out_table(results).iloc[0]
    win = {
        t: results.loc[results["track"] == f"held-out@{t}", "outcome"].eq("blue_win").mean()
        for t in ("reference", "fast-red", "noisy")
    }
    assert table["trained_win_rate"] == win["fast-red"]
    assert table["held_out_mean"] == pytest.approx((win["reference"] + win["noisy"]) / 2)
    capsys.readouterr()
    assert main(["board", "--board-dir", str(board_dir), "--print", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "== held-out variants ==" in out and "== held-out@" not in out
