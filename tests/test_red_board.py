"""Reds as submissions: ``--red SPEC`` in the sandbox, red verdicts, red entries on the board."""

import json
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gs_marl import board, sandbox, suites
from gs_marl.cli import main
from gs_marl.policies import LeadPursuit
from gs_marl.sandbox import ERROR, INVALID, TIMEOUT, VALID, Limits
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import RED_FIELD, csv_track, get_track, red_field_track, with_config
from gs_marl.submissions.loading import hash_directory

ROOT = Path(__file__).resolve().parent.parent
RED_DIR = ROOT / "tests" / "data" / "red_submission"
CASES = [1, 25, 41]

REDS = """
import time
import numpy as np

class Base:
    side = "red"
    def act(self, obs):
        return self.out(np.asarray(obs))

class Straight(Base):
    def out(self, obs):
        return np.zeros(len(obs))

class OutOfRange(Base):
    def out(self, obs):
        a = np.zeros(len(obs))
        a[1] = 1.0          # beyond pi/12, the second game: case 25
        return a

class NaN(Base):
    def out(self, obs):
        a = np.zeros(len(obs))
        a[2] = np.nan       # the third game: case 41
        return a

class WrongShape(Base):
    def out(self, obs):
        return np.zeros((len(obs), 2))

class Raises(Base):
    def out(self, obs):
        raise RuntimeError("red kaboom")

class Sleeps(Base):
    def out(self, obs):
        time.sleep(30)
        return np.zeros(len(obs))

class FloatIndex(Base):
    def out(self, obs):
        return np.full(len(obs), 4.0)   # a float under the discrete form
"""


@pytest.fixture(scope="module")
def reds(tmp_path_factory):
    root = tmp_path_factory.mktemp("reds")
    (root / "reds.py").write_text(textwrap.dedent(REDS))
    suite = suites.canonical()
    path = suites.save_csv(suite[suite["case"].isin(CASES)], root / "three.csv")
    return root / "reds.py", path


def red_track(reds, name, **config):
    path, suite = reds
    return with_config(csv_track(suite), red=f"{path}:{name}", **config)


def test_red_spec_plays_as_the_scripted_red_and_stamps_its_hash():
    """The test red directory is LeadPursuitRed: through --red SPEC it gives the lead-pursuit
    track's games exactly, its content hash in red_hash, its actions recorded."""
    spec_track = with_config(get_track("canonical"), red=str(RED_DIR))
    result = sandbox.run("baselines/lead_pursuit", [spec_track])
    assert result.verdict.status == VALID, result.verdict
    rows = result.rows
    scripted = evaluate.evaluate(LeadPursuit(), get_track("lead-pursuit"))
    assert list(rows["outcome"]) == list(scripted["outcome"])
    assert list(rows["trajectory_hash"]) == list(scripted["trajectory_hash"])
    assert set(rows["red_hash"]) == {hash_directory(RED_DIR)}
    assert set(rows["red"]) == {str(RED_DIR)}
    assert rows["red_actions"].str.len().min() > 0 and set(scripted["red_actions"]) == {""}
    row = rows.iloc[10]
    replayed = evaluate.replay_row(row, spec_track)
    assert int(replayed.steps[0]) == row["steps"]
    assert evaluate.OUTCOME_NAMES[int(replayed.outcome[0])] == row["outcome"]


@pytest.mark.parametrize(
    "name, status, case, words",
    [
        ("Straight", VALID, None, ""),
        ("OutOfRange", INVALID, 25, "outside"),
        ("NaN", INVALID, 41, "not a finite turn"),
        ("WrongShape", INVALID, None, "shape"),
        ("Raises", ERROR, None, "red kaboom"),
    ],
)
def test_red_verdicts(reds, name, status, case, words):
    v = sandbox.check_and_score("baselines/lead_pursuit", [red_track(reds, name)], Limits()).verdict
    assert v.status == status, v
    assert v.case == case
    assert words in v.message
    if status != VALID:
        assert v.message.startswith("red opponent reds:")


def test_red_float_index_under_the_discrete_form_is_invalid(reds):
    track = red_track(reds, "FloatIndex", variant="red-discrete")
    v = sandbox.check_and_score("baselines/lead_pursuit", [track], Limits()).verdict
    assert v.status == INVALID and "integers in 0..8" in v.message


def test_red_that_hangs_is_a_timeout_in_the_sandbox(reds):
    v = sandbox.run("baselines/lead_pursuit", [red_track(reds, "Sleeps")], Limits(call_s=1.0)).verdict
    assert v.status == TIMEOUT and "red opponent" in v.message


def test_unknown_red_is_refused_before_anything_runs(capsys):
    with pytest.raises(ValueError, match="unknown red opponent"):
        with_config(get_track("canonical"), red="no/such/red")
    assert main(["evaluate", "baselines/lead_pursuit", "--red", "no/such/red"]) == 2
    assert "unknown red opponent" in capsys.readouterr().err


# --------------------------------------------------------------------------- the board
@pytest.fixture()
def field(tmp_path):
    """A board with two scripted blues (copied beside it, as baselines/ is beside leaderboard/)."""
    for name in ("lead_pursuit", "brake_and_turn"):
        shutil.copytree(ROOT / "baselines" / name, tmp_path / name)
    shutil.copytree(RED_DIR, tmp_path / "red")
    board_dir = tmp_path / "board"
    blues = [str(tmp_path / "lead_pursuit"), str(tmp_path / "brake_and_turn")]
    args = [
        "submit",
        *blues,
        "--tracks",
        "canonical",
        "--board-dir",
        str(board_dir),
        "--quiet",
        "--no-figures",
    ]
    assert main(args) == 0
    return tmp_path, board_dir


def submit(board_dir, spec):
    return main(["submit", str(spec), "--board-dir", str(board_dir), "--quiet", "--no-figures"])


def board_bytes(board_dir):
    """The board's files, its lock files aside (the lock, the lock's generation counter)."""
    return {
        p.name: p.read_bytes()
        for p in sorted(board_dir.iterdir())
        if p.is_file() and not p.name.startswith(".")
    }


def test_red_submission_is_scored_against_the_blue_field(field):
    root, board_dir = field
    assert submit(board_dir, root / "red") == 0
    results = board.read_results(board_dir)
    reds = results[results["side"] == "red"]
    assert set(reds["track"]) == {RED_FIELD} and set(reds["submission"]) == {"test_lead_pursuit_red"}
    assert sorted(reds["blue"].unique()) == ["brake_and_turn", "lead_pursuit"]
    assert len(reds) == 160
    # the red's games against lead_pursuit are the lead-pursuit track's for that blue
    scripted = evaluate.evaluate(LeadPursuit(), get_track("lead-pursuit"))
    mine = reds[reds["blue"] == "lead_pursuit"]
    assert list(mine["trajectory_hash"]) == list(scripted["trajectory_hash"])
    table = board.red_table(results)
    row = table.iloc[0]
    assert row["per_blue"]["lead_pursuit"] == (int(scripted["outcome"].eq("red_win").sum()), 80)
    assert row["wins"] == int(reds["outcome"].eq("red_win").sum()) and row["n"] == 160
    assert not row["field_changed"]
    readme = (board_dir / board.README).read_text()
    assert "## Red submissions" in readme and "test_lead_pursuit_red" in readme
    # the blue tables are the blues' only
    assert set(board.board_table(results)["submission"]) == {"lead_pursuit", "brake_and_turn"}
    # every red row replays from its recorded actions
    track = red_field_track("lead_pursuit", str(root / "lead_pursuit"))
    replayed = evaluate.replay_row(mine.iloc[5], track)
    assert int(replayed.steps[0]) == mine.iloc[5]["steps"]
    # the red's directory changes: the red table says so
    (root / "red" / "notes.txt").write_text("new content")
    assert main(["board", "--board-dir", str(board_dir), "--no-figures"]) == 0
    assert (
        "test_lead_pursuit_red](../red) (changed since scored: re-submit)"
        in (board_dir / board.README).read_text()
    )


def test_blue_submission_rows_are_unchanged_by_red_entries(field):
    root, board_dir = field
    before = board.read_results(board_dir)
    assert submit(board_dir, root / "red") == 0
    after = board.read_results(board_dir)
    blue_after = after[after["side"] == "blue"].reset_index(drop=True)
    assert blue_after.equals(before.reset_index(drop=True))
    # the same red again: every file byte-identical
    once = board_bytes(board_dir)
    assert submit(board_dir, root / "red") == 0
    assert board_bytes(board_dir) == once


def test_failing_red_submission_leaves_the_board_byte_identical(field, capsys):
    root, board_dir = field
    bad = root / "bad_red"
    shutil.copytree(RED_DIR, bad)
    (bad / "submission.toml").write_text(
        (bad / "submission.toml").read_text().replace("test_lead_pursuit_red", "bad_red")
    )
    (bad / "policy.py").write_text(
        "import numpy as np\n\nclass Red:\n    side = 'red'\n    def act(self, obs):\n"
        "        a = np.zeros(len(obs))\n        a[3] = np.nan\n        return a\n\n"
        "def make_policy():\n    return Red()\n"
    )
    before = board_bytes(board_dir)
    assert submit(board_dir, bad) == 1
    err = capsys.readouterr().err
    assert "FAIL" in err and "INVALID" in err and "case 4" in err
    assert board_bytes(board_dir) == before


def test_red_submission_without_a_blue_field_fails_cleanly(tmp_path, capsys):
    shutil.copytree(RED_DIR, tmp_path / "red")
    assert submit(tmp_path / "board", tmp_path / "red") == 1
    assert "no blue submission" in capsys.readouterr().err


def test_a_board_from_before_red_submissions_reads_with_empty_red_columns(tmp_path):
    frame = evaluate.evaluate(lambda obs: 7, get_track("canonical"))
    old = frame.drop(columns=["red_hash", "blue", "blue_hash", "red_actions"])
    old.to_csv(tmp_path / board.RESULTS, index=False)
    results = board.read_results(tmp_path)
    assert list(results.columns) == list(evaluate.ROW_COLUMNS)
    assert set(results["red_hash"]) == set(results["blue"]) == set(results["red_actions"]) == {""}
    np.testing.assert_array_equal(results["steps"], frame["steps"])


def test_one_command_scores_its_blues_before_its_reds(tmp_path):
    """``gs-marl submit baselines/*`` on a fresh board: the red faces the blues of the same
    command, whatever their order on the command line."""
    for name in ("lead_pursuit", "brake_and_turn"):
        shutil.copytree(ROOT / "baselines" / name, tmp_path / name)
    shutil.copytree(RED_DIR, tmp_path / "red")
    board_dir = tmp_path / "board"
    specs = [str(tmp_path / n) for n in ("red", "lead_pursuit", "brake_and_turn")]
    args = [
        "submit",
        *specs,
        "--tracks",
        "canonical",
        "--board-dir",
        str(board_dir),
        "--quiet",
        "--no-figures",
    ]
    assert main(args) == 0
    table = board.red_table(board.read_results(board_dir))
    assert sorted(table.iloc[0]["per_blue"]) == ["brake_and_turn", "lead_pursuit"]


def test_show_draws_a_game_against_a_red_spec(tmp_path, capsys):
    out = tmp_path / "case.png"
    args = ["show", "baselines/lead_pursuit", "--case", "7", "--red", str(RED_DIR), "--out", str(out)]
    assert main(args) == 0
    assert out.stat().st_size > 0 and "wrote" in capsys.readouterr().out


@pytest.fixture(scope="module")
def shared_field(tmp_path_factory):
    root = tmp_path_factory.mktemp("field")
    shutil.copytree(ROOT / "baselines" / "lead_pursuit", root / "lead_pursuit")
    board_dir = root / "board"
    args = [
        "submit",
        str(root / "lead_pursuit"),
        "--tracks",
        "canonical",
        "--board-dir",
        str(board_dir),
        "--quiet",
    ]
    assert main([*args, "--no-figures"]) == 0
    return root, board_dir


@pytest.mark.parametrize(
    "name, verdict",
    [
        ("OutOfRange", "INVALID (track red-field/blue=lead_pursuit, case 2, step 1)"),
        ("WrongShape", "INVALID (track red-field/blue=lead_pursuit, step 1)"),
        ("Raises", "ERROR (track red-field/blue=lead_pursuit, step 1)"),
        ("Sleeps", "TIMEOUT (track red-field/blue=lead_pursuit, step 1)"),
    ],
)
def test_bad_red_submissions_get_their_verdict_and_leave_the_board_alone(
    shared_field, reds, name, verdict, capsys
):
    root, board_dir = shared_field
    bad = root / f"bad_{name}"
    if not bad.exists():
        bad.mkdir()
        shutil.copy(reds[0], bad / "reds.py")
        (bad / "submission.toml").write_text(
            f'name = "bad_{name}"\nauthors = ["t"]\nside = "red"\nentry_point = "reds.py:{name}"\n'
        )
    before = board_bytes(board_dir)
    args = ["submit", str(bad), "--board-dir", str(board_dir), "--quiet", "--no-figures", "--call-limit", "2"]
    assert main(args) == 1
    assert verdict in capsys.readouterr().err
    assert board_bytes(board_dir) == before


def test_evaluate_of_a_red_plays_the_field_and_writes_nothing(shared_field, capsys):
    root, board_dir = shared_field
    before = board_bytes(board_dir)
    assert main(["evaluate", str(RED_DIR), "--board-dir", str(board_dir), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    scripted = evaluate.evaluate(LeadPursuit(), get_track("lead-pursuit"))
    assert payload["side"] == "red" and payload["n"] == 80
    assert payload["per_blue"]["lead_pursuit"]["red_wins"] == int(scripted["outcome"].eq("red_win").sum())
    assert board_bytes(board_dir) == before


def test_only_changed_keeps_a_current_red_and_scores_it_when_the_field_changes(field, monkeypatch, capsys):
    from gs_marl.cli import submit as submit_cli

    root, board_dir = field
    assert submit(board_dir, root / "red") == 0
    before = board_bytes(board_dir)
    scored = []
    real_score = submit_cli.score
    monkeypatch.setattr(submit_cli, "score", lambda *a, **k: scored.append(1) or real_score(*a, **k))
    again = ["submit", str(root / "red"), "--board-dir", str(board_dir), "--quiet", "--no-figures"]
    capsys.readouterr()
    assert main([*again, "--only-changed"]) == 0
    assert "current test_lead_pursuit_red" in capsys.readouterr().out and not scored
    assert board_bytes(board_dir) == before
    # a blue of the field is replaced by other content: the red plays the field again
    (root / "brake_and_turn" / "notes.txt").write_text("new content")
    blue = ["submit", str(root / "brake_and_turn"), "--board-dir", str(board_dir), "--tracks", "canonical"]
    assert main([*blue, "--quiet", "--no-figures", "--replace"]) == 0
    assert main([*again, "--only-changed"]) == 0
    assert "blue brake_and_turn has new content" in capsys.readouterr().err and len(scored) == 2
    assert not board.red_table(board.read_results(board_dir))["field_changed"].any()
