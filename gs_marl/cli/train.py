"""``gs-marl train NAME [OPTIONS]``: run the trainer of a baseline found by path (:mod:`gs_marl.training`).

A trainer's command line is built here too: :func:`add_common_arguments` adds the options
every trainer takes to its parser and :func:`common_options` reads them back as the plain
:class:`gs_marl.training.CommonOptions` that the library's functions take. A trainer (outside
the package) imports them from here.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from gs_marl.cli.options import COUNT, NON_NEGATIVE_FLOAT, POSITIVE_FLOAT, SEED, retype

if TYPE_CHECKING:
    from gs_marl.training import CommonOptions

HELP = "train a baseline (e.g. `gs-marl train dqn --seed 0`)"


def configure(parser: argparse.ArgumentParser) -> None:
    from gs_marl import training

    parser.add_argument("name", help="baseline to train: the folder baselines/NAME holding train.py")
    parser.add_argument(
        "--baselines-dir",
        default=None,
        help=f"where the baselines live (default: ${training.ENV_VAR}, else ./baselines)",
    )
    parser.add_argument(
        "trainer_args",
        nargs=argparse.REMAINDER,
        help="options of the trainer (`gs-marl train NAME --help` lists them)",
    )


def run(args: argparse.Namespace) -> int:
    # The trainer's options follow NAME and argparse hands them over unparsed, so
    # --baselines-dir may be among them (`gs-marl train dqn --baselines-dir DIR ...`).
    from gs_marl import training

    rest, where = _pop_option(list(args.trainer_args), "--baselines-dir")
    where = where or args.baselines_dir
    try:
        trainer = training.load_trainer(args.name, where)
    except FileNotFoundError as exc:
        print(f"gs-marl train: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        from gs_marl.integrations import EXTRAS

        missing = (exc.name or "").split(".")[0]
        if missing not in EXTRAS:
            raise
        print(
            f'gs-marl train {args.name}: {missing} is not installed: pip install "gs-marl[{EXTRAS[missing]}]"',
            file=sys.stderr,
        )
        return 2
    parser = trainer_parser(args.name, trainer)
    try:
        ns = parser.parse_args(rest)
    except SystemExit as exc:  # --help, or an option refused where it is parsed
        return exc.code if isinstance(exc.code, int) else 2
    return int(trainer.main(ns) or 0)


#: the trainers' numeric options (add_common_arguments, gs_marl.cli.selfplay.add_arguments, and
#: any trainer's own of these names), checked where they are parsed; 0 minutes of budget is no budget
TRAINER_NUMBERS = {
    "--seed": SEED,
    "--steps": COUNT,
    "--budget-seconds": POSITIVE_FLOAT,
    "--iterations": COUNT,
    "--budget-minutes": NON_NEGATIVE_FLOAT,
}


def trainer_parser(name: str, trainer) -> argparse.ArgumentParser:
    """The parser of ``gs-marl train NAME``'s options: the trainer's
    (:func:`gs_marl.training.trainer_parser`), its numbers checked."""
    from gs_marl import training

    parser = training.trainer_parser(name, trainer)
    present = {s for a in parser._actions for s in a.option_strings}
    retype(parser, {o: t for o, t in TRAINER_NUMBERS.items() if o in present})
    return parser


# --------------------------------------------------------------------- for trainers
def add_common_arguments(parser: argparse.ArgumentParser, default_out: str = "runs/train") -> None:
    """The options every trainer takes (read back by :func:`common_options`)."""
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--preset", default="reference", help="engagement preset (reference or paper)")
    parser.add_argument(
        "--out", default=default_out, help="output folder (log.csv, checkpoint, win_rate.png)"
    )
    parser.add_argument(
        "--budget-seconds", type=float, default=None, help="stop after this many wall-clock seconds"
    )
    parser.add_argument("--steps", type=int, default=None, help="stop after this many env transitions")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--name",
        default=None,
        help="board name of the submission written to OUT/submission (default: TRAINER-PRESET-seedN)",
    )


def add_set_argument(parser: argparse.ArgumentParser, owner: str, example: str) -> None:
    """``--set FIELD=VALUE`` (repeatable) overriding a field of the dataclass ``owner`` names,
    read by :func:`gs_marl.config.parse_assignments` (a trainer's, self-play's)."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help=f"override a field of {owner} (repeatable), e.g. --set {example}",
    )


def common_options(args: argparse.Namespace) -> CommonOptions:
    """The options of :func:`add_common_arguments` (and the trainer's ``--set`` items, if it
    takes ``--set``) from a parsed command line, as the library takes them."""
    from gs_marl.training import CommonOptions

    return CommonOptions(
        seed=args.seed,
        preset=args.preset,
        out=args.out,
        budget_seconds=args.budget_seconds,
        steps=args.steps,
        no_progress=args.no_progress,
        name=args.name,
        sets=tuple(getattr(args, "set", None) or ()),
    )


def _pop_option(argv: list[str], option: str) -> tuple[list[str], str | None]:
    """``argv`` without ``option VALUE`` / ``option=VALUE``, and that VALUE (the last one)."""
    rest, value, i = [], None, 0
    while i < len(argv):
        if argv[i] == option and i + 1 < len(argv):
            value, i = argv[i + 1], i + 2
        elif argv[i].startswith(option + "="):
            value, i = argv[i].split("=", 1)[1], i + 1
        else:
            rest.append(argv[i])
            i += 1
    return rest, value
