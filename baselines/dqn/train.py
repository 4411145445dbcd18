"""Train the DQN baseline (``gs-marl train dqn``): progress bar, CSV log, checkpoint, plot.

Writes to ``--out``: ``log.csv`` (one row per evaluation: training, validation and test
figures), ``best.pt`` (the checkpoint chosen on the validation suite), ``final.pt``,
``win_rate.png`` (training and test win rate against steps, like the paper's Figure 1) and
``args.json``. ``--paper`` sets the paper's DQN (``dqn.paper_args``); ``--set FIELD=VALUE``
overrides any field of ``dqn.Args``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dqn  # noqa: E402  (a file beside this one, not a package)

from gs_marl import training  # noqa: E402


def configure(parser: argparse.ArgumentParser) -> None:
    training.add_common_arguments(parser, default_out="runs/dqn")
    parser.add_argument("--paper", action="store_true",
                        help="the paper's DQN and protocol (64x4 net, one game, stop at the first 80/80 test)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a field of dqn.Args (repeatable), e.g. --set gamma=0.9")
    parser.add_argument("--snapshots", action="store_true",
                        help="also keep the evaluated network of every evaluation, as OUT/snapshots/step_N.pt "
                             "(for benchmarks/dqn_form_losses.py)")


def build_args(ns: argparse.Namespace) -> dqn.Args:
    overrides = training.common_overrides(dqn.Args, ns)
    return dqn.paper_args(**overrides) if ns.paper else dqn.Args(**overrides)


def main(ns: argparse.Namespace) -> int:
    args = build_args(ns)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))
    total = args.total_steps
    bar = training.progress_bar(total, disable=ns.no_progress, desc=f"dqn seed {args.seed}")
    on_progress = training.progress_callback(bar)
    snapshots = out / "snapshots" if ns.snapshots else None
    result = dqn.train(args, on_progress, checkpoint_path=out / "best.pt", snapshot_dir=snapshots)
    bar.close()
    dqn.save_checkpoint(out / "final.pt", result["final_network"], args=dataclasses.asdict(args))
    frame = training.save_log(result["log"], out / "log.csv")
    mode = "paper DQN" if ns.paper else "DQN"
    training.plot_win_rates(frame, out / "win_rate.png", title=f"{mode}, {args.preset} preset, seed {args.seed}")
    training.print_selection(result["best"], out)
    return 0
