"""Time building the game-value table from scratch: every part, then the checker.

    python benchmarks/certify.py                 # the shipped settings, into a temporary folder
    python benchmarks/certify.py --skip-losses   # reuse leaderboard/unavoidable_losses.csv
    python benchmarks/certify.py --quick         # a 48 x 48 certificate (about a quarter)

Parts, each timed on its own: the loss proofs (``gs-marl certify losses``, the AND-OR
search with its default settings), the safety certificate
(``gs-marl certify build``), the robust blue's guide (``baselines/robust/nominal.py``), the
table (``gs-marl certify table``: the independent checker on all 80 starts) and a second
run of the checker alone on the table's safe rows (``gs-marl certify check-table``).
Nothing shipped is overwritten: every file goes to ``--out`` (a temporary folder by
default). The load average is printed beside the times.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(label: str, argv: list[str], rows: list) -> None:
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{label} failed ({' '.join(argv)}):\n{done.stdout[-3000:]}{done.stderr[-3000:]}")
    last = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
    rows.append((label, seconds, load, last))
    print(f"{label}: {seconds:.0f} s (load {load:.1f}) {last}", flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--out", type=Path, default=None, help="folder for every file made (default: a temporary one)"
    )
    p.add_argument("--skip-losses", action="store_true", help="reuse leaderboard/unavoidable_losses.csv")
    p.add_argument("--quick", action="store_true", help="a 48 x 48 certificate with 4 mm leaves")
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="gs-marl-certify-"))
    out.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    cli = [py, "-m", "gs_marl.cli"]
    rows: list = []
    losses = ROOT / "leaderboard" / "unavoidable_losses.csv"
    if not args.skip_losses:
        losses = out / "unavoidable_losses.csv"
        run(
            "loss proofs",
            [
                *cli,
                "certify",
                "losses",
                "--out",
                str(losses),
                "--proofs",
                str(out / "loss_proofs.npz"),
            ],
            rows,
        )
    grid = ["--n-theta", "48", "--n-phi", "48", "--leaf", "0.004", "--depth", "13"] if args.quick else []
    cert = out / "certificate_reference.npz"
    run("certificate", [*cli, "certify", "build", "--out", str(cert), *grid], rows)
    run("guide", [py, "baselines/robust/nominal.py", str(cert), str(out / "guide_reference.npz")], rows)
    table = out / "game_values.csv"
    run(
        "table (checker on 80 starts)",
        [*cli, "certify", "table", "--certificate", str(cert), "--losses", str(losses), "--out", str(table)],
        rows,
    )
    run("checker on the safe rows", [*cli, "certify", "check-table", "--table", str(table)], rows)
    print()
    print("| part | seconds | load before |")
    print("|---|---:|---:|")
    for label, seconds, load, _ in rows:
        print(f"| {label} | {seconds:.0f} | {load:.1f} |")
    built = sum(s for label, s, _, _ in rows if label != "checker on the safe rows")
    print(f"| from scratch (all but the second check) | {built:.0f} | |")
    print(f"\nfiles in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
