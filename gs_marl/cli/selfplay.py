"""``gs-marl selfplay``: PSRO self-play, the alias of ``gs-marl train selfplay``.

The options are defined here (:func:`add_arguments`) and shared with the trainer; the trainer
itself, ``baselines/selfplay/train.py`` (PSRO with the DQN trainer of ``baselines/dqn`` as its
oracle), is located on disk like every ``gs-marl train`` trainer: ``--baselines-dir``, else
``$GS_MARL_BASELINES``, else ``./baselines`` (an installed gs_marl has no baselines folder).
"""

from __future__ import annotations

import argparse
import sys

from gs_marl.cli.options import COUNT, NON_NEGATIVE_FLOAT, SEED, retype
from gs_marl.cli.train import add_set_argument

HELP = "PSRO self-play: blue and red pools grown by DQN best responses"

#: the trainer this command runs, baselines/TRAINER/train.py
TRAINER = "selfplay"


def configure(parser: argparse.ArgumentParser) -> None:
    from gs_marl import training

    add_arguments(parser)
    parser.add_argument(
        "--baselines-dir",
        default=None,
        help=f"where baselines/selfplay lives (default: ${training.ENV_VAR}, else ./baselines)",
    )
    # 0 minutes is no budget (psro.Args.budget_minutes)
    retype(parser, {"--seed": SEED, "--iterations": COUNT, "--budget-minutes": NON_NEGATIVE_FLOAT})


def run(args: argparse.Namespace) -> int:
    from gs_marl import training

    try:
        trainer = training.load_trainer(TRAINER, args.baselines_dir)
    except FileNotFoundError as exc:
        print(f"gs-marl selfplay: {exc}", file=sys.stderr)
        return 2
    return int(trainer.main(args) or 0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of a self-play run (``gs-marl selfplay`` and ``gs-marl train selfplay``)."""
    parser.add_argument("--seed", type=int, default=0, help="random seed (the same seed gives the same run)")
    parser.add_argument(
        "--preset",
        "--variant",
        dest="preset",
        default="reference",
        help="engagement: a preset or a registered variant (reference, symmetric, ...)",
    )
    parser.add_argument(
        "--iterations", type=int, default=None, help="PSRO iterations (one best response per side each)"
    )
    parser.add_argument(
        "--meta",
        choices=("nash", "uniform", "latest"),
        default=None,
        help="meta-strategy over each pool: nash (default), uniform (fictitious play), latest (naive self-play)",
    )
    parser.add_argument(
        "--budget-minutes",
        type=float,
        default=None,
        help="start no iteration that would end after this many minutes (at the pace so far)",
    )
    parser.add_argument("--out", default="runs/selfplay", help="output folder")
    add_set_argument(parser, "psro.Args", "oracle_steps=60000")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
