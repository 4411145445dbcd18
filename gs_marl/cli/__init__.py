"""The ``gs-marl`` command line: one module per command, the only place with argparse.

Each command module (``gs_marl.cli.evaluate``, ...) holds ``HELP``, ``configure(parser)``
and ``run(args) -> int``: it turns the options into calls of the library, prints for people
and returns the exit status. A command module imports what its ``run`` needs when it runs,
so ``gs-marl --help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from types import ModuleType

from gs_marl.cli import (
    board,
    certify,
    crossplay,
    evaluate,
    exploit,
    report,
    selfplay,
    show,
    submit,
    sweep,
    train,
    variants,
    withdraw,
)
from gs_marl.version import __version__

#: command -> its module, in the order ``gs-marl --help`` lists them
COMMANDS: dict[str, ModuleType] = {
    "train": train,
    "evaluate": evaluate,
    "submit": submit,
    "board": board,
    "show": show,
    "withdraw": withdraw,
    "sweep": sweep,
    "report": report,
    "variants": variants,
    "exploit": exploit,
    "crossplay": crossplay,
    "selfplay": selfplay,
    "certify": certify,
}


def parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line, with the options of ``command`` (a name of :data:`COMMANDS`; every
    command's options where None). ``main`` configures only the command it runs, so that
    ``gs-marl --help`` imports no library."""
    top = argparse.ArgumentParser(prog="gs-marl", description="gs-marl: the greedy-shooter benchmark suite")
    top.add_argument("--version", action="store_true", help="print the version and exit")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        if command in (None, name):
            module.configure(p)
    return top


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    top = parser(argv[0] if argv and argv[0] in COMMANDS else "")
    try:
        args = top.parse_args(argv)
    except SystemExit as exc:  # --help, or an option refused where it is parsed (status 2)
        return exc.code if isinstance(exc.code, int) else 2
    if args.version:
        print(__version__)
        return 0
    if args.command is None:
        top.print_help()
        return 2
    from gs_marl.io import set_lock_label

    set_lock_label(f"gs-marl {args.command}")
    try:
        return int(COMMANDS[args.command].run(args) or 0)
    except BrokenPipeError:
        # The reader went away (`gs-marl evaluate --json | head`): stop quietly, and point
        # stdout at devnull so that the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
