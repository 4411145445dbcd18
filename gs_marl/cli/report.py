"""``gs-marl report SWEEP_DIR``: a sweep's rows as tables and figures."""

from __future__ import annotations

import argparse
import sys

from gs_marl.cli.options import COUNT, SEED, existing_dir

HELP = "a sweep's rows as tables and figures: IQM, intervals, paired tests"


# --------------------------------------------------------------------------- command
def configure(p: argparse.ArgumentParser) -> None:
    from gs_marl import stats

    p.add_argument("sweep_dir", type=existing_dir, help="a sweep's directory (gs-marl sweep)")
    p.add_argument("--out", help="where to write the report (default: SWEEP_DIR/report)")
    p.add_argument("--reps", type=COUNT, default=stats.DEFAULT_REPS, help="bootstrap replicates")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the bootstrap")
    p.add_argument("--no-figures", action="store_true", help="tables and the export only")


def run(args: argparse.Namespace) -> int:
    from gs_marl.report import build_report

    try:
        written = build_report(
            args.sweep_dir, args.out, reps=args.reps, seed=args.seed, figures=not args.no_figures
        )
    except ValueError as exc:
        print(f"gs-marl report: {exc}", file=sys.stderr)
        return 2
    print(written["report.md"].read_text())
    print("wrote " + ", ".join(str(p) for p in written.values()))
    return 0
