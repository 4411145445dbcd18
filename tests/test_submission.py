"""gs_marl.submissions.writing: a written directory loads, plays and is taken by ``gs-marl submit`` as it
is; every trainer of the repository leaves one in OUT/submission."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - 3.10
    import tomli as tomllib

from gs_marl import board, cli
from gs_marl.submissions.loading import SubmissionError, load_submission
from gs_marl.submissions.writing import check_submission, to_toml, write_submission

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
BOARD_FAST = ["--tracks", "canonical", "--no-figures", "--quiet"]

PURE_PURSUIT = """
from gs_marl.policies import PurePursuit


def make_policy():
    return PurePursuit()
"""
GREEDY_RED = """
from gs_marl.policies import GreedyShooter


def make_policy():
    return GreedyShooter("red")
"""


def submit(directory: Path, board_dir: Path) -> pd.DataFrame:
    assert cli.main(["submit", str(directory), "--board-dir", str(board_dir), *BOARD_FAST]) == 0
    return board.read_results(board_dir)


def test_written_directory_is_submitted_as_it_is(tmp_path):
    directory = write_submission(
        tmp_path / "sub", name="pursuit-test", policy_source=PURE_PURSUIT, description="pure pursuit"
    )
    manifest = tomllib.loads((directory / "submission.toml").read_text())
    assert manifest["files"] == ["policy.py"] and manifest["side"] == "blue"
    results = submit(directory, tmp_path / "board")
    assert len(results) == 80 and set(results["submission"]) == {"pursuit-test"}


def test_weights_and_code_files_are_copied_and_listed(tmp_path):
    weights = tmp_path / "numbers.npy"
    weights.write_bytes(b"\x93NUMPY")
    helper = tmp_path / "helper.py"
    helper.write_text("TURN = 0\n")
    directory = write_submission(
        tmp_path / "sub", name="with-files", policy_source=PURE_PURSUIT, weights=weights, files=[helper]
    )
    manifest = tomllib.loads((directory / "submission.toml").read_text())
    assert manifest["files"] == ["policy.py", "helper.py", "weights.npy"]
    assert (directory / "weights.npy").read_bytes() == b"\x93NUMPY"


def test_a_red_submission_plays_as_red(tmp_path):
    directory = write_submission(tmp_path / "red", name="greedy-red", policy_source=GREEDY_RED, side="red")
    assert load_submission(directory).side == "red"
    out = check_submission(directory)
    assert out.outcome.shape == (80,) and (out.outcome != 0).all()


def test_existing_submission_is_kept_unless_overwrite(tmp_path):
    write_submission(tmp_path / "sub", name="first", policy_source=PURE_PURSUIT)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_submission(tmp_path / "sub", name="second", policy_source=PURE_PURSUIT)
    write_submission(tmp_path / "sub", name="second", policy_source=PURE_PURSUIT, overwrite=True)
    assert load_submission(tmp_path / "sub").name == "second"


def test_bad_arguments_and_a_failing_policy_are_errors(tmp_path):
    with pytest.raises(ValueError, match="exactly one"):
        write_submission(tmp_path / "a", name="x")
    with pytest.raises(ValueError, match="name"):
        write_submission(tmp_path / "b", name="bad,name", policy_source=PURE_PURSUIT)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        write_submission(
            tmp_path / "c", name="x", policy_source=PURE_PURSUIT, weights=tmp_path / "missing.pt"
        )
    broken = "import numpy as np\n\ndef make_policy():\n    return lambda obs: np.full(len(obs), 42)\n"
    with pytest.raises(SubmissionError, match="canonical suite"):
        write_submission(tmp_path / "d", name="broken", policy_source=broken)


def test_a_submission_that_fails_its_check_leaves_nothing_half_written(tmp_path):
    """Issue 30, item 2: a failed write left a half-written folder behind (its manifest with
    the wrong side). Now nothing lands, and an overwritten submission stays whole."""
    blue_policy_as_red = PURE_PURSUIT  # blue's actions are not red's turns: the check fails
    with pytest.raises(SubmissionError, match="nothing was written to"):
        write_submission(tmp_path / "red", name="wrong", policy_source=blue_policy_as_red, side="red")
    assert list(tmp_path.iterdir()) == []
    write_submission(tmp_path / "sub", name="first", policy_source=PURE_PURSUIT)
    broken = "import numpy as np\n\ndef make_policy():\n    return lambda obs: np.full(len(obs), 42)\n"
    with pytest.raises(SubmissionError):
        write_submission(tmp_path / "sub", name="second", policy_source=broken, overwrite=True)
    assert [p.name for p in tmp_path.iterdir()] == ["sub"]
    assert load_submission(tmp_path / "sub").name == "first"
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="holds files but no submission.toml"):
        write_submission(tmp_path / "notes", name="third", policy_source=PURE_PURSUIT)
    assert [p.name for p in (tmp_path / "notes").iterdir()] == ["todo.txt"]


def test_manifest_strings_are_escaped():
    text = to_toml({"name": 'a "quoted" \\ name', "files": ["policy.py"]})
    assert tomllib.loads(text) == {"name": 'a "quoted" \\ name', "files": ["policy.py"]}


TINY_TRAINING = {
    "dqn": [
        "--steps",
        "2048",
        "--set",
        "num_games=16",
        "--set",
        "hidden=16",
        "--set",
        "learning_starts=256",
        "--set",
        "batch_size=32",
        "--set",
        "exploration_steps=1024",
        "--set",
        "eval_every=1024",
        "--set",
        "validation_size=20",
    ],
    "ppo": [
        "--steps",
        "4096",
        "--set",
        "num_games=64",
        "--set",
        "num_steps=32",
        "--set",
        "eval_every=4096",
        "--set",
        "validation_size=20",
    ],
}


@pytest.mark.parametrize("trainer", sorted(TINY_TRAINING))
def test_trainer_leaves_a_submission_that_submit_takes(trainer, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", trainer, "--baselines-dir", str(BASELINES), "--seed", "0", "--out", str(out)]
    assert cli.main([*argv, "--no-progress", "--name", f"tiny-{trainer}", *TINY_TRAINING[trainer]]) == 0
    selected_wins = int(
        re.search(r"selected on validation: .*canonical (\d+)/80", capsys.readouterr().out)[1]
    )
    directory = out / "submission"
    manifest = tomllib.loads((directory / "submission.toml").read_text())
    assert manifest["files"] == ["policy.py", "model.py", "weights.pt"]
    assert (directory / "weights.pt").read_bytes() == (out / "best.pt").read_bytes()
    results = submit(directory, tmp_path / "board")
    assert set(results["submission"]) == {f"tiny-{trainer}"} and len(results) == 80
    # the board scores what the trainer's own evaluation of the selected checkpoint measured
    assert int((results["outcome"] == "blue_win").sum()) == selected_wins
