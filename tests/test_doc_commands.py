"""Every ``gs-marl`` command the docs and the README show parses as written (its options,
values and paths are accepted), and the workflows a newcomer runs first run exactly as
written, in a copy of the repository, to exit status 0 (marked ``workflow``: about 1.5 min
on 2 cores, so ``make test-integrations`` runs it and ``make test`` does not)."""

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gs_marl import board, suites
from gs_marl.cli import parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
BOARD_ENTRIES = ("brake_and_turn", "pure_pursuit", "dqn")
POLICY = "from gs_marl.policies import GreedyShooter\npolicy = GreedyShooter('blue')\n"


def shell_blocks(text: str) -> list[str]:
    """The bodies of a page's fenced blocks that hold shell (``bash``, ``console``, ``sh`` or
    no language)."""
    blocks, body, lang = [], None, ""
    for line in text.splitlines():
        if line.startswith("```"):
            if body is None:
                body, lang = [], line[3:].strip()
            else:
                if lang in ("bash", "console", "sh", ""):
                    blocks.append("\n".join(body))
                body = None
        elif body is not None:
            body.append(line)
    return blocks


def documented_commands() -> list[tuple[str, str]]:
    """``(page, command)`` for every ``gs-marl`` line of a shell block (continuations joined,
    ``$`` prompts and comments dropped), usage summaries (``[--option]``, ``...``) aside."""
    found = []
    for page in PAGES:
        for block in shell_blocks(page.read_text()):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.strip().removeprefix("$ ")
                if not line.startswith("gs-marl "):
                    continue
                words = shlex.split(line, comments=True)
                if any(w.startswith("[") or w in ("...", "|") or w.isupper() for w in words):
                    continue  # a usage summary (SPEC, [--cases ...]), not a command
                found.append((page.relative_to(ROOT).as_posix(), shlex.join(words)))
    return found


COMMANDS = documented_commands()


def repo_copy(dest: Path) -> Path:
    """The files a reader's commands touch: the baselines, the board, the test data, the
    examples, and a pyproject naming gs-marl (the board is found from it)."""
    for name in ("baselines", "leaderboard", "examples"):
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__", ".*"))
    # a board of three entries: the commands are the docs', the board they act on is small
    results = board.read_results(dest / "leaderboard")
    kept = results[results["submission"].isin(BOARD_ENTRIES)]
    (dest / "leaderboard" / board.RESULTS).write_text(board.results_text(kept))
    shutil.copytree(ROOT / "tests" / "data", dest / "tests" / "data")
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")
    (dest / "docs" / "figures").mkdir(parents=True)
    return dest


def placeholders(root: Path) -> None:
    """What the docs' commands name that a reader makes first: their own policy file,
    submission directories, a suite, a trainer's output."""
    (root / "my_policy.py").write_text(POLICY)
    for d in ("path/to/submission_dir", "path/to/my_submission", "runs/dqn/submission"):
        shutil.copytree(ROOT / "baselines" / "pure_pursuit", root / d)
    shutil.copytree(ROOT / "tests" / "data" / "red_submission", root / "path" / "to" / "my_red")
    (root / "runs" / "selfplay" / "pool").mkdir(parents=True)
    (root / "runs" / "sweep").mkdir(parents=True)  # what the page's sweep wrote


def outputs(root: Path) -> None:
    """What a page's earlier command wrote, for parsing its later ones alone."""
    (root / "lines").mkdir()
    (root / "lines" / "case_061.json").write_text("{}")
    suites.save_csv(suites.canonical().head(5), root / "my_starts.csv")


def test_the_docs_show_gs_marl_commands():
    pages = {page for page, _ in COMMANDS}
    assert len(COMMANDS) >= 30 and {"README.md", "docs/leaderboard.md", "docs/environments.md"} <= pages


@pytest.fixture(scope="module")
def reader_tree(tmp_path_factory):
    root = repo_copy(tmp_path_factory.mktemp("reader"))
    placeholders(root)
    outputs(root)
    return root


@pytest.mark.parametrize(("page", "command"), COMMANDS, ids=[f"{p}: {c}" for p, c in COMMANDS])
def test_documented_command_parses(page, command, reader_tree, monkeypatch, capsys):
    monkeypatch.chdir(reader_tree)
    words = shlex.split(command)[1:]
    try:
        parser().parse_args(words)
    except SystemExit as exc:
        pytest.fail(
            f"{page}: `{command}` does not parse: {capsys.readouterr().err.strip()} (exit {exc.code})"
        )


#: Run exactly as the docs write them, in this order, in one copy of the repository.
WORKFLOW = [
    "gs-marl variants",
    "gs-marl evaluate baselines/pure_pursuit",
    "gs-marl evaluate baselines/pure_pursuit --variant fast-red",
    "gs-marl show baselines/brake_and_turn --case 41 --out case41.png",
    'gs-marl submit my_policy.py --name my_policy --authors "A. Person"',
    "gs-marl withdraw my_policy",
    "gs-marl board --print",
    "gs-marl exploit baselines/dqn --cases 61 --out lines",
    "gs-marl show --record lines/case_061.json --out docs/figures/exploit_dqn_case_61.png",
]


def test_the_workflow_commands_are_the_docs_own():
    shown = {c for _, c in COMMANDS}
    assert [c for c in WORKFLOW if shlex.join(shlex.split(c)) not in shown] == []


@pytest.mark.workflow
def test_documented_workflow_runs_as_written(tmp_path):
    pytest.importorskip("torch", reason="the exploit step searches against the DQN (the torch extra)")
    root = repo_copy(tmp_path)
    placeholders(root)
    board_before = (root / "leaderboard" / "results.csv").read_bytes()
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for command in WORKFLOW:
        done = subprocess.run(command, shell=True, cwd=root, env=env, capture_output=True, text=True)
        assert done.returncode == 0, f"`{command}` exited {done.returncode}:\n{done.stderr[-2000:]}"
    assert (root / "case41.png").is_file() and (root / "docs/figures/exploit_dqn_case_61.png").is_file()
    # the commands wrote to the copy's board, found from the copy, and withdraw undid submit
    assert (root / "leaderboard" / "results.csv").read_bytes() == board_before
    assert not (root / "leaderboard" / "submissions.json").exists()
