"""The ``gs-marl`` command line.

Each command lives in its own module, which provides ``configure(parser)`` and
``run(args) -> int``; this file only dispatches. Modules are imported when their command
runs, so ``gs-marl --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

#: command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("gs_marl.training", "train a baseline (e.g. `gs-marl train dqn --seed 0`)"),
    "evaluate": ("gs_marl.scoring.commands", "score a policy on a track or a CSV suite"),
    "submit": ("gs_marl.scoring.commands", "validate a policy, score every track, update the board"),
    "board": ("gs_marl.scoring.commands", "regenerate the leaderboard README and figures"),
    "show": ("gs_marl.scoring.commands", "draw one engagement to a PNG"),
    "withdraw": ("gs_marl.scoring.commands", "remove a submission's entry from the board"),
    "sweep": ("gs_marl.sweep.command", "run a grid of entries x seeds x variants x tracks, resumable"),
    "report": ("gs_marl.report", "a sweep's rows as tables and figures: IQM, intervals, paired tests"),
    "variants": ("gs_marl.variants", "list the registered variants (ids, what differs, purpose)"),
    "exploit": ("gs_marl.exploit.command", "search the best response to a policy, per canonical case"),
    "crossplay": ("gs_marl.crossplay", "every blue against every red: tidy rows, win-rate heatmap, ratings"),
    "selfplay": ("gs_marl.selfplay", "PSRO self-play: blue and red pools grown by DQN best responses"),
    "certify": ("gs_marl.certify.command", "safety certificate: build, check, and the game-value table"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="gs-marl", description="gs-marl: the greedy-shooter benchmark suite"
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = argv[0] if argv and argv[0] in COMMANDS else None
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if name == wanted:
            configure = getattr(importlib.import_module(module), f"configure_{name}")
            configure(p)
    args = parser.parse_args(argv)
    if args.version:
        from gs_marl.version import __version__

        print(__version__)
        return 0
    if args.command is None:
        parser.print_help()
        return 2
    module = importlib.import_module(COMMANDS[args.command][0])
    try:
        return int(getattr(module, f"run_{args.command}")(args) or 0)
    except BrokenPipeError:
        # The reader went away (`gs-marl evaluate --json | head`): stop quietly, and point
        # stdout at devnull so that the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
