"""Short critical sections: the board's writers prepare their change without the lock and check,
under it, that the board is still the one they read (gs_marl.board.commit); the sandbox's board
guard takes no lock where the child is isolated; holds are logged; a writer killed mid-write
leaves temp files that the next holder deletes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from gs_marl import board, io, sandbox, suites
from gs_marl.board import exploitability
from gs_marl.policies.scripted import GreedyShooter, Straight
from gs_marl.sandbox import INVALID, VALID
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import csv_track, get_track


@pytest.fixture(scope="module")
def rows():
    track = get_track("canonical")
    one = evaluate.evaluate(
        GreedyShooter("blue"), track, {"name": "pursuit", "spec": "", "content_hash": "a1"}
    )
    two = evaluate.evaluate(Straight(), track, {"name": "straight", "spec": "", "content_hash": "b2"})
    return one, two


def land_under_the_lock(folder, rows):
    """A writer that takes the board's lock without queueing (as a submission's notes do)."""
    with io.lock(folder):
        merged = board.merge(board.read_results(folder), rows)
        io.atomic_write(folder / "results.csv", board.results_text(merged))


def test_commit_redoes_its_work_when_another_writer_got_in_between(tmp_path, rows):
    one, two = rows
    calls = []

    def change(results):
        calls.append(sorted(results["submission"].unique()))
        if len(calls) == 1:  # a writer outside the queue lands while this one prepares
            land_under_the_lock(tmp_path, two)
        return board.merge(results, one)

    done = board.commit(tmp_path, change, figures=False)
    assert calls == [[], ["straight"]]  # the second attempt read the other writer's rows
    assert done.attempts == 2 and not done.locked_throughout and done.wrote
    results = board.read_results(tmp_path)
    assert sorted(results["submission"].unique()) == ["pursuit", "straight"] and len(results) == 160
    assert (tmp_path / "README.md").read_text() == board.readme_text(tmp_path, results, figures=False)


def test_commit_under_contention_finishes_with_the_lock_held(tmp_path, rows):
    one, two = rows
    others = [two, one]  # someone else lands during each unlocked attempt

    def change(results):
        if others:
            land_under_the_lock(tmp_path, others.pop(0))
        return board.merge(results, one.assign(submission="third"))

    done = board.commit(tmp_path, change, figures=False, attempts=2)
    assert done.locked_throughout and done.attempts == 3
    assert "third" in set(board.read_results(tmp_path)["submission"])


def test_withdraw_names_the_entries_when_the_name_is_not_one(tmp_path, rows):
    board.update(tmp_path, rows[0], figures=False)
    with pytest.raises(KeyError, match="no entry named 'nobody' on .* \\(entries: pursuit\\)"):
        board.withdraw(tmp_path, "nobody", figures=False)
    removed, left = board.withdraw(tmp_path, "pursuit", figures=False)
    assert len(removed) == 80 and left.empty


def test_every_hold_is_logged_and_the_generation_is_even_after(tmp_path, monkeypatch, rows):
    log = tmp_path / "locks.jsonl"
    monkeypatch.setenv(io.LOCK_LOG, str(log))
    folder = tmp_path / "leaderboard"
    board.update(folder, rows[0], figures=False)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["lock"] for r in records] == [io.BOARD_LOCK, io.COMMIT_LOCK]  # the inner one released first
    assert records[0]["held_s"] < 2.0 and records[0]["pid"] == os.getpid()
    assert io.generation(folder) == 2


def test_a_killed_writers_temp_file_is_swept_by_the_next_holder(tmp_path):
    code = (
        "import os, tempfile\n"
        f"fd, _ = tempfile.mkstemp(prefix=f'.results.csv.{{os.getpid()}}.', suffix='.tmp', dir={str(tmp_path)!r})\n"
        "os.write(fd, b'half')\n"
        "os.kill(os.getpid(), 9)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=False)
    (left,) = io.temporaries(tmp_path)
    assert io.is_temporary(left.name)
    with io.lock(tmp_path):
        pass
    assert io.temporaries(tmp_path) == []


def _three_cases(tmp_path):
    suite = suites.canonical()
    return csv_track(suites.save_csv(suite[suite["case"].isin([1, 25, 41])], tmp_path / "three.csv"))


@pytest.mark.skipif(not sandbox.isolation_available(), reason="needs Landlock and seccomp")
def test_an_isolated_evaluation_takes_no_board_lock(tmp_path, monkeypatch, rows):
    folder = tmp_path / "leaderboard"
    board.update(folder, rows[0], figures=False)
    log = tmp_path / "locks.jsonl"
    monkeypatch.setenv(io.LOCK_LOG, str(log))
    r = sandbox.run("baselines/pure_pursuit", [_three_cases(tmp_path)], board_dir=folder)
    assert r.verdict.ok and r.verdict.protection.startswith("isolated")
    assert not log.exists()  # no lock was taken, none released


def test_the_unlocked_guard_tells_a_writer_from_a_tamperer(tmp_path, rows):
    folder = tmp_path / "leaderboard"
    board.update(folder, rows[0], figures=False)
    before = (folder / "results.csv").read_bytes()
    with sandbox.BoardGuard(folder, hold=False) as guard:
        board.update(folder, rows[1], figures=False)  # a legitimate writer, under the lock
        judged = guard.judge(sandbox.SandboxResult(sandbox.Verdict(VALID)))
    assert judged.verdict.ok and not guard.compared
    after = (folder / "results.csv").read_bytes()
    assert after != before
    with sandbox.BoardGuard(folder, hold=False) as guard:
        (folder / "results.csv").write_text("forged\n")  # no lock, no generation: not a writer
        judged = guard.judge(sandbox.SandboxResult(sandbox.Verdict(VALID)))
    assert (judged.verdict.status, judged.verdict.check) == (INVALID, "board") and guard.compared
    assert (folder / "results.csv").read_bytes() == after  # restored


def test_an_exploit_row_for_content_that_changed_is_refused(tmp_path):
    spec = tmp_path / "mine"
    spec.mkdir()
    (spec / "policy.py").write_text("def policy(obs):\n    return 7\n")
    (spec / "submission.toml").write_text(
        'name = "mine"\nauthors = ["A"]\nentry_point = "policy.py:policy"\n'
    )
    from gs_marl.submissions.loading import content_hash_of

    row = {c: "" for c in exploitability.COLUMNS}
    row.update(name="mine", side="blue", submission_hash=content_hash_of(spec), lost_cases="1 2")
    exploitability.update(tmp_path, row, spec=str(spec))
    (spec / "policy.py").write_text("def policy(obs):\n    return 2\n")  # edited during a search
    with pytest.raises(exploitability.StaleSearch, match="changed during the search"):
        exploitability.update(tmp_path, {**row, "lost": "9"}, spec=str(spec))
    table = pd.read_csv(tmp_path / exploitability.EXPLOITABILITY, keep_default_na=False)
    assert list(table["name"]) == ["mine"] and str(table["lost"].iloc[0]) == ""


def test_the_board_command_writes_only_the_readme(tmp_path, rows, capsys):
    from gs_marl.cli import main

    folder = tmp_path / "leaderboard"
    board.update(folder, rows[0], figures=False)
    stat = (folder / "results.csv").stat()
    (folder / "README.md").write_text("stale\n")
    assert main(["board", "--board", str(folder), "--no-figures"]) == 0
    assert (folder / "results.csv").stat().st_ino == stat.st_ino
    assert (folder / "README.md").read_text() == board.readme_text(folder, figures=False)
    assert Path(capsys.readouterr().out.split()[-1]) == folder / "README.md"


def test_an_exploit_row_and_the_readme_land_in_one_critical_section(tmp_path, rows, monkeypatch):
    folder = tmp_path / "leaderboard"
    board.update(folder, rows[0], figures=False)
    log = tmp_path / "locks.jsonl"
    monkeypatch.setenv(io.LOCK_LOG, str(log))
    row = {c: "" for c in exploitability.COLUMNS}
    row.update(name="pursuit", side="blue", cases=80, lost=3, lost_cases="1 2 3", not_replayed="")
    board.record_exploitability(folder, row, figures=False)
    readme = (folder / "README.md").read_text()
    assert "## Exploitability" in readme and "| pursuit | blue | 3/80 |" in readme
    assert readme == board.readme_text(folder, figures=False)  # what a fresh board writes
    holds = [json.loads(line) for line in log.read_text().splitlines()]
    assert [h["lock"] for h in holds] == [io.BOARD_LOCK, io.COMMIT_LOCK]  # one board-lock hold, queued
