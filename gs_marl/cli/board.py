"""``gs-marl board [--print]``: regenerate leaderboard/README.md and figures from the CSV."""

from __future__ import annotations

import argparse

from gs_marl.cli.options import add_board, board_dir_of

HELP = "regenerate the leaderboard README and figures"


def configure(p: argparse.ArgumentParser) -> None:

    add_board(p)
    p.add_argument("--print", dest="print_", action="store_true", help="print the tables")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")


def run(args) -> int:
    from gs_marl import board

    board_dir = board_dir_of(args)
    # the README of the rows as they are (the rows themselves unchanged), written under the
    # lock only if no writer got in between (gs_marl.board.commit)
    results = board.commit(board_dir, lambda rows: rows, figures=not args.no_figures).results
    path = board_dir / board.README
    if args.print_:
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
