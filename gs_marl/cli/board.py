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
    from gs_marl.board.verify import mixed_entries

    board_dir = board_dir_of(args)
    mixed = mixed_entries(board.read_results(board_dir))
    if mixed:
        name, hashes = next(iter(mixed.items()))
        print(
            f"gs-marl board: {board_dir / board.RESULTS}: entry {name} has rows of "
            f"{len(hashes)} content hashes ({', '.join(hashes)}): one entry is one policy; "
            f"re-submit it with --replace (or gs-marl withdraw {name})",
            file=sys.stderr,
        )
        return 1
    # the README of the rows as they are (the rows themselves unchanged), written under the
    # lock only if no writer got in between (gs_marl.board.commit)
    results = board.commit(board_dir, lambda rows: rows, figures=not args.no_figures).results
    path = board_dir / board.README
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
