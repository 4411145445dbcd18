"""The board's commands as a newcomer meets them (issue 30, item 5): which board a command
finds, the path it says it wrote, `withdraw` leaving no stray file, `--no-figures` keeping the
README's figures, and `board --print` headers that are the README's."""

from __future__ import annotations

import re
import shutil
import textwrap
from pathlib import Path

import pytest

from gs_marl import board
from gs_marl.cli import main
from gs_marl.cli.options import default_board

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--tracks", "canonical", "--quiet"]

BLUE = """
    from gs_marl.policies import GreedyShooter
    def make_policy():
        return GreedyShooter("blue")
"""
SLOW_BLUE = """
    from gs_marl.policies import GreedyShooter
    def make_policy():
        return GreedyShooter("blue", speed="slow")
"""
RED = """
    from gs_marl.policies import GreedyShooter
    def make_policy():
        return GreedyShooter("red")
"""


def submission(root: Path, name: str, body: str, side: str = "blue") -> Path:
    d = root / name
    d.mkdir(parents=True)
    (d / "policy.py").write_text(textwrap.dedent(body))
    (d / "submission.toml").write_text(
        f'name = "{name}"\nside = "{side}"\nentry_point = "policy.py:make_policy"\n'
        f'description = "{name} for a test"\nauthors = ["a tester"]\n'
    )
    return d


def fake_clone(root: Path) -> Path:
    """A folder that looks like a clone of gs-marl: its pyproject names it, its board has rows."""
    root.mkdir(parents=True)
    (root / "pyproject.toml").write_text('[project]\nname = "gs-marl"\n')
    spec = submission(root / "baselines", "straight_blue", BLUE)
    argv = ["submit", str(spec), "--board", str(root / "leaderboard"), *FAST, "--no-figures"]
    assert main(argv) == 0
    return root


def test_the_board_is_found_from_the_current_directory_up(tmp_path, monkeypatch, capsys):
    """A command run inside another clone (a fork) writes that clone's board, not the one of
    the checkout gs_marl was installed from, and says which board it wrote."""
    clone = fake_clone(tmp_path / "fork")
    (clone / "docs" / "deep").mkdir(parents=True)
    shipped = (ROOT / "leaderboard" / "results.csv").read_bytes()
    monkeypatch.chdir(clone / "docs" / "deep")
    assert default_board() == clone.resolve() / "leaderboard"
    capsys.readouterr()
    assert main(["withdraw", "straight_blue", "--no-figures"]) == 0
    assert f"from {clone.resolve() / 'leaderboard' / 'results.csv'}" in capsys.readouterr().out
    assert (ROOT / "leaderboard" / "results.csv").read_bytes() == shipped
    # a folder whose pyproject names another project is not a clone: the checkout's board
    (tmp_path / "other" / "leaderboard").mkdir(parents=True)
    (tmp_path / "other" / "leaderboard" / "results.csv").write_text("")
    (tmp_path / "other" / "pyproject.toml").write_text('[project]\nname = "something-else"\n')
    monkeypatch.chdir(tmp_path / "other")
    assert default_board() == ROOT / "leaderboard"


def test_board_print_says_which_readme_it_wrote(tmp_path, capsys):
    clone = fake_clone(tmp_path / "clone")
    capsys.readouterr()
    assert main(["board", "--board", str(clone / "leaderboard"), "--print", "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert f"wrote {clone / 'leaderboard' / 'README.md'}" in captured.err
    assert captured.out.startswith("== canonical ==")


def test_withdraw_leaves_no_stray_submissions_json(tmp_path):
    """A bare file's name and authors live in submissions.json; withdrawing the last such
    entry used to leave the file behind holding {}."""
    board_dir = tmp_path / "leaderboard"
    bare = tmp_path / "bare.py"
    bare.write_text(textwrap.dedent(BLUE) + "policy = make_policy()\n")
    argv = ["submit", f"{bare}:policy", "--name", "bare", "--authors", "me", "--board", str(board_dir)]
    assert main([*argv, *FAST, "--no-figures"]) == 0
    assert set(board.read_submission_notes(board_dir)) == {"bare"}
    assert main(["withdraw", "bare", "--board", str(board_dir), "--no-figures"]) == 0
    assert not (board_dir / board.SUBMISSIONS).exists()


def test_no_figures_keeps_the_readmes_figures(tmp_path):
    """`--no-figures` skips redrawing, and the README still shows the figures on disk."""
    board_dir = tmp_path / "leaderboard"
    blue, slow = submission(tmp_path, "blue_a", BLUE), submission(tmp_path, "blue_b", SLOW_BLUE)
    assert main(["submit", str(blue), str(slow), "--board", str(board_dir), *FAST]) == 0  # drawn
    drawn = (board_dir / "README.md").read_text()
    assert "## Figures" in drawn and "trajectories_blue_b_canonical.png" in drawn
    assert main(["board", "--board", str(board_dir), "--no-figures"]) == 0
    assert (board_dir / "README.md").read_text() == drawn
    assert main(["withdraw", "blue_b", "--board", str(board_dir), "--no-figures"]) == 0
    readme = (board_dir / "README.md").read_text()
    assert "## Figures" in readme and "trajectories_blue_a_canonical.png" in readme
    assert "trajectories_blue_b_canonical.png" not in readme  # its entry is gone


def columns(line: str) -> list[str]:
    return re.split(r"\s{2,}", line.strip())


def readme_headers(readme: str) -> set[str]:
    return {c.strip() for line in readme.splitlines() if line.startswith("| rank |") for c in line.split("|")}


@pytest.fixture
def board_with_a_red(tmp_path) -> Path:
    board_dir = tmp_path / "leaderboard"
    board_dir.mkdir()
    shutil.copyfile(ROOT / "leaderboard" / board.OPTIMAL, board_dir / board.OPTIMAL)  # the gap columns
    blue, red = submission(tmp_path, "blue_a", BLUE), submission(tmp_path, "red_a", RED, side="red")
    assert main(["submit", str(blue), str(red), "--board", str(board_dir), *FAST, "--no-figures"]) == 0
    return board_dir


def test_printed_headers_are_the_readmes(board_with_a_red, capsys):
    """`board --print` printed "gap optimal" for two columns and a red column with no header."""
    capsys.readouterr()
    assert main(["board", "--board", str(board_with_a_red), "--print", "--no-figures"]) == 0
    blocks = capsys.readouterr().out.split("\n\n")
    readme = readme_headers((board_with_a_red / "README.md").read_text())
    titles = [b.splitlines()[0] for b in blocks]
    assert titles == ["== canonical ==", "== red submissions (against the blue field, canonical cases) =="]
    for block in blocks:
        header, *rows = block.splitlines()[1:]
        names = columns(header)
        assert set(names) <= readme, f"headers not in the README: {set(names) - readme}"
        assert rows and all(len(columns(r)) == len(names) for r in rows), block
    assert {"mean gap to optimal", "optimal-time wins"} <= set(columns(blocks[0].splitlines()[1]))
    assert columns(blocks[1].splitlines()[1]) == [
        "rank",
        "red",
        "blues faced",
        "cases won",
        "mean steps of wins",
        "wins per blue",
    ]
