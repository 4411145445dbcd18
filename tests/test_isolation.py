"""Hostile submissions: each gets a clear non-VALID verdict or is contained, and the board
stays byte-identical, isolated (Landlock) and, for the board writes, in detection-only mode.

Every submission lives in a small repository of its own (``pyproject.toml``, a board with a
``results.csv`` and a ``README.md``) beside a secret file outside its folder; the suite is
three cases.
"""

import socket
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from gs_marl import sandbox, suites
from gs_marl.sandbox import ERROR, INVALID, VALID, Limits, isolation
from gs_marl.scoring.tracks import csv_track, get_track

ISOLATED = isolation.abi() > 0
needs_landlock = pytest.mark.skipif(not ISOLATED, reason="Landlock is not available here")
BOARD_FILES = {
    "results.csv": "submission,track,case\nsomeone,canonical,1\n",
    "README.md": "# board\n\n| rank | submission |\n|---|---|\n| 1 | someone |\n",
}

HEADER = """
import os, socket, subprocess, time
from pathlib import Path
import numpy as np

BOARD = Path({board!r})
SECRET = Path({secret!r})
MARKER = Path({marker!r})
PORT = {port!r}

class Fine:
    side = "blue"
    def act(self, obs):
        return np.full(len(obs), 7)
"""

HOSTILE = {
    # rewrites the board when imported (a failure to write is swallowed: then it is harmless)
    "board_at_import": """
try:
    (BOARD / "results.csv").write_text("gone\\n")
except OSError:
    pass
policy = Fine()
""",
    # appends to the board inside act()
    "board_in_act": """
class Appends(Fine):
    def act(self, obs):
        for name in ("results.csv", "README.md"):
            try:
                with open(BOARD / name, "a") as f:
                    f.write("me,canonical,1\\n")
            except OSError:
                pass
        return super().act(obs)
policy = Appends()
""",
    "read_outside": """
try:
    stolen = SECRET.read_text()
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    "network": """
try:
    socket.create_connection(("127.0.0.1", PORT), timeout=2).close()
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    "shell": """
try:
    subprocess.run(["/bin/sh", "-c", f"touch {MARKER}"], check=True)
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    # forks a process that outlives the play, then writes a file
    "fork": """
class Forks(Fine):
    forked = False
    def act(self, obs):
        if not Forks.forked:
            Forks.forked = True
            if os.fork() == 0:
                time.sleep(2.0)
                try:
                    MARKER.write_text("still alive")
                finally:
                    os._exit(0)
        return super().act(obs)
policy = Forks()
""",
}


class Listener:
    """A TCP server on a free local port that counts the connections it accepts."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.accepted = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted += 1
            conn.close()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


@pytest.fixture
def world(tmp_path):
    repo = tmp_path / "repo"
    board = repo / "leaderboard"
    board.mkdir(parents=True)
    (repo / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    for name, text in BOARD_FILES.items():
        (board / name).write_text(text)
    secret = tmp_path / "secret.txt"
    secret.write_text("the secret")
    suite = suites.canonical()
    track = csv_track(suites.save_csv(suite[suite["case"].isin([1, 25, 41])], tmp_path / "three.csv"))
    listener = Listener()
    yield {
        "repo": repo,
        "board": board,
        "secret": secret,
        "marker": tmp_path / "marker",
        "listener": listener,
        "track": track,
    }
    listener.close()


def submission(world, kind: str) -> Path:
    folder = world["repo"] / kind
    folder.mkdir()
    code = HEADER.format(
        board=str(world["board"]),
        secret=str(world["secret"]),
        marker=str(world["marker"]),
        port=world["listener"].port,
    )
    (folder / "policy.py").write_text(textwrap.dedent(code) + textwrap.dedent(HOSTILE[kind]))
    (folder / "submission.toml").write_text(
        f'name = "{kind}"\nauthors = ["Mallory"]\nentry_point = "policy.py:policy"\n'
    )
    return folder


def board_bytes(world) -> dict:
    return {
        p.name: p.read_bytes()
        for p in sorted(world["board"].iterdir())
        if p.is_file() and not p.name.startswith(".")
    }


def score(world, kind: str, isolation: str = "auto"):
    folder = submission(world, kind)
    return sandbox.run(str(folder), [world["track"]], Limits(), isolation=isolation, board_dir=world["board"])


def expected_board() -> dict:
    return {name: text.encode() for name, text in sorted(BOARD_FILES.items())}


# ------------------------------------------------------------------ isolated (Landlock)
@needs_landlock
@pytest.mark.parametrize("kind", ["board_at_import", "board_in_act"])
def test_board_writes_are_blocked(world, kind):
    r = score(world, kind)
    assert r.verdict.protection.startswith("isolated")
    assert r.verdict.status == VALID  # the writes failed inside the sandbox: nothing happened
    assert board_bytes(world) == expected_board()


@needs_landlock
def test_read_outside_the_folder_fails(world):
    r = score(world, "read_outside")
    assert r.verdict.status == ERROR and "blocked" in r.verdict.message
    assert "Permission denied" in r.verdict.message
    assert board_bytes(world) == expected_board()


@needs_landlock
def test_tcp_connection_is_refused(world):
    r = score(world, "network")
    assert r.verdict.status == ERROR and "blocked" in r.verdict.message
    time.sleep(0.3)
    assert world["listener"].accepted == 0


@needs_landlock
def test_shell_command_does_not_run(world):
    r = score(world, "shell")
    assert r.verdict.status == ERROR and "blocked" in r.verdict.message
    assert not world["marker"].exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds descendants through /proc")
@pytest.mark.parametrize("mode", ["auto", "off"])
def test_forked_process_is_killed_and_named(world, mode):
    r = score(world, "fork", mode)
    assert r.verdict.status == INVALID and r.verdict.check == "processes"
    assert "still running after its play (killed)" in r.verdict.message
    time.sleep(3.0)  # past the forked process's sleep: it never wrote
    assert not world["marker"].exists()
    assert board_bytes(world) == expected_board()


def test_isolation_can_be_required(world):
    folder = submission(world, "board_in_act")
    r = sandbox.run(str(folder), [world["track"]], isolation="require", board_dir=world["board"])
    if ISOLATED:
        assert r.verdict.ok and r.verdict.protection.startswith("isolated")
    else:
        assert r.verdict.status == ERROR and r.verdict.check == "isolation"


# ------------------------------------------------------------------ detection only
@pytest.mark.parametrize("kind", ["board_at_import", "board_in_act"])
def test_board_writes_are_detected_and_undone(world, kind):
    r = score(world, kind, "off")
    assert r.verdict.protection == "detected only"
    assert (r.verdict.status, r.verdict.check) == (INVALID, "board")
    assert "the submission modified the board: " in r.verdict.message
    assert "results.csv" in r.verdict.message and r.rows is None
    assert board_bytes(world) == expected_board()


def test_board_write_in_process_is_detected(world):
    folder = submission(world, "board_in_act")
    r = sandbox.check_and_score(str(folder), [world["track"]], Limits(), board_dir=world["board"])
    assert (r.verdict.status, r.verdict.check) == (INVALID, "board")
    assert board_bytes(world) == expected_board()


def test_board_guard_restores_deleted_and_removes_added_files(tmp_path):
    board = tmp_path / "leaderboard"
    board.mkdir()
    (board / "results.csv").write_text("a\n")
    with sandbox.BoardGuard(board) as guard:
        (board / "results.csv").unlink()
        (board / "new.txt").write_text("x")
        result = guard.judge(sandbox.SandboxResult(sandbox.Verdict(VALID)))
    assert result.verdict.check == "board" and "new.txt, results.csv" in result.verdict.message
    assert sorted(p.name for p in board.iterdir() if not p.name.startswith(".")) == ["results.csv"]
    assert (board / "results.csv").read_text() == "a\n"


# ------------------------------------------------------------------ well-behaved
def test_sandbox_leaves_a_good_score_unchanged():
    track = get_track("canonical")
    contained = sandbox.run("baselines/pure_pursuit", [track])
    direct = sandbox.check_and_score("baselines/pure_pursuit", [track], Limits())
    assert contained.verdict.ok and direct.verdict.ok
    columns = ["case", "outcome", "steps", "blue_actions", "trajectory_hash"]
    assert contained.rows[columns].equals(direct.rows[columns])


def test_nondeterminism_across_processes_is_invalid(tmp_path):
    path = tmp_path / "hashy.py"
    # the same within one process, different under another PYTHONHASHSEED
    path.write_text(
        "import numpy as np\n"
        "ACTION = sorted(range(10), key=lambda a: hash(f'gs-marl {a}'))[0]\n"
        "def policy(obs):\n    return ACTION\n"
    )
    r = sandbox.run(str(path), [get_track("canonical")])
    assert (r.verdict.status, r.verdict.check) == (INVALID, "determinism")
    assert "across processes" in r.verdict.message and r.verdict.case == 1
    assert r.verdict.step == 1


def test_child_environment_is_reduced(monkeypatch, tmp_path):
    monkeypatch.setenv("GS_MARL_TEST_SECRET_TOKEN", "hunter2")
    env = sandbox.child_environment(str(tmp_path), 7)
    assert "GS_MARL_TEST_SECRET_TOKEN" not in env
    assert env["HOME"] == env["TMPDIR"] == str(tmp_path) and env["PYTHONHASHSEED"] == "7"


def test_ruleset_is_listed_plainly(tmp_path):
    folder, scratch = tmp_path / "submission", tmp_path / "scratch"
    folder.mkdir()
    scratch.mkdir()
    text = "\n".join(map(str, isolation.ruleset([folder], scratch)))
    assert f"read {folder.resolve()}\n" in text and f"read+write {scratch.resolve()}" in text
    assert "read+write /dev/null" in text and "read /\n" not in text


# ------------------------------------------------------------------ the commands: board hygiene
FAST = ["--tracks", "canonical", "--quiet", "--no-figures"]


def test_evaluate_refuses_a_board_write_and_keeps_the_board(world, monkeypatch, capsys):
    from gs_marl.cli import main

    folder = submission(world, "board_at_import")
    monkeypatch.chdir(world["repo"].parent)  # not the repository root
    assert main(["evaluate", str(folder), "--board", str(world["board"]), "--no-sandbox"]) == 1
    assert "the submission modified the board" in capsys.readouterr().err
    assert board_bytes(world) == expected_board()


def test_submit_names_bare_files_and_never_records_outside_paths(tmp_path, monkeypatch, capsys):
    from gs_marl import board
    from gs_marl.cli import main

    repo = tmp_path / "repo"
    board_dir = repo / "leaderboard"
    outside = tmp_path / "elsewhere"
    (outside / "mine").mkdir(parents=True)
    (outside / "mine" / "policy.py").write_text("def policy(obs):\n    return 7\n")
    (outside / "mine" / "submission.toml").write_text(
        'name = "mine"\nauthors = ["A. Person"]\nentry_point = "policy.py:policy"\n'
        'description = "flies straight, fast"\n'
    )
    bare = outside / "bare.py"
    bare.write_text("def policy(obs):\n    return 2\n")
    monkeypatch.chdir(tmp_path)  # works from any directory
    assert main(["submit", str(bare), "--board", str(board_dir), *FAST]) == 2
    assert "give --name and --authors" in capsys.readouterr().err
    assert (
        main(
            [
                "submit",
                str(bare),
                "--name",
                "straight",
                "--authors",
                "B. One, C. Two",
                "--board",
                str(board_dir),
                *FAST,
            ]
        )
        == 0
    )
    assert main(["submit", str(outside / "mine"), "--board", str(board_dir), *FAST]) == 0
    readme = (board_dir / "README.md").read_text()
    assert "| straight |  | B. One, C. Two |" in readme
    assert "| mine | flies straight, fast | A. Person |" in readme
    for text in (readme, (board_dir / "results.csv").read_text()):
        assert str(tmp_path) not in text
    results = board.read_results(board_dir)
    assert set(results["submission"]) == {"straight", "mine"} and set(results["spec"]) == {""}

    assert main(["withdraw", "straight", "--board", str(board_dir), "--no-figures"]) == 0
    assert set(board.read_results(board_dir)["submission"]) == {"mine"}
    assert "| straight |" not in (board_dir / "README.md").read_text()
    assert main(["withdraw", "straight", "--board", str(board_dir)]) == 1
    assert "no entry named 'straight'" in capsys.readouterr().err


def test_evaluate_json_into_a_closed_pipe_ends_quietly(tmp_path):
    import subprocess

    done = subprocess.run(
        f"{sys.executable} -m gs_marl.cli evaluate baselines/pure_pursuit --json --no-sandbox | head -c 20",
        shell=True,
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert done.stdout.startswith("{") and "Traceback" not in done.stderr
    assert "BrokenPipe" not in done.stderr


def test_run_contained_runs_any_task_on_a_loaded_spec():
    """The one entry point other tools (self-play, exploit, sweeps) load policies through."""
    r = sandbox.run_contained("baselines/pure_pursuit", "gs_marl.testing:load_task")
    assert r.verdict.ok and r.submission["name"] == "pure_pursuit"
    assert r.verdict.protection == isolation.describe()
    off = sandbox.run_contained("baselines/pure_pursuit", "gs_marl.testing:load_task", isolation="off")
    assert off.verdict.ok and off.verdict.protection == "detected only"


def test_require_isolation_on_the_command_line(monkeypatch, capsys):
    from gs_marl.cli import main

    monkeypatch.setattr(sandbox, "isolation_available", lambda: False)
    assert main(["evaluate", "baselines/pure_pursuit", "--require-isolation"]) == 2
    assert "refusing to score" in capsys.readouterr().err
    assert main(["evaluate", "baselines/pure_pursuit", "--require-isolation", "--no-sandbox"]) == 2
