"""``gs-marl withdraw NAME``: remove a submission's rows and regenerate the board."""

from __future__ import annotations

import argparse
import sys

from gs_marl.cli.options import add_board, board_dir_of, close_matches

HELP = "remove a submission's entry from the board"


def configure(p: argparse.ArgumentParser) -> None:

    p.add_argument("name", metavar="NAME", help="the submission's board name")
    add_board(p)
    p.add_argument("--no-figures", action="store_true", help="skip regenerating the figures")


def run(args) -> int:
    """Remove every row of NAME from results.csv (atomically, under the lock), then
    regenerate the README and figures."""
    from gs_marl import board

    board_dir = board_dir_of(args)
    if not (board_dir / board.RESULTS).is_file():
        print(f"gs-marl withdraw: no board at {board_dir} (no {board.RESULTS})", file=sys.stderr)
        return 2
    with board.lock(board_dir):
        results = board.read_results(board_dir)
        mine = results["submission"] == args.name
        if not mine.any():
            known = sorted(results["submission"].unique())
            names = ", ".join(known) or "none"
            print(
                f"gs-marl withdraw: no entry named {args.name!r}{close_matches(args.name, known)} "
                f"on {board_dir} (entries: {names})",
                file=sys.stderr,
            )
            return 1
        kept = results.loc[~mine].reset_index(drop=True)
        board.atomic_write(board_dir / board.RESULTS, board.results_text(kept))
        board.write_submission_notes(board_dir, {}, remove=[args.name])
        board.generate(board_dir, kept, figures=not args.no_figures)
    tracks = results.loc[mine, "track"].nunique()
    print(
        f"withdrew {args.name}: {int(mine.sum())} row(s) on {tracks} track(s) removed from "
        f"{board_dir / board.RESULTS}"
    )
    return 0
