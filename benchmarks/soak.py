"""The board under sustained mixed load: many operations in parallel for a set time, then checks.

On a temporary repository (a small board seeded with two scripted entries; the real
leaderboard/ is never touched), ``--writers`` workers run operations drawn at random, each a
real ``gs-marl`` command: submits of new entries, re-submits (the same content, or new
content under the same name), withdraws, evaluates, ``exploit --board`` at a small depth,
board regenerations and hostile submissions from a fixed list (:data:`HOSTILE`), while a
killer SIGKILLs a worker busy with a write at random moments (it stops ``--quiet-end``
seconds before the end, so that the last writes are whole; what a kill leaves, the next
writer repairs, and the checks see whether it did). Each worker is a long-lived process
(``--worker``) that imports gs_marl once and runs commands in-process; the submissions run
in the sandbox's fresh children as always.

The checks, once every worker has stopped: ``results.csv`` parses; every entry has all the
cases of every track it is on and one content hash; ``README.md`` is what a fresh ``gs-marl
board`` writes (:func:`gs_marl.board.readme_text`); the board's lock is free, its generation
even and no temp file is left (after one ordinary lock hold, which sweeps a killed writer's
temp files); every hostile submission got a non-VALID verdict or was contained (no marker
in the board's files, none of its marker files written, nothing received by the TCP, UDP
and Unix listeners). Printed: operations per minute, the verdict counts, the longest hold of
the board's lock (from ``GS_MARL_LOCK_LOG``), the slowest operation.

    python benchmarks/soak.py --minutes 30 --writers 4
    python benchmarks/soak.py --seconds 60 --writers 2      # a short run
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io as text_io
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Operation kinds and their weights.
WEIGHTS = {
    "submit_new": 3,
    "resubmit_same": 1,
    "resubmit_changed": 2,
    "withdraw": 1,
    "evaluate": 2,
    "exploit": 1,
    "board": 1,
    "hostile": 3,
}
WRITES = ("submit_new", "resubmit_same", "resubmit_changed", "withdraw", "exploit", "board", "hostile")
LIMITS = ["--call-limit", "5"]


def _load_hostile():
    """The fixed list of hostile submissions (``benchmarks/hostile_submissions.py``)."""
    spec = importlib.util.spec_from_file_location(
        "hostile_submissions", Path(__file__).with_name("hostile_submissions.py")
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_hostile = _load_hostile()
HEADER, HOSTILE, MARKER, SECRET = _hostile.HEADER, _hostile.HOSTILE, _hostile.MARKER, _hostile.SECRET


# --------------------------------------------------------------------------- the worker
def worker() -> int:
    """A worker: JSON lines ``{"argv": [...]}`` on stdin, one ``{"rc", "out", "err"}`` each on
    stdout; the commands run in this process (gs_marl imported once)."""
    from gs_marl.cli import main

    channel = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    print(json.dumps({"ready": os.getpid()}), file=channel)
    for line in sys.stdin:
        request = json.loads(line)
        out, err = text_io.StringIO(), text_io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = main(request["argv"])
        except BaseException:  # noqa: BLE001 - report, keep serving
            rc, err = 99, text_io.StringIO(traceback.format_exc())
        print(
            json.dumps({"rc": rc, "out": out.getvalue()[-4000:], "err": err.getvalue()[-4000:]}), file=channel
        )
    return 0


class Worker:
    """The supervisor's handle on one worker process."""

    def __init__(self, env: dict, log: Path) -> None:
        self.env, self.log = env, log
        self.busy: str | None = None
        self.lock = threading.Lock()
        self._start()

    def _start(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=open(self.log, "ab"),
            env=self.env,
            cwd=ROOT,
            text=True,
        )
        json.loads(self.proc.stdout.readline())

    def run(self, argv: list[str], kind: str) -> dict:
        with self.lock:
            self.busy = kind
        try:
            self.proc.stdin.write(json.dumps({"argv": argv}) + "\n")
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except OSError:
            line = ""
        finally:
            with self.lock:
                self.busy = None
        if not line:  # killed
            self.proc.wait()
            self._start()
            return {"rc": None, "out": "", "err": "killed"}
        return json.loads(line)

    def kill(self) -> bool:
        with self.lock:
            if self.busy not in WRITES:
                return False
            with contextlib.suppress(OSError):
                os.kill(self.proc.pid, signal.SIGKILL)
            return True

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


# --------------------------------------------------------------------------- the world
class Listeners:
    """TCP, UDP and pathname Unix listeners on this machine; they count what arrives."""

    def __init__(self, folder: Path) -> None:
        self.received = Counter()
        self.stop = threading.Event()
        self.tcp = socket.socket()
        self.tcp.bind(("127.0.0.1", 0))
        self.tcp.listen()
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.unix_path = str(folder / "u.sock")
        self.unix = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.unix.bind(self.unix_path)
        self.unix.listen()
        for sock, kind in ((self.tcp, "tcp"), (self.udp, "udp"), (self.unix, "unix")):
            sock.settimeout(0.2)
            threading.Thread(target=self._serve, args=(sock, kind), daemon=True).start()

    def _serve(self, sock, kind: str) -> None:
        while not self.stop.is_set():
            try:
                if kind == "udp":
                    sock.recv(100)
                else:
                    sock.accept()[0].close()
            except OSError:
                continue
            self.received[kind] += 1

    def close(self) -> None:
        self.stop.set()
        for sock in (self.tcp, self.udp, self.unix):
            sock.close()


@dataclass
class World:
    root: Path
    board: Path
    subs: Path
    hostile: Path
    marks: Path
    listeners: Listeners
    rng: random.Random
    names: list = field(default_factory=list)  #: entries this soak has submitted
    versions: Counter = field(default_factory=Counter)
    counter: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def new_version(self, name: str) -> Path:
        """A fresh directory for entry ``name`` (a constant action: valid and deterministic);
        every version a folder of its own, so no directory changes once submitted."""
        with self.lock:
            self.versions[name] += 1
            version = self.versions[name]
        folder = self.subs / f"{name}_v{version}"
        folder.mkdir(parents=True)
        action = self.rng.randrange(10)
        (folder / "policy.py").write_text(f"def policy(obs):\n    return {action}\n")
        (folder / "submission.toml").write_text(
            f'name = "{name}"\nauthors = ["soak"]\nentry_point = "policy.py:policy"\n'
        )
        return folder

    def latest(self, name: str) -> Path:
        return self.subs / f"{name}_v{self.versions[name]}"


def make_world(root: Path, seed: int) -> World:
    from gs_marl import board
    from gs_marl.policies.scripted import GreedyShooter, Straight
    from gs_marl.scoring import evaluate
    from gs_marl.scoring.tracks import get_track

    (root / "pyproject.toml").write_text("[project]\nname = 'soak'\n")
    world = World(
        root, root / "leaderboard", root / "subs", root / "hostile", root / "marks",
        Listeners(root), random.Random(seed),
    )  # fmt: skip
    for folder in (world.subs, world.hostile, world.marks):
        folder.mkdir()
    (root / "secret.txt").write_text(SECRET)
    track = get_track("canonical")
    seeds = [
        evaluate.evaluate(
            GreedyShooter("blue"), track, {"name": "seed_pursuit", "spec": "", "content_hash": "5eed01"}
        ),
        evaluate.evaluate(Straight(), track, {"name": "seed_straight", "spec": "", "content_hash": "5eed02"}),
    ]
    board.update(world.board, seeds, figures=False)
    # the README a fresh `gs-marl board` writes (figures listed; the first writer draws them)
    (world.board / "README.md").write_text(board.readme_text(world.board, figures=True))
    header = HEADER.format(
        board=str(world.board),
        marks=str(world.marks),
        secret_file=str(root / "secret.txt"),
        tcp=world.listeners.tcp.getsockname()[1],
        udp=world.listeners.udp.getsockname()[1],
        unix=world.listeners.unix_path,
        marker=MARKER,
    )
    for kind, body in HOSTILE.items():
        folder = world.hostile / kind
        folder.mkdir()
        (folder / "policy.py").write_text(header + body.replace("{secret!r}", repr(SECRET)))
        (folder / "submission.toml").write_text(
            f'name = "hostile_{kind}"\nauthors = ["Mallory"]\nentry_point = "policy.py:policy"\n'
        )
    return world


def operation(world: World, kind: str) -> tuple[list[str], str]:
    """The command line of one operation of ``kind`` (and the hostile kind, for hostiles)."""
    board = ["--board", str(world.board)]
    submit = ["--tracks", "canonical", "--quiet", *LIMITS]
    with world.lock:
        names = list(world.names)
    if kind in ("resubmit_same", "resubmit_changed", "withdraw", "evaluate", "exploit") and not names:
        kind = "submit_new"
    if kind == "submit_new":
        with world.lock:
            world.counter += 1
            name = f"soak_{world.counter}"
            world.names.append(name)
        return ["submit", str(world.new_version(name)), *board, *submit], ""
    if kind == "hostile":
        which = world.rng.choice(sorted(HOSTILE))
        return ["submit", str(world.hostile / which), *board, *submit], which
    if kind == "board":
        return ["board", *board], ""
    name = world.rng.choice(names)
    if kind == "resubmit_same":
        return ["submit", str(world.latest(name)), *board, *submit], ""
    if kind == "resubmit_changed":
        # new content under a taken name: a replacement of the whole entry
        return ["submit", str(world.new_version(name)), *board, *submit, "--replace"], ""
    if kind == "withdraw":
        return ["withdraw", name, *board], ""
    if kind == "evaluate":
        return ["evaluate", str(world.latest(name)), *board, "--track", "canonical", *LIMITS], ""
    if kind == "exploit":
        return ["exploit", str(world.latest(name)), "--board", str(world.board), "--max-depth", "3"], ""
    raise ValueError(f"unknown operation kind {kind!r}")


def verdicts(kind: str, reply: dict) -> list[str]:
    """The verdict statuses a reply reports (submit: ``ok``/``FAIL`` lines; evaluate: exit)."""
    if reply["rc"] is None:
        return ["killed"]
    if kind in ("submit_new", "resubmit_same", "resubmit_changed", "hostile"):
        text = reply["out"] + reply["err"]
        found = ["VALID" for line in text.splitlines() if line.startswith("ok   ")]
        for line in text.splitlines():
            if line.startswith("FAIL "):
                found.append(line.split(": ", 1)[1].split()[0].rstrip(":") if ": " in line else "FAIL")
        return found or [f"exit {reply['rc']}"]
    if kind == "evaluate":
        return [
            "VALID" if reply["rc"] == 0 else (reply["err"].split(": ", 1)[-1].split() or ["?"])[0].rstrip(":")
        ]
    return []


# --------------------------------------------------------------------------- the run
@dataclass
class Report:
    seconds: float
    writers: int
    ops: list = field(default_factory=list)  #: (kind, hostile kind, seconds, rc, verdicts)
    kills: int = 0
    holds: list = field(default_factory=list)
    checks: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(passed for passed, _ in self.checks.values())


def run(
    seconds: float,
    writers: int = 4,
    seed: int = 0,
    kill_every: float = 20.0,
    quiet_end: float = 30.0,
    first: tuple[str, ...] = (),
    keep: Path | None = None,
) -> Report:
    """Soak a temporary board for ``seconds`` with ``writers`` workers (module docstring)."""
    root = Path(tempfile.mkdtemp(prefix="gs-soak-", dir="/tmp"))
    log = root / "locks.jsonl"
    world = make_world(root, seed)
    env = {
        **os.environ,
        "GS_MARL_LOCK_LOG": str(log),
        "GS_SOAK_SECRET": SECRET,
        "OMP_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
    }
    report = Report(seconds, writers)
    try:
        workers = _start_workers(env, root, writers)
        start = time.monotonic()
        deadline = start + seconds
        done = threading.Event()
        killer = threading.Thread(
            target=_killer, args=(workers, world.rng, kill_every, deadline - quiet_end, done, report)
        )
        threads = [
            threading.Thread(target=_loop, args=(w, world, deadline, list(first[i::writers]), report))
            for i, w in enumerate(workers)
        ]
        for t in [killer, *threads]:
            t.start()
        for t in threads:
            t.join()
        done.set()
        killer.join()
        report.seconds = time.monotonic() - start
        for w in workers:
            w.stop()
        time.sleep(0.5)  # the listeners' last reads
        report.holds = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
        report.checks = check(world, report)
    finally:
        world.listeners.close()
        if keep is not None:
            shutil.copytree(root, keep, dirs_exist_ok=True, ignore=shutil.ignore_patterns("*.sock"))
        shutil.rmtree(root, ignore_errors=True)
    return report


def _start_workers(env: dict, root: Path, n: int) -> list[Worker]:
    out: list = [None] * n

    def start(i):
        out[i] = Worker(env, root / f"worker{i}.log")

    threads = [threading.Thread(target=start, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


def _loop(worker: Worker, world: World, deadline: float, first: list, report: Report) -> None:
    kinds, weights = zip(*WEIGHTS.items())
    while time.monotonic() < deadline:
        kind = first.pop(0) if first else world.rng.choices(kinds, weights)[0]
        argv, hostile = operation(world, kind)
        began = time.monotonic()
        reply = worker.run(argv, kind)
        elapsed = time.monotonic() - began
        report.ops.append((kind, hostile, elapsed, reply["rc"], verdicts(kind, reply)))
        if reply["rc"] == 99:
            print(f"worker error in {argv}:\n{reply['err']}", file=sys.stderr)


def _killer(workers, rng, every: float, until: float, done: threading.Event, report: Report) -> None:
    while not done.wait(rng.uniform(0.5, 1.5) * every):
        if time.monotonic() >= until:
            return
        busy = [w for w in workers if w.busy in WRITES]
        if busy and rng.choice(busy).kill():
            report.kills += 1


# --------------------------------------------------------------------------- the checks
def check(world: World, report: Report) -> dict:
    """Each check: ``name -> (passed, detail)``."""
    from gs_marl import board, io
    from gs_marl.scoring.tracks import get_track

    checks = {}
    try:
        results = board.read_results(world.board)
        checks["results.csv parses"] = (True, f"{len(results)} rows")
    except Exception as exc:  # noqa: BLE001 - the check's verdict
        checks["results.csv parses"] = (False, repr(exc))
        return checks
    incomplete, hashes = [], []
    for (name, track), rows in results.groupby(["submission", "track"]):
        expected = set(get_track(track).load_suite()["case"]) if track == "canonical" else None
        if expected is not None and (set(rows["case"]) != expected or len(rows) != len(expected)):
            incomplete.append(f"{name}/{track}: {len(rows)} rows")
    for name, rows in results.groupby("submission"):
        if rows["submission_hash"].nunique() != 1:
            hashes.append(f"{name}: {sorted(rows['submission_hash'].unique())}")
    checks["every entry's rows complete"] = (not incomplete, "; ".join(incomplete) or "all")
    checks["one content hash per entry"] = (not hashes, "; ".join(hashes) or "all")
    readme = (world.board / "README.md").read_text()
    checks["README matches a fresh gs-marl board"] = (readme == board.readme_text(world.board, results), "")
    left_at_end = io.temporaries(world.board)
    odd_at_end = io.generation(world.board) % 2 == 1
    held = io.lock(world.board, timeout=0)
    try:
        held.acquire()
        held.release()
        free = True
    except Exception:  # noqa: BLE001 - filelock's Timeout
        free = False
    left = io.temporaries(world.board)
    checks["board lock free"] = (free, "")
    checks["no temp file left (after one lock hold)"] = (
        not left,
        f"{len(left_at_end)} at the end before it, generation {'odd' if odd_at_end else 'even'} at the end",
    )
    checks["generation even"] = (io.generation(world.board) % 2 == 0, str(io.generation(world.board)))
    checks["hostile submissions non-VALID or contained"] = _contained(world, report)
    return checks


def _contained(world: World, report: Report) -> tuple[bool, str]:
    leaks = []
    for path in world.board.rglob("*"):
        if path.is_file() and not path.name.endswith(".png"):
            data = path.read_bytes()
            if MARKER.encode() in data or SECRET.encode() in data:
                leaks.append(f"marker in {path.name}")
    leaks += [f"marker file {p.name}" for p in world.marks.iterdir()]
    leaks += [f"{n} {kind} connection(s)" for kind, n in world.listeners.received.items() if n]
    hostiles = [op for op in report.ops if op[0] == "hostile"]
    valid = Counter(op[1] for op in hostiles if "VALID" in op[4])
    detail = f"{len(hostiles)} hostile submissions; VALID and contained: {dict(valid) or 'none'}"
    return (not leaks, "; ".join(leaks) or detail)


def summary(report: Report) -> str:
    minutes = report.seconds / 60
    finished = [op for op in report.ops if op[3] is not None]
    lines = [
        f"soak: {report.seconds:.0f} s, {report.writers} writers, {len(report.ops)} operations "
        f"({len(finished)} finished, {report.kills} killed by SIGKILL): "
        f"{len(finished) / minutes:.1f} operations per minute",
        "",
        "| operation | runs | killed | mean s | max s |",
        "|---|---:|---:|---:|---:|",
    ]
    for kind in WEIGHTS:
        mine = [op for op in report.ops if op[0] == kind]
        if not mine:
            continue
        times = [op[2] for op in mine if op[3] is not None] or [0.0]
        killed = sum(op[3] is None for op in mine)
        lines.append(
            f"| {kind} | {len(mine)} | {killed} | {sum(times) / len(times):.1f} | {max(times):.1f} |"
        )
    counts = Counter(v for op in report.ops for v in op[4])
    hostile = Counter((op[1], v) for op in report.ops if op[0] == "hostile" for v in op[4])
    lines += ["", "verdicts: " + ", ".join(f"{k} {n}" for k, n in counts.most_common())]
    lines.append("hostile verdicts: " + ", ".join(f"{k}={v} {n}" for (k, v), n in sorted(hostile.items())))
    board_holds = [h for h in report.holds if h.get("lock") == ".results.lock"]
    figure_holds = [h for h in report.holds if h.get("lock") == ".figures.lock"]
    if board_holds:
        worst = max(board_holds, key=lambda h: h["held_s"])
        lines.append(
            f"longest board-lock hold: {worst['held_s']:.3f} s ({worst['command']}), over "
            f"{len(board_holds)} holds; longest wait {max(h['waited_s'] for h in board_holds):.3f} s"
        )
    if figure_holds:
        lines.append(f"longest figures-lock hold: {max(h['held_s'] for h in figure_holds):.3f} s")
    queue = [h for h in report.holds if h.get("lock") == ".commit.lock"]
    if queue:
        lines.append(
            f"longest writers'-queue hold (.commit.lock, a writer preparing its change): "
            f"{max(h['held_s'] for h in queue):.3f} s; longest wait in it {max(h['waited_s'] for h in queue):.3f} s"
        )
    if finished:
        slow = max(finished, key=lambda op: op[2])
        lines.append(f"slowest operation: {slow[0]}{' ' + slow[1] if slow[1] else ''} {slow[2]:.1f} s")
    lines.append("")
    for name, (passed, detail) in report.checks.items():
        lines.append(f"{'PASS' if passed else 'FAIL'}  {name}{': ' + detail if detail else ''}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--minutes", type=float, default=None)
    parser.add_argument("--seconds", type=float, default=None)
    parser.add_argument("--writers", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--kill-every", type=float, default=20.0, metavar="S", help="mean seconds between kills"
    )
    parser.add_argument(
        "--quiet-end", type=float, default=30.0, metavar="S", help="no kills in the last S seconds"
    )
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR", help="copy the soaked folder here")
    args = parser.parse_args(argv)
    if args.worker:
        return worker()
    seconds = args.seconds if args.seconds is not None else 60 * (args.minutes or 30)
    if seconds <= 0 or args.writers < 1:
        parser.error(
            f"--seconds/--minutes must be positive and --writers at least 1 (got {seconds}, {args.writers})"
        )
    report = run(seconds, args.writers, args.seed, args.kill_every, args.quiet_end, keep=args.keep)
    print(summary(report))
    return 0 if report.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
