"""Train the family DQN (``gs-marl train dqn_family``): the DQN of ``baselines/dqn`` trained with
each game's variant drawn from the family (``dqn_family.py``, beside this file).

Writes to ``--out`` what ``gs-marl train dqn`` writes: ``log.csv`` (one row per evaluation, with
each variant's validation win rate as ``val_<variant>``), ``best.pt`` (the checkpoint with the
best mean validation win rate over the variants), ``final.pt``, ``win_rate.png``,
``args.json`` and ``submission/``, a ready submission directory of ``best.pt``
(``gs-marl submit OUT/submission``). ``--set FIELD=VALUE`` overrides any field of ``dqn_family.FamilyArgs`` (e.g.
``--set variants=reference,fast-red``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from gs_marl import training
from gs_marl.cli.train import add_common_arguments, add_set_argument, common_options

dqn_family = training.load_module(Path(__file__).resolve().parent / "dqn_family.py")  # the trainer


def configure(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, default_out="runs/dqn_family")
    add_set_argument(parser, "dqn_family.FamilyArgs", "variants=reference,noisy")


def build_args(ns: argparse.Namespace) -> dqn_family.FamilyArgs:
    if ns.preset != "reference":
        raise SystemExit(
            "gs-marl train dqn_family: each game plays its variant's rules; --preset has no "
            f"meaning here (got {ns.preset!r}); choose the variants with --set variants=..."
        )
    try:
        args = dqn_family.FamilyArgs(**common_options(ns).overrides(dqn_family.FamilyArgs))
        dqn_family.variant_names(args)
    except ValueError as exc:
        raise SystemExit(f"gs-marl train dqn_family: {exc}") from None
    return args


def main(ns: argparse.Namespace) -> int:
    args = build_args(ns)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))
    bar = training.progress_bar(args.total_steps, disable=ns.no_progress, desc=f"dqn_family seed {args.seed}")
    result = dqn_family.train(args, training.progress_callback(bar), checkpoint_path=out / "best.pt")
    bar.close()
    dqn_family.save_checkpoint(out / "final.pt", result["final_network"], args=dataclasses.asdict(args))
    frame = training.save_log(result["log"], out / "log.csv")
    training.plot_win_rates(
        frame,
        out / "win_rate.png",
        title=f"DQN trained on the family ({args.variants}), seed {args.seed}",
    )
    training.write_trained_submission(
        common_options(ns),
        trainer="dqn_family",
        baseline=Path(__file__).resolve().parent,
        description=f"DQN trained with each game's variant drawn from {args.variants} "
        f"(seed {args.seed}, {args.total_steps} steps), chosen on the variants' validation suites",
        preset="reference",
        variant="reference",
        # the network's one source, baselines/dqn/model.py (this folder ships a copy of it)
        code=(Path(dqn_family.dqn.model.__file__),),
    )
    training.print_selection(result["best"], out)
    return 0
