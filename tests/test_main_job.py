"""The main job (``make leaderboard``: ``gs-marl submit --only-changed``) scores only what
changed, verifying the rest by replay; one entry is one policy (``--replace``)."""

import shutil
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from gs_marl import board
from gs_marl.board import verify
from gs_marl.cli import main
from gs_marl.cli import submit as submit_cli

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ["--tracks", "canonical", "paper", "--no-figures", "--quiet"]
SLOW = """
    from gs_marl.policies import GreedyShooter
    def make_policy():
        return GreedyShooter("blue", speed="slow")
"""


def board_bytes(board_dir: Path) -> dict:
    """The board's files, its dot files (the lock and its generation counter) aside."""
    return {
        p.name: p.read_bytes()
        for p in sorted(board_dir.iterdir())
        if p.is_file() and not p.name.startswith(".")
    }


@pytest.fixture()
def repo(tmp_path):
    """Two scripted blues beside a board (as baselines/ is beside leaderboard/), scored on two tracks."""
    for name in ("pure_pursuit", "lag_pursuit"):
        shutil.copytree(ROOT / "baselines" / name, tmp_path / name)
    board_dir = tmp_path / "leaderboard"
    specs = [str(tmp_path / "pure_pursuit"), str(tmp_path / "lag_pursuit")]
    assert main(["submit", *specs, "--board-dir", str(board_dir), *TRACKS]) == 0
    return tmp_path, board_dir, specs


def no_scoring(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("scored although nothing changed")

    monkeypatch.setattr(submit_cli, "score", refuse)


def test_only_changed_scores_nothing_when_every_row_is_current(repo, monkeypatch, capsys):
    _, board_dir, specs = repo
    before = board_bytes(board_dir)
    no_scoring(monkeypatch)
    assert main(["submit", *specs, "--board-dir", str(board_dir), *TRACKS, "--only-changed"]) == 0
    out = capsys.readouterr().out
    assert out.count("2 track(s) verified by replay") == 2 and "current pure_pursuit" in out
    assert board_bytes(board_dir) == before


def test_only_changed_rescores_a_row_that_does_not_replay(repo, capsys):
    _, board_dir, specs = repo
    before = board_bytes(board_dir)
    path = board_dir / board.RESULTS
    rows = pd.read_csv(path, dtype=str, keep_default_na=False)
    hit = rows.index[
        (rows["submission"] == "lag_pursuit") & (rows["track"] == "paper") & (rows["case"] == "7")
    ]
    actions = rows.loc[hit[0], "blue_actions"]
    rows.loc[hit, "blue_actions"] = ("0" if actions[0] != "0" else "1") + actions[1:]
    path.write_text(rows.to_csv(index=False, lineterminator="\n"))
    assert main(["submit", *specs, "--board-dir", str(board_dir), *TRACKS, "--only-changed"]) == 0
    captured = capsys.readouterr()
    assert "lag_pursuit paper: case 7 does not replay: scored again" in captured.err
    assert "current pure_pursuit" in captured.out and "ok   lag_pursuit" in captured.out
    assert board_bytes(board_dir) == before  # scored again, the same rows


def test_only_changed_rescores_stale_stamps(repo, capsys):
    _, board_dir, specs = repo
    before = board_bytes(board_dir)
    path = board_dir / board.RESULTS
    rows = pd.read_csv(path, dtype=str, keep_default_na=False)
    rows.loc[rows["track"] == "canonical", "suite_hash"] = "0123456789abcdef"
    path.write_text(rows.to_csv(index=False, lineterminator="\n"))
    assert main(["submit", specs[0], "--board-dir", str(board_dir), *TRACKS, "--only-changed"]) == 0
    assert "pure_pursuit canonical: suite_hash 0123456789abcdef (now " in capsys.readouterr().err
    after = board.read_results(board_dir)
    stale = after[(after["track"] == "canonical") & (after["submission"] == "lag_pursuit")]
    assert set(stale["suite_hash"]) == {"0123456789abcdef"}  # not named: left as it was
    fresh = after[(after["track"] == "canonical") & (after["submission"] == "pure_pursuit")]
    assert set(fresh["suite_hash"]) != {"0123456789abcdef"}
    assert before["results.csv"] != board_bytes(board_dir)["results.csv"]


def test_new_content_under_a_taken_name_is_refused_then_replaced_whole(repo, capsys):
    root, board_dir, specs = repo
    (root / "pure_pursuit" / "policy.py").write_text(textwrap.dedent(SLOW))
    before = board_bytes(board_dir)
    for extra in ([], ["--only-changed"]):
        assert main(["submit", specs[0], "--board-dir", str(board_dir), *TRACKS, *extra]) == 1
        err = capsys.readouterr().err
        assert "the board's entry pure_pursuit is another policy" in err and "--replace" in err
        assert board_bytes(board_dir) == before
    # a replacement on one track replaces every track's rows of the entry at once
    args = ["submit", specs[0], "--board-dir", str(board_dir), "--tracks", "canonical", "--no-figures"]
    assert main([*args, "--quiet", "--replace"]) == 0
    rows = board.read_results(board_dir)
    mine = rows[rows["submission"] == "pure_pursuit"]
    assert set(mine["track"]) == {"canonical"} and mine["submission_hash"].nunique() == 1
    assert verify.mixed_entries(rows) == {}
    assert set(rows.loc[rows["submission"] == "lag_pursuit", "track"]) == {"canonical", "paper"}


def test_board_refuses_an_entry_with_two_content_hashes(repo, capsys):
    _, board_dir, _ = repo
    path = board_dir / board.RESULTS
    rows = pd.read_csv(path, dtype=str, keep_default_na=False)
    rows.loc[(rows["submission"] == "lag_pursuit") & (rows["track"] == "paper"), "submission_hash"] = "f" * 16
    path.write_text(rows.to_csv(index=False, lineterminator="\n"))
    assert main(["board", "--board-dir", str(board_dir), "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "entry lag_pursuit has rows of 2 content hashes" in err and "--replace" in err
    with pytest.raises(ValueError, match="lag_pursuit: its rows would carry two content hashes"):
        board.update(board_dir, board.read_results(board_dir).query("track == 'canonical'"), figures=False)


def test_replay_in_batches_finds_a_tampered_game_of_a_large_suite():
    from gs_marl.policies import GreedyShooter
    from gs_marl.scoring import evaluate
    from gs_marl.scoring.tracks import get_track

    track = get_track("fair-1000")
    rows = evaluate.evaluate(GreedyShooter("blue"), track)
    assert len(rows) > verify.REPLAY_BATCH * 3 and verify._replay(rows, track) == ""
    k = 700
    rows.loc[k, "trajectory_hash"] = "0" * 16
    assert verify._replay(rows, track) == f"case {int(rows.loc[k, 'case'])} does not replay"
    assert verify._replay(rows.sample(frac=1, random_state=0), track) != ""  # any row order
