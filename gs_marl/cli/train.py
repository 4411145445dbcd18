"""``gs-marl train NAME [OPTIONS]``: run the trainer of a baseline found by path (:mod:`gs_marl.training`)."""

from __future__ import annotations

import argparse
import sys

from gs_marl.cli.options import COUNT, NON_NEGATIVE_FLOAT, POSITIVE_FLOAT, SEED, retype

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


#: the trainers' numeric options (gs_marl.training.add_common_arguments, gs_marl.selfplay),
#: checked where they are parsed; 0 minutes of budget is no budget
TRAINER_NUMBERS = {
    "--seed": SEED,
    "--steps": COUNT,
    "--budget-seconds": POSITIVE_FLOAT,
    "--iterations": COUNT,
    "--budget-minutes": NON_NEGATIVE_FLOAT,
}


def trainer_parser(name: str, trainer) -> argparse.ArgumentParser:
    """The parser of ``gs-marl train NAME``'s options: the trainer's, its numbers checked."""
    parser = argparse.ArgumentParser(
        prog=f"gs-marl train {name}",
        description=(trainer.__doc__ or "").strip().splitlines()[0] if trainer.__doc__ else None,
    )
    trainer.configure(parser)
    present = {s for a in parser._actions for s in a.option_strings}
    retype(parser, {o: t for o, t in TRAINER_NUMBERS.items() if o in present})
    return parser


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
