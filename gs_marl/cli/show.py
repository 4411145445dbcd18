"""``gs-marl show SPEC --case N --out FILE.png``: draw one engagement (or ``--record FILE``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gs_marl.cli.options import (
    COUNT,
    add_board,
    add_limits,
    add_track_options,
    existing_file,
    existing_spec,
    score,
    score_request,
    track_of,
)

HELP = "draw one engagement to a PNG"


def configure(p: argparse.ArgumentParser) -> None:

    p.add_argument(
        "spec", metavar="SPEC", nargs="?", type=existing_spec, help="the policy (not with --record)"
    )
    p.add_argument("--case", type=COUNT, default=None, metavar="N", help="case number (required with SPEC)")
    p.add_argument(
        "--record",
        type=existing_file,
        default=None,
        metavar="FILE",
        help="draw a line saved by `gs-marl exploit --out`",
    )
    add_track_options(p, "track of the case", "a custom suite from a CSV file")
    p.add_argument("--out", required=True, metavar="FILE.png")
    add_board(p)
    add_limits(p)


def run(args) -> int:
    """Score the track in the sandbox, then re-play the case from its recorded actions."""
    from gs_marl.scoring import evaluate, figures

    if args.record is not None or args.spec is None or args.case is None:
        return show_record(args)
    try:
        track = track_of(args)
        suite = track.load_suite()
        request = score_request(args, args.spec, [track])
    except (OSError, ValueError) as exc:
        print(f"gs-marl show: {exc}", file=sys.stderr)
        return 2
    if args.case not in set(suite["case"]):
        print(
            f"gs-marl show: track {track.name} has no case {args.case} "
            f"(cases {suite['case'].min()}..{suite['case'].max()})",
            file=sys.stderr,
        )
        return 2
    result = score(request)
    if not result.verdict.ok:
        print(f"{args.spec}: {result.verdict}", file=sys.stderr)
        return 1
    row = result.rows[result.rows["case"] == args.case].iloc[0]
    rollout = evaluate.replay_row(row, track, suite)
    title = f"{result.submission['name']}, {track.name} case {args.case}"
    out = figures.single_engagement(
        rollout.states[:, 0],
        int(rollout.outcome[0]),
        int(rollout.steps[0]),
        track.config(),
        title,
        Path(args.out),
        red=track.red,
    )
    print(f"wrote {out}: {row['outcome']} in {row['steps']} steps")
    return 0


def show_record(args) -> int:
    """``gs-marl show --record FILE --out x.png``: a saved exploit line, re-played and drawn."""
    from gs_marl.exploit.replay import draw_record

    if args.record is None or args.spec is not None:
        print("gs-marl show: give SPEC and --case N, or --record FILE alone", file=sys.stderr)
        return 2
    try:
        out, text = draw_record(Path(args.record), Path(args.out))
    except (OSError, ValueError) as exc:
        print(f"gs-marl show: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}: {text}")
    return 0
