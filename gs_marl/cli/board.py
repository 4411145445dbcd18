"""``gs-marl board [--print]``: regenerate leaderboard/README.md and figures from the CSV."""

from __future__ import annotations

import argparse
import sys

from gs_marl.cli.options import add_board, board_dir_of

HELP = "regenerate the leaderboard README and figures"


def configure(p: argparse.ArgumentParser) -> None:

    add_board(p)
    p.add_argument("--print", dest="print_", action="store_true", help="print the tables")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")


def run(args) -> int:
    from gs_marl import board

    board_dir = board_dir_of(args)
    with board.lock(board_dir):
        results = board.read_results(board_dir)
        path = board.generate(board_dir, results, figures=not args.no_figures)
    if args.print_:
        print(f"wrote {path}", file=sys.stderr)  # stdout holds the tables alone
        print(
            board.terminal_tables(
                board.board_table(results, board.read_optimal(board_dir)),
                results,
                board.read_variant_capture(board_dir),
            )
        )
    else:
        print(f"wrote {path}")
    return 0
