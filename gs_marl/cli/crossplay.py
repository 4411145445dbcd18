"""``gs-marl crossplay``: every blue against every red, tidy rows, a win-rate heatmap, ratings."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gs_marl.cli.options import COUNT, POSITIVE_FLOAT, SEED, existing_dir, existing_spec, one_of

HELP = "every blue against every red: tidy rows, win-rate heatmap, ratings"


# --------------------------------------------------------------------------- command
def red_spec(text: str) -> str:
    """A ``type=`` for ``--reds``: a scripted red's name or a spec that exists."""
    from gs_marl.crossplay import SCRIPTED_REDS

    return text if text in SCRIPTED_REDS else existing_spec(text)


def configure(p: argparse.ArgumentParser) -> None:
    from gs_marl.config import PRESETS
    from gs_marl.crossplay import DEFAULT_BOOTSTRAP, DEFAULT_PRIOR_SD, SCRIPTED_REDS

    p.add_argument(
        "--blues",
        nargs="+",
        metavar="SPEC",
        type=existing_spec,
        help="blue specs (default: every side = 'blue' baseline)",
    )
    p.add_argument(
        "--reds",
        nargs="+",
        metavar="SPEC",
        type=red_spec,
        help=f"red specs or {', '.join(SCRIPTED_REDS)} (default: those two and every side = 'red' baseline)",
    )
    p.add_argument(
        "--baselines-dir", default="baselines", metavar="DIR", help="where the default players are found"
    )
    p.add_argument(
        "--snapshots",
        nargs="+",
        default=[],
        metavar="DIR",
        type=existing_dir,
        help="also every submission directory under DIR, by side (a self-play run's pool)",
    )
    p.add_argument("--out", default="crossplay", metavar="DIR", help="output folder (default ./crossplay)")
    p.add_argument(
        "--preset", default="reference", type=one_of(PRESETS, "preset"), help="the rules (default reference)"
    )
    p.add_argument(
        "--cases", type=COUNT, default=None, metavar="N", help="play only the first N canonical cases"
    )
    p.add_argument(
        "--bootstrap",
        type=COUNT,
        default=DEFAULT_BOOTSTRAP,
        metavar="N",
        help=f"bootstrap resamples of the cases (default {DEFAULT_BOOTSTRAP})",
    )
    p.add_argument(
        "--prior-sd",
        type=POSITIVE_FLOAT,
        default=DEFAULT_PRIOR_SD,
        metavar="S",
        help=f"the Bradley-Terry prior's sd in log-odds (default {DEFAULT_PRIOR_SD:g})",
    )
    p.add_argument("--seed", type=SEED, default=0, metavar="S", help="the bootstrap's seed (default 0)")
    p.add_argument(
        "--workers", type=COUNT, default=1, metavar="N", help="blues played at once (one child process each)"
    )
    p.add_argument("--no-sandbox", action="store_true", help="play in this process (trusted code only)")


def run(args) -> int:
    from gs_marl import suites
    from gs_marl.crossplay import (
        baseline_players,
        crossplay_rows,
        directory_players,
        heatmap,
        player_from_spec,
        ratings,
        win_rate_matrix,
    )

    default_blues, default_reds = baseline_players(args.baselines_dir)
    blues = [player_from_spec(s, "blue") for s in args.blues] if args.blues else default_blues
    reds = [player_from_spec(s, "red") for s in args.reds] if args.reds else default_reds
    for folder in args.snapshots:
        if not Path(folder).is_dir():
            print(f"gs-marl crossplay: --snapshots {folder}: not a directory", file=sys.stderr)
            return 2
        more_blues, more_reds = directory_players(folder)
        blues, reds = blues + more_blues, reds + more_reds
    for group, side in ((blues, "blue"), (reds, "red")):
        names = [p.name for p in group]
        if not group:
            print(f"gs-marl crossplay: no {side} players", file=sys.stderr)
            return 2
        if len(set(names)) != len(names):
            print(f"gs-marl crossplay: two {side} players share a name: {names}", file=sys.stderr)
            return 2
    n_cases = len(suites.canonical())
    problems = [
        f"--cases must be 1..{n_cases}, got {args.cases}"
        if args.cases is not None and not 1 <= args.cases <= n_cases
        else "",
        f"--bootstrap must be at least 1, got {args.bootstrap}" if args.bootstrap < 1 else "",
        f"--prior-sd must be positive, got {args.prior_sd:g}" if not args.prior_sd > 0 else "",
        f"--workers must be at least 1, got {args.workers}" if args.workers < 1 else "",
    ]
    for problem in filter(None, problems):
        print(f"gs-marl crossplay: {problem}", file=sys.stderr)
        return 2
    start = time.monotonic()
    from tqdm import tqdm

    with tqdm(total=len(blues), desc="crossplay", unit="blue", file=sys.stderr) as bar:
        rows, failures = crossplay_rows(
            blues,
            reds,
            args.preset,
            args.cases,
            sandbox=not args.no_sandbox,
            workers=args.workers,
            progress=lambda blue: bar.update(1),
        )
    played = time.monotonic() - start
    for message in failures:
        print(f"gs-marl crossplay: not played: {message}", file=sys.stderr)
    if rows.empty:
        print("gs-marl crossplay: nothing was played", file=sys.stderr)
        return 1
    # A blue that failed against some red leaves a hole in the matrix: keep the complete part.
    complete = rows.groupby("blue")["red"].nunique() == rows["red"].nunique()
    rated = rows[rows["blue"].isin(complete[complete].index)]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows.to_csv(out / "crossplay.csv", index=False)
    table = ratings(rated, prior_sd=args.prior_sd, n_boot=args.bootstrap, seed=args.seed)
    table.to_csv(out / "ratings.csv", index=False, float_format="%.4f")
    matrix = win_rate_matrix(rated)
    order_b = [n for n in table[table.side == "blue"].player if n in matrix.index]
    order_r = [n for n in table[table.side == "red"].player if n in matrix.columns]
    cases = rated["case"].nunique()
    heatmap(
        matrix.loc[order_b, order_r],
        out / "win_rate.png",
        f"blue's score, {cases} canonical cases, {args.preset}",
    )
    print(f"{len(blues)} blues x {len(reds)} reds on {cases} cases: {len(rows)} games in {played:.0f} s")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"wrote {out / 'crossplay.csv'}, {out / 'ratings.csv'}, {out / 'win_rate.png'}")
    return 1 if failures else 0
