"""Scores of the scripted guidance laws (gs_marl.policies.pursuit) as a markdown table.

    python benchmarks/scripted_laws.py

Every law is built for the preset it plays (its turns snapped to that preset's turn step)
and scored with ``gs_marl.rollout.play``: blue wins out of the 80 canonical cases and the
mean steps-to-win of those wins, against the greedy shooter and against the lead-pursuit
red, for both presets, and the win rate on ``suites.fair(1000, seed=7)`` (reference preset,
greedy shooter).
"""

from __future__ import annotations

import math

import numpy as np

from gs_marl import kernel, rollout, suites
from gs_marl.config import make_config
from gs_marl.policies import (
    BrakeAndTurn,
    LagPursuit,
    LeadPursuit,
    LeadPursuitRed,
    ProportionalNavigation,
    PurePursuit,
    RandomPolicy,
)

LAWS = {
    "pure pursuit, fast": lambda cfg: PurePursuit("fast", config=cfg),
    "pure pursuit, slow": lambda cfg: PurePursuit("slow", config=cfg),
    "lead pursuit, fast": lambda cfg: LeadPursuit("fast", config=cfg),
    "lead pursuit, slow": lambda cfg: LeadPursuit("slow", config=cfg),
    "lag pursuit, fast": lambda cfg: LagPursuit("fast", config=cfg),
    "lag pursuit, slow": lambda cfg: LagPursuit("slow", config=cfg),
    "proportional navigation, fast": lambda cfg: ProportionalNavigation(speed="fast", config=cfg),
    "proportional navigation, slow": lambda cfg: ProportionalNavigation(speed="slow", config=cfg),
    "brake and turn": lambda cfg: BrakeAndTurn(config=cfg),
    "random (seed 0)": lambda cfg: RandomPolicy("blue", seed=0, config=cfg),
}


def score(policy, starts, cfg, red=None) -> str:
    out = rollout.play(starts, policy, cfg, red=red)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    steps = float(out.steps[win].mean()) if win.any() else math.nan
    return f"{int(win.sum())} @ {steps:.2f}" if win.any() else "0"


def main() -> int:
    canon = suites.to_states(suites.canonical())
    ref = make_config("reference")
    fair = suites.to_states(suites.fair(1000, 7, config=ref))
    print(
        "| law | reference, GS | reference, lead red | paper, GS | paper, lead red | fair(1000, 7) win rate |"
    )
    print("|---|---|---|---|---|---|")
    for name, build in LAWS.items():
        cells = []
        for preset in ("reference", "paper"):
            cfg = make_config(preset)
            cells.append(score(build(cfg), canon, cfg))
            cells.append(score(build(cfg), canon, cfg, red=LeadPursuitRed(config=cfg)))
        out = rollout.play(fair, build(ref), ref)
        rate = float(np.mean(out.outcome == kernel.Outcome.BLUE_WIN))
        print(f"| {name} | " + " | ".join(cells) + f" | {rate:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
