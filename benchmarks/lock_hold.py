"""How long each board command holds the board's lock, measured on a temporary copy of a board.

Every command runs as a user runs it (a fresh ``gs-marl`` process) with ``GS_MARL_LOCK_LOG``
set, so each release of a lock appends its hold time to a log (``gs_marl.io``); the table
gives, per command, its wall time, how often it took the board's lock, the longest hold of
the board's lock and the longest hold of the figures' lock (which no submit or evaluate
waits on). The goal: no command holds the board's lock for more than 2 s.

    python benchmarks/lock_hold.py                 # a small board: three baselines, canonical only
    python benchmarks/lock_hold.py --board real    # a copy of leaderboard/ (53,000 rows)

The real leaderboard/ is never written: the board is copied to a temporary folder first.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 2.0
SEED_SPECS = ("baselines/pure_pursuit", "baselines/lead_pursuit", "baselines/random")
PROBE = "lock_probe"


def gs_marl(args: list[str], log: Path, label: str, timeout: float = 1800) -> dict:
    """Run ``gs-marl ARGS`` with the lock log at ``log``; its row of the table."""
    env = {**os.environ, "GS_MARL_LOCK_LOG": str(log)}
    start = time.monotonic()
    mark = log.stat().st_size if log.exists() else 0
    done = subprocess.run(
        [sys.executable, "-m", "gs_marl.cli", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    wall = time.monotonic() - start
    holds = []
    if log.exists():
        with open(log, "rb") as f:
            f.seek(mark)
            holds = [json.loads(line) for line in f.read().decode().splitlines() if line.strip()]
    board = [h["held_s"] for h in holds if h.get("lock") == ".results.lock"]
    figures = [h["held_s"] for h in holds if h.get("lock") == ".figures.lock"]
    queue = [h["held_s"] for h in holds if h.get("lock") == ".commit.lock"]
    if done.returncode not in (0, 1):
        raise SystemExit(f"{label} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return {
        "command": label,
        "exit": done.returncode,
        "wall_s": wall,
        "holds": len(board),
        "longest_s": max(board, default=0.0),
        "figures_s": max(figures, default=0.0),
        "queue_s": max(queue, default=0.0),
    }


def probe_submission(folder: Path) -> Path:
    """A copy of pure pursuit under a new name: a new entry for the board."""
    target = folder / PROBE
    shutil.copytree(ROOT / "baselines" / "pure_pursuit", target, ignore=shutil.ignore_patterns("__pycache__"))
    manifest = target / "submission.toml"
    text = manifest.read_text()
    name_line = next(line for line in text.splitlines() if line.startswith("name"))
    manifest.write_text(text.replace(name_line, f'name = "{PROBE}"'))
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--board", choices=("small", "real"), default="small")
    parser.add_argument(
        "--exploit-depth", type=int, default=30, help="the best-response search's depth (default 30)"
    )
    args = parser.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="gs-marl-lock-"))
    board_dir = work / "leaderboard"
    log = work / "locks.jsonl"
    fast = ["--tracks", "canonical", "--quiet"]
    try:
        if args.board == "real":
            shutil.copytree(ROOT / "leaderboard", board_dir)
        else:
            gs_marl(["submit", *SEED_SPECS, "--board", str(board_dir), *fast, "--no-figures"], log, "seed")
        log.unlink(missing_ok=True)
        probe = str(probe_submission(work))
        board = ["--board", str(board_dir)]
        rows = [
            gs_marl(["submit", probe, *board, *fast], log, "submit (new entry, canonical)"),
            gs_marl(["submit", "baselines/pure_pursuit", *board, *fast], log, "submit (re-submit)"),
            gs_marl(["evaluate", probe, *board, "--track", "canonical"], log, "evaluate (isolated)"),
            gs_marl(
                ["evaluate", probe, *board, "--track", "canonical", "--no-sandbox"],
                log,
                "evaluate --no-sandbox (detection only)",
            ),
            gs_marl(
                ["exploit", probe, "--board", str(board_dir), "--max-depth", str(args.exploit_depth)],
                log,
                f"exploit --board (depth {args.exploit_depth})",
            ),
            gs_marl(["board", *board, "--no-figures"], log, "board --no-figures"),
            gs_marl(["board", *board], log, "board (figures)"),
            gs_marl(["withdraw", PROBE, *board], log, "withdraw"),
        ]
    finally:
        shutil.rmtree(work, ignore_errors=True)

    print(
        f"board: {args.board} ({'a copy of leaderboard/' if args.board == 'real' else ', '.join(SEED_SPECS)})"
    )
    print(
        "| command | exit | wall s | board-lock holds | longest board-lock hold s | "
        "longest writers'-queue hold s | longest figures-lock hold s |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['command']} | {r['exit']} | {r['wall_s']:.1f} | {r['holds']} | "
            f"{r['longest_s']:.3f} | {r['queue_s']:.3f} | {r['figures_s']:.3f} |"
        )
    # --no-sandbox is the debugging fallback: detection only, the lock held for the run
    worst = max((r for r in rows if "--no-sandbox" not in r["command"]), key=lambda r: r["longest_s"])
    verdict = "under" if worst["longest_s"] < GOAL_S else "OVER"
    print(
        f"longest board-lock hold (--no-sandbox aside): {worst['longest_s']:.3f} s ({worst['command']}), "
        f"{verdict} the {GOAL_S:g} s goal"
    )
    return 0 if worst["longest_s"] < GOAL_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
