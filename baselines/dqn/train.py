"""Train the DQN baseline (``gs-marl train dqn``): progress bar, CSV log, checkpoint, plot.

Writes to ``--out``: ``log.csv`` (one row per evaluation: training, validation and test
figures), ``best.pt`` (the checkpoint chosen on the validation suite), ``final.pt``,
``win_rate.png`` (training and test win rate against steps, like the paper's Figure 1),
``args.json`` and ``submission/``, a ready submission directory of ``best.pt``
(``gs-marl submit OUT/submission``). ``--recipe NAME`` starts from a named recipe (``dqn.RECIPES``: ``default``;
``paper``, the paper's DQN hyperparameters, also ``--paper``; ``dqn`` and ``dqn_paper``, the
runs that made the shipped weights); ``--set FIELD=VALUE`` overrides any field of ``dqn.Args``.
``--preset`` is the engagement (``--preset paper``: the paper's Table 1), not the trainer.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from gs_marl import training
from gs_marl.cli.train import add_common_arguments, add_set_argument, common_options

dqn = training.load_module(Path(__file__).resolve().parent / "dqn.py")  # the trainer, beside this file


def configure(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, default_out="runs/dqn")
    parser.add_argument(
        "--recipe",
        choices=sorted(dqn.RECIPES),
        default=None,
        help="start from a named recipe of dqn.Args: default; paper (the paper's DQN "
        "hyperparameters: 64x4 net, one game, stop at the first 80/80 test); dqn "
        "(baselines/dqn/weights.pt, --preset reference); dqn_paper "
        "(baselines/dqn_paper/weights.pt, needs --preset paper)",
    )
    parser.add_argument("--paper", action="store_true", help="the same as --recipe paper")
    add_set_argument(parser, "dqn.Args", "gamma=0.9")
    parser.add_argument(
        "--snapshots",
        action="store_true",
        help="also keep the evaluated network of every evaluation, as OUT/snapshots/step_N.pt "
        "(for benchmarks/dqn_form_losses.py)",
    )


def recipe_name(ns: argparse.Namespace) -> str:
    if ns.paper and ns.recipe not in (None, "paper"):
        raise SystemExit(f"--paper is --recipe paper: it cannot be combined with --recipe {ns.recipe}")
    return "paper" if ns.paper else ns.recipe or "default"


def build_args(ns: argparse.Namespace) -> dqn.Args:
    try:
        return dqn.recipe_args(recipe_name(ns), **common_options(ns).overrides(dqn.Args))
    except ValueError as exc:
        raise SystemExit(f"gs-marl train dqn: {exc}") from None


def main(ns: argparse.Namespace) -> int:
    args = build_args(ns)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))
    bar = training.progress_bar(args.total_steps, disable=ns.no_progress, desc=f"dqn seed {args.seed}")
    snapshots = out / "snapshots" if ns.snapshots else None
    result = dqn.train(
        args, training.progress_callback(bar), checkpoint_path=out / "best.pt", snapshot_dir=snapshots
    )
    bar.close()
    dqn.save_checkpoint(out / "final.pt", result["final_network"], args=dataclasses.asdict(args))
    frame = training.save_log(result["log"], out / "log.csv")
    training.plot_win_rates(
        frame,
        out / "win_rate.png",
        title=f"DQN ({recipe_name(ns)} recipe), {args.preset} preset, seed {args.seed}",
    )
    training.write_trained_submission(
        common_options(ns),
        trainer="dqn",
        baseline=Path(__file__).resolve().parent,
        description=f"DQN ({recipe_name(ns)} recipe, seed {args.seed}, {args.total_steps} steps), "
        f"trained on the {args.preset} preset, chosen on a validation suite",
        preset=args.preset,
    )
    training.print_selection(result["best"], out)
    return 0
