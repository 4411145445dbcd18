"""Train the PPO baseline (``gs-marl train ppo``): progress bar, CSV log, checkpoint, plot.

Writes to ``--out``: ``log.csv`` (one row per evaluation: training, validation and test
figures), ``best.pt`` (the checkpoint chosen on the validation suite), ``final.pt``,
``win_rate.png`` (training and test win rate against steps, like the paper's Figure 1),
``args.json`` and ``submission/``, a ready submission directory of ``best.pt``
(``gs-marl submit OUT/submission``). ``--set FIELD=VALUE`` overrides any field of ``ppo.Args``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from gs_marl import training
from gs_marl.cli.train import add_common_arguments, add_set_argument, common_options

ppo = training.load_module(Path(__file__).resolve().parent / "ppo.py")  # the trainer, beside this file


def configure(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, default_out="runs/ppo")
    add_set_argument(parser, "ppo.Args", "gamma=0.95")


def build_args(ns: argparse.Namespace) -> ppo.Args:
    try:
        overrides = common_options(ns).overrides(ppo.Args)
    except ValueError as exc:  # a --set item
        raise SystemExit(f"gs-marl train ppo: {exc}") from None
    return ppo.Args(**overrides)


def main(ns: argparse.Namespace) -> int:
    args = build_args(ns)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))
    bar = training.progress_bar(args.total_steps, disable=ns.no_progress, desc=f"ppo seed {args.seed}")
    on_progress = training.progress_callback(bar)
    result = ppo.train(args, on_progress, checkpoint_path=out / "best.pt")
    bar.close()
    ppo.save_checkpoint(out / "final.pt", result["final_model"], args=dataclasses.asdict(args))
    frame = training.save_log(result["log"], out / "log.csv")
    training.plot_win_rates(frame, out / "win_rate.png", title=f"PPO, {args.preset} preset, seed {args.seed}")
    training.write_trained_submission(
        common_options(ns),
        trainer="ppo",
        baseline=Path(__file__).resolve().parent,
        description=f"PPO (seed {args.seed}, {args.total_steps} steps), trained on the {args.preset} "
        "preset, argmax actions, chosen on a validation suite",
        preset=args.preset,
    )
    training.print_selection(result["best"], out)
    return 0
