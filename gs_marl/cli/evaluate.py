"""``gs-marl evaluate SPEC``: score one track (or a CSV suite), print a summary or JSON."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from gs_marl.cli.options import (
    add_board,
    add_limits,
    add_track_options,
    existing_spec,
    fmt,
    plain,
    score,
    score_request,
    track_of,
    verdict_dict,
)
from gs_marl.cli.submit import manifest_side, red_field_tracks

HELP = "score a policy on a track or a CSV suite"


def configure(p: argparse.ArgumentParser) -> None:

    p.add_argument(
        "spec",
        metavar="SPEC",
        type=existing_spec,
        help="package.module:attr, FILE.py[:attr], or a submission directory",
    )
    add_track_options(p, "track to score", "score a custom suite from a CSV file")
    p.add_argument(
        "--json",
        action="store_true",
        help="print JSON (summary and per-case outcomes and steps) instead of a table",
    )
    add_board(p)
    add_limits(p)


def run(args) -> int:
    from gs_marl.scoring import evaluate

    try:
        track = track_of(args)
        track.load_suite()
        request = score_request(args, args.spec, [track])
    except (OSError, ValueError) as exc:
        print(f"gs-marl evaluate: {exc}", file=sys.stderr)
        return 2
    if manifest_side(args.spec) == "red":
        return _evaluate_red(args, request)
    result = score(request, quiet=args.json)
    if not result.verdict.ok:
        if args.json:
            print(
                json.dumps(
                    {"spec": args.spec, "track": track.name, "verdict": verdict_dict(result.verdict)},
                    indent=2,
                )
            )
        else:
            print(f"{args.spec}: {result.verdict}", file=sys.stderr)
        return 1
    rows = result.rows
    summary = evaluate.summarize(rows).iloc[0]
    if args.json:
        payload = {
            "spec": args.spec,
            "submission": result.submission["name"],
            "track": track.name,
            "verdict": verdict_dict(result.verdict),
            "summary": {
                k: plain(summary[k])
                for k in (
                    "n",
                    "wins",
                    "losses",
                    "draws",
                    "win_rate",
                    "win_rate_low",
                    "win_rate_high",
                    "mean_steps_to_win",
                    "max_steps_to_win",
                )
            },
            "act_seconds": list(result.act_seconds.get(track.name, ())),
            "stamps": {
                k: str(rows[k].iloc[0])
                for k in ("package_version", "suite_hash", "config_hash", "submission_hash")
            },
            "red": {"red": str(rows["red"].iloc[0]), "red_hash": str(rows["red_hash"].iloc[0])},
            "protection": result.verdict.protection,
            "cases": [
                {"case": int(c), "outcome": o, "steps": int(s), "trajectory_hash": h}
                for c, o, s, h in zip(rows["case"], rows["outcome"], rows["steps"], rows["trajectory_hash"])
            ],
        }
        print(json.dumps(payload, indent=2))
        return 0
    print(f"{result.submission['name']} on {track.name}: {track.description}")
    print(f"  wins {summary['wins']}/{summary['n']}, losses {summary['losses']}, draws {summary['draws']}")
    print(
        f"  win rate {summary['win_rate']:.1%} (95% CI {summary['win_rate_low']:.1%} to "
        f"{summary['win_rate_high']:.1%})"
    )
    print(
        f"  steps to win: mean {fmt(summary['mean_steps_to_win'], 1)}, "
        f"max {fmt(summary['max_steps_to_win'], 0)}"
    )
    print(
        f"  stamps: version {rows['package_version'].iloc[0]}, suite {rows['suite_hash'].iloc[0]}, "
        f"config {rows['config_hash'].iloc[0]}, submission {rows['submission_hash'].iloc[0]}"
        + (f", red {rows['red_hash'].iloc[0]}" if rows["red_hash"].iloc[0] else "")
        + f"; sandbox {result.verdict.protection}"
    )
    acts = result.act_seconds.get(track.name, ())
    print(
        f"  {result.verdict}  ({result.seconds:.1f} s in all; the policy's act() took "
        f"{' and '.join(f'{a:.2f} s' for a in acts)} in the two plays)"
    )
    return 0


def _evaluate_red(args, request) -> int:
    """``evaluate`` of a red submission: its games against the board's blue field, as
    ``submit`` would score them, printed and not written."""
    from gs_marl.scoring.tracks import RED_FIELD

    board_dir = request.board_dir
    tracks, problem = red_field_tracks(board_dir)
    if problem:
        print(f"gs-marl evaluate: {args.spec} is a red submission: {problem}", file=sys.stderr)
        return 2
    if args.track or args.suite or args.variant or args.preset or args.set_ or args.red:
        print(
            f"note: {args.spec} is a red: it plays the canonical cases (reference preset) against "
            "the board's blue field; --track, --suite, --variant, --preset, --set and --red do not apply",
            file=sys.stderr,
        )
    result = score(dataclasses.replace(request, tracks=tuple(tracks)), quiet=args.json)
    if not result.verdict.ok:
        if args.json:
            print(
                json.dumps({"spec": args.spec, "track": RED_FIELD, "verdict": verdict_dict(result.verdict)})
            )
        else:
            print(f"{args.spec}: {result.verdict}", file=sys.stderr)
        return 1
    rows = result.rows
    per_blue = {
        str(blue): {
            "red_wins": int(g["outcome"].eq("red_win").sum()),
            "n": len(g),
            "mean_steps_of_wins": plain(g.loc[g["outcome"].eq("red_win"), "steps"].mean()),
            "blue_hash": str(g["blue_hash"].iloc[0]),
        }
        for blue, g in rows.groupby("blue", sort=True)
    }
    wins = int(rows["outcome"].eq("red_win").sum())
    if args.json:
        payload = {
            "spec": args.spec,
            "submission": result.submission["name"],
            "side": "red",
            "track": RED_FIELD,
            "verdict": verdict_dict(result.verdict),
            "red_wins": wins,
            "n": len(rows),
            "per_blue": per_blue,
            "submission_hash": str(rows["submission_hash"].iloc[0]),
        }
        print(json.dumps(payload, indent=2))
        return 0
    print(
        f"{result.submission['name']} (red) against the blue field of {board_dir}: {wins}/{len(rows)} cases won"
    )
    for blue, p in per_blue.items():
        print(f"  vs {blue}: {p['red_wins']}/{p['n']}, mean steps of wins {fmt(p['mean_steps_of_wins'], 1)}")
    print(f"  {result.verdict}  ({result.seconds:.1f} s in all)")
    return 0
