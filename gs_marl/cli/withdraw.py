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
    """Remove every row of NAME from results.csv and regenerate the README and figures
    (:func:`gs_marl.board.withdraw`: prepared without the lock, written under it), then drop
    NAME's notes."""
    from gs_marl import board

    board_dir = board_dir_of(args)
    if not (board_dir / board.RESULTS).is_file():
        print(f"gs-marl withdraw: no board at {board_dir} (no {board.RESULTS})", file=sys.stderr)
        return 2
    try:
        removed, _ = board.withdraw(board_dir, args.name, figures=not args.no_figures)
    except KeyError:
        known = sorted(board.read_results(board_dir)["submission"].unique())
        print(
            f"gs-marl withdraw: no entry named {args.name!r}{close_matches(args.name, known)} "
            f"on {board_dir} (entries: {', '.join(known) or 'none'})",
            file=sys.stderr,
        )
        return 1
    with board.lock(board_dir):  # the notes of a name with no rows are not on the README
        board.write_submission_notes(board_dir, {}, remove=[args.name])
    print(
        f"withdrew {args.name}: {len(removed)} row(s) on {removed['track'].nunique()} track(s) "
        f"removed from {board_dir / board.RESULTS}"
    )
    return 0
