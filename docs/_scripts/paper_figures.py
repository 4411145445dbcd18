"""The paper's figures, regenerated from a shipped policy: docs/figures/paper_*.png.

    python docs/_scripts/paper_figures.py                  # from the repository root
    python docs/_scripts/paper_figures.py --policy baselines/dqn_paper --preset paper --tag dqn_paper

Writes, under ``--out`` (default docs/figures):

- ``paper_trajectories.png``: the paper's trajectory figures, canonical cases 2, 11, 21, 25,
  26, 41, 46, 47, 51, 56 and 71, one panel each, and ``paper_case_NN.png``, one figure per
  case: the policy (blue) against the greedy shooter (red), played through
  ``gs_marl.rollout.play`` and drawn with ``gs_marl.scoring.figures.draw_engagement`` (a marker
  per step, heading arrows, the start circled, the winner's targeting sector at the end);
- ``paper_training_curve.png``: the paper's Figure 1, training and test win rate against
  environment steps, drawn by ``gs_marl.training.plot_win_rates`` from the training log of
  the shipped recipe (``--log``, default baselines/dqn/training_log.csv, the ``log.csv`` of
  ``gs-marl train dqn``).

Prints the outcome and steps of every case. The figures are written even when the log is
missing; the script then says so and exits with status 1.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

import gs_marl  # noqa: E402
from gs_marl import suites, training  # noqa: E402
from gs_marl.kernel import Outcome  # noqa: E402
from gs_marl.rollout import play  # noqa: E402
from gs_marl.scoring.figures import PAPER_CASES, draw_engagement  # noqa: E402

LOG_COLUMNS = ("steps", "train_win_rate", "test_win_rate")
# PNGs without the matplotlib version in their metadata: a re-run on another install
# rewrites identical pictures as identical files.
PNG_METADATA = {"Software": None}


def play_cases(policy_spec: str, preset: str, cases=PAPER_CASES):
    """The policy against the greedy shooter on the given canonical cases, recorded."""
    suite = suites.canonical().set_index("case").loc[list(cases)].reset_index()
    policy = gs_marl.load_policy(policy_spec)
    rollout = play(suites.to_states(suite), policy, gs_marl.make_config(preset), record=True)
    return suite, rollout


def outcome_table(suite: pd.DataFrame, rollout) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "case": suite["case"].astype(int),
            "outcome": [Outcome(int(o)).name.lower() for o in rollout.outcome],
            "steps": rollout.steps.astype(int),
        }
    )


def save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110, metadata=PNG_METADATA)
    plt.close(fig)
    return path


def trajectory_figures(suite, rollout, config, label: str, out: Path, tag: str) -> list[Path]:
    written = []
    cols = 4
    rows = math.ceil(len(suite) / cols)
    grid, axes = plt.subplots(rows, cols, figsize=(3.1 * cols, 3.0 * rows), squeeze=False)
    for i, case in enumerate(suite["case"].astype(int)):
        states, outcome, steps = rollout.states[:, i], int(rollout.outcome[i]), int(rollout.steps[i])
        draw_engagement(axes.flat[i], states, outcome, steps, config, title=f"case {case}")
        fig, ax = plt.subplots(figsize=(5.0, 4.8))
        draw_engagement(ax, states, outcome, steps, config, title=f"{label}: case {case}")
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        written.append(save(fig, out / f"{tag}_case_{case:02d}.png"))
    for ax in list(axes.flat)[len(suite) :]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    grid.legend(handles, labels, loc="lower center", ncol=2, frameon=False, fontsize=8)
    grid.suptitle(f"{label}: the paper's figure cases", fontsize=11)
    grid.tight_layout(rect=(0, 0.04, 1, 0.97))
    written.insert(0, save(grid, out / f"{tag}_trajectories.png"))
    return written


def training_curve(log: Path, out: Path, tag: str, title: str) -> Path:
    frame = pd.read_csv(log)
    missing = [c for c in LOG_COLUMNS if c not in frame.columns]
    if missing:
        raise SystemExit(
            f"{log}: no column {', '.join(missing)} (expected the log.csv of "
            f"`gs-marl train dqn`, with {', '.join(LOG_COLUMNS)})"
        )
    return training.plot_win_rates(frame, out / f"{tag}_training_curve.png", title=title)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="baselines/dqn", help="policy spec (default baselines/dqn)")
    parser.add_argument(
        "--preset",
        default="reference",
        help="preset to play (default reference, the one baselines/dqn was trained for)",
    )
    parser.add_argument(
        "--log",
        default="baselines/dqn/training_log.csv",
        help="training log for the curve (a `gs-marl train dqn` log.csv)",
    )
    parser.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    parser.add_argument("--tag", default="paper", help="file name prefix (default paper)")
    args = parser.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = gs_marl.make_config(args.preset)
    label = f"{args.policy.rstrip('/')}, {args.preset} preset"
    suite, rollout = play_cases(args.policy, args.preset)
    table = outcome_table(suite, rollout)
    print(table.to_string(index=False))
    for path in trajectory_figures(suite, rollout, config, label, out, args.tag):
        print(f"wrote {path}")

    log = Path(args.log)
    if not log.is_file():
        print(
            f"paper_figures: no training log at {log}: the training curve (the paper's Figure 1) "
            f"needs the log.csv of the shipped recipe's `gs-marl train dqn` run, saved there; "
            f"the trajectory figures were written, the curve was not",
            file=sys.stderr,
        )
        return 1
    print(f"wrote {training_curve(log, out, args.tag, title=f'training log {log.as_posix()}')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
