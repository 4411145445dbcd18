"""Where a DQN checkpoint loses near the canonical suite (a script, not a test).

The canonical suite has 80 points: red at the origin heading 0 or pi, blue at (d, 0) heading
k*pi/4, d in 0.5..0.9. This plays the same 16 families at every millimetre of d over the
test's range (0.45..0.95 m by default) and prints, per checkpoint, how many of those starts
it loses and where: family (red heading, blue heading) and the span of d. A policy loses the
test cases that its losing spans happen to cover, so a dip of the canonical score is a losing
span that drifted across one of the test's five distances; this counts the spans themselves.

    python benchmarks/dqn_form_losses.py baselines/dqn/weights.pt runs/a/final.pt runs/b/best.pt
    python benchmarks/dqn_form_losses.py runs/m9/*/final.pt --out runs/form.csv

The distances of the test itself are left in; starts where either side can already fire are
left out (none of them is in the test's range).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from gs_marl import import_file, kernel, rollout, suites
from gs_marl.config import make_config

ROOT = Path(__file__).resolve().parents[1]
#: the DQN's network at inference (what a checkpoint needs), not its trainer
model = import_file(ROOT / "baselines" / "dqn" / "model.py")


def form_starts(d_min: float, d_max: float, step: float, config) -> tuple[pd.DataFrame, np.ndarray]:
    """The canonical suite's 16 families at every ``step`` of d in [d_min, d_max], less the
    starts where either side can already fire: their families and d, and their world states."""
    ds = np.round(np.arange(d_min, d_max + step / 2, step), 6)
    suite = suites.canonical(distances=ds)
    states = suites.to_states(suite)
    blue_fires, red_fires = kernel.can_fire(states, config)
    keep = ~(blue_fires | red_fires)
    frame = pd.DataFrame(
        {
            "red_heading_pi": np.rint(suite.red_heading / math.pi).astype(int),
            "blue_heading_k": np.rint(suite.blue_heading / (math.pi / 4)).astype(int),
            "d": suite.blue_x,
        }
    )
    return frame[keep].reset_index(drop=True), states[keep]


def losing_spans(frame: pd.DataFrame, lost: np.ndarray) -> str:
    """'rh/k: d0-d1 (n)' per family with losses, rh = red heading / pi, k = blue heading / (pi/4)."""
    out = []
    for (rh, k), group in frame[lost].groupby(["red_heading_pi", "blue_heading_k"]):
        out.append(f"{rh}/{k}: {group.d.min():.3f}-{group.d.max():.3f} ({len(group)})")
    return "; ".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "checkpoints", nargs="+", help="dqn checkpoints (.pt, as model.save_checkpoint writes)"
    )
    parser.add_argument("--preset", default="reference")
    parser.add_argument("--d-min", type=float, default=0.45)
    parser.add_argument("--d-max", type=float, default=0.95)
    parser.add_argument("--step", type=float, default=0.001, help="spacing of d (m)")
    parser.add_argument("--out", type=Path, help="also write the table here (CSV)")
    args = parser.parse_args(argv)
    if not (0 < args.step and args.d_min <= args.d_max):
        parser.error(
            f"need step > 0 and d-min <= d-max, got step={args.step}, d-min={args.d_min}, d-max={args.d_max}"
        )
    config = make_config(args.preset)
    frame, states = form_starts(args.d_min, args.d_max, args.step, config)
    rows = []
    for path in args.checkpoints:
        policy = model.GreedyPolicy(model.load_q_network(path))
        out = rollout.play(states, policy, config)
        win = out.outcome == kernel.Outcome.BLUE_WIN
        rows.append(
            {
                "checkpoint": path,
                "starts": len(states),
                "lost": int((~win).sum()),
                "mean_steps": float(out.steps[win].mean()),
                "losing_spans": losing_spans(frame, ~win),
            }
        )
    table = pd.DataFrame(rows)
    with pd.option_context("display.max_colwidth", None, "display.width", 250):
        print(table.to_string(index=False))
    if args.out:
        table.to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
