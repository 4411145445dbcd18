"""Per-variant win rates of blue policies on each variant's fair suite (not part of the submission).

    python baselines/dqn_family/scores.py baselines/dqn baselines/dqn_family
    python baselines/dqn_family/scores.py baselines/planner --n 50 --variants fast-red,agile-red

Each policy plays ``suites.fair(n, seed, config=variant)`` under every variant's rules (the
greedy shooter as red; a noisy variant's noise from ``rollout.play``'s default seed) and the
canonical suite under ``reference``. Prints a Markdown table: the win rate per variant, the
mean over the variants other than ``reference`` and the canonical wins and mean steps to win.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gs_marl import import_file, kernel, load_policy, rollout, suites
from gs_marl.variants import get_variant, list_variants


def policy_of(spec: str):
    """A submission (``gs_marl.load_policy``), or the greedy policy of a DQN checkpoint ``*.pt``
    (a run's ``best.pt``)."""
    if spec.endswith(".pt"):
        model = import_file(Path(__file__).resolve().parent / "model.py")
        return model.GreedyPolicy(model.load_q_network(spec))
    return load_policy(spec)


def win_rate(policy, starts, config) -> tuple[float, float]:
    out = rollout.play(starts, policy, config)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return float(win.mean()), float(out.steps[win].mean()) if win.any() else float("nan")


def family_scores(policy, names: list[str], n: int = 200, seed: int = 2019) -> dict:
    """``{variant: win rate}`` on each variant's ``fair(n, seed)``, the mean over those other
    than reference (``held_out_mean``), and the canonical ``(wins, mean steps to win)``."""
    out = {}
    for name in names:
        cfg = get_variant(name).config()
        out[name] = win_rate(policy, suites.fair(n, seed, config=cfg), cfg)[0]
    others = [out[name] for name in names if name != "reference"]
    reference = get_variant("reference").config()
    rate, steps = win_rate(policy, suites.canonical(), reference)
    return {
        "per_variant": out,
        "held_out_mean": float(np.mean(others)) if others else float("nan"),
        "canonical": (int(round(rate * 80)), steps),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument(
        "policies", nargs="+", help="submission specs (gs_marl.load_policy) or DQN checkpoints (*.pt)"
    )
    parser.add_argument("--n", type=int, default=200, help="starts per variant")
    parser.add_argument("--seed", type=int, default=2019, help="seed of the fair suites")
    parser.add_argument("--variants", default="all", help="comma-separated variant names, or all")
    ns = parser.parse_args(argv)
    names = [v.name for v in list_variants()] if ns.variants == "all" else ns.variants.split(",")
    columns = {}
    for spec in ns.policies:
        start = time.perf_counter()
        columns[spec] = family_scores(policy_of(spec), names, ns.n, ns.seed)
        print(f"# {spec}: {time.perf_counter() - start:.1f} s", flush=True)
    print(f"| variant (fair({ns.n}, {ns.seed})) | " + " | ".join(f"`{s}`" for s in columns) + " |")
    print("|---|" + "---|" * len(columns))
    for name in names:
        print(f"| `{name}` | " + " | ".join(f"{c['per_variant'][name]:.1%}" for c in columns.values()) + " |")
    print(
        "| mean, variants other than reference | "
        + " | ".join(f"**{c['held_out_mean']:.1%}**" for c in columns.values())
        + " |"
    )
    print(
        "| canonical (wins/80, mean steps to win) | "
        + " | ".join(f"{c['canonical'][0]}/80, {c['canonical'][1]:.2f}" for c in columns.values())
        + " |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
