"""``gs-marl selfplay``: PSRO self-play, the alias of ``gs-marl train selfplay``."""

from __future__ import annotations

import argparse
import sys

from gs_marl.cli.options import COUNT, NON_NEGATIVE_FLOAT, SEED, retype

HELP = "PSRO self-play: blue and red pools grown by DQN best responses"


def configure(parser: argparse.ArgumentParser) -> None:
    from gs_marl import selfplay, training

    selfplay.add_arguments(parser)
    parser.add_argument(
        "--baselines-dir",
        default=None,
        help=f"where baselines/selfplay lives (default: ${training.ENV_VAR}, else ./baselines)",
    )
    # 0 minutes is no budget (psro.Args.budget_minutes)
    retype(parser, {"--seed": SEED, "--iterations": COUNT, "--budget-minutes": NON_NEGATIVE_FLOAT})


def run(args: argparse.Namespace) -> int:
    from gs_marl import selfplay, training

    try:
        trainer = training.load_trainer(selfplay.TRAINER, args.baselines_dir)
    except FileNotFoundError as exc:
        print(f"gs-marl selfplay: {exc}", file=sys.stderr)
        return 2
    return int(trainer.main(args) or 0)
