"""How fast, how well and how steadily the PPO baseline learns (a script, not a test).

For each seed: wall-clock seconds and env steps to the first evaluation scoring 80/80 on
the canonical suite, and to the first scoring 80/80 with a mean steps-to-win of at most
12; the share of evaluations after that one which still score 80/80 ("held"); the
canonical score at every evaluation (written to ``--out``/evals.csv); the final model's and
the validation-selected model's scores. Scoring the canonical suite here is measurement:
the trainer selects its checkpoint on its validation suite only.

    python benchmarks/ppo_training.py --seeds 0 1 2 --steps 6000000
    python benchmarks/ppo_training.py --seeds 0 --budget-seconds 300

``--steps`` sets ``ppo.Args.total_steps``, which is also the horizon of the learning-rate
and entropy schedules; ``--budget-seconds`` only cuts a run short. The machine's load
(``os.getloadavg``) is recorded before and after every run: on a shared machine
wall-clock figures are inflated by other work.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import pandas as pd

from gs_marl import kernel, rollout, suites, training
from gs_marl.config import make_config

ROOT = Path(__file__).resolve().parents[1]
ppo = training.load_module(ROOT / "baselines" / "ppo" / "ppo.py")  # as gs-marl train ppo loads it

TARGET_STEPS_TO_WIN = 12.0


def first(frame: pd.DataFrame, mask) -> pd.Series | None:
    hits = frame[mask]
    return None if hits.empty else hits.iloc[0]


def score(model, starts, cfg) -> dict:
    out = rollout.play(starts, ppo.ArgmaxPolicy(model), cfg)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return {
        "wins": int(win.sum()),
        "n": int(win.size),
        "mean_steps": float(out.steps[win].mean()) if win.any() else math.nan,
    }


def run_seed(seed: int, ns) -> tuple[dict, pd.DataFrame]:
    overrides = dict(seed=seed, preset=ns.preset, budget_seconds=ns.budget_seconds or 0.0)
    if ns.steps:
        overrides["total_steps"] = ns.steps
    if ns.eval_every:
        overrides["eval_every"] = ns.eval_every
    args = ppo.Args(**overrides)
    load_before = os.getloadavg()[0]
    wall = time.perf_counter()
    result = ppo.train(args)
    wall = time.perf_counter() - wall
    load_after = os.getloadavg()[0]
    log = pd.DataFrame(result["log"])
    log.insert(0, "seed", seed)
    full = log["test_wins"] == 80
    f80 = first(log, full)
    f12 = first(log, full & (log["test_mean_steps"] <= TARGET_STEPS_TO_WIN))
    held = math.nan
    if f12 is not None:
        later = log[log["steps"] >= f12["steps"]]
        held = float((later["test_wins"] == 80).mean())
    cfg = make_config(ns.preset)
    canon = suites.to_states(suites.canonical())
    fair = suites.to_states(suites.fair(1000, ns.fair_seed, config=cfg))
    final_c = score(result["final_model"], canon, cfg)
    best_c = score(result["best_model"], canon, cfg)
    best_f = score(result["best_model"], fair, cfg)
    row = {
        "seed": seed,
        "preset": ns.preset,
        "s_to_80": f80["seconds"] if f80 is not None else math.nan,
        "steps_to_80": f80["steps"] if f80 is not None else math.nan,
        "s_to_80_at12": f12["seconds"] if f12 is not None else math.nan,
        "steps_to_80_at12": f12["steps"] if f12 is not None else math.nan,
        "held_after_12": held,
        "evals": len(log),
        "total_steps": int(log["steps"].iloc[-1]),
        "wall_s": wall,
        "final_test": f"{final_c['wins']}/80 @ {final_c['mean_steps']:.2f}",
        "selected_test": f"{best_c['wins']}/80 @ {best_c['mean_steps']:.2f}",
        "selected_fair1000": best_f["wins"] / best_f["n"],
        "selected_at_step": result["best"].get("steps"),
        "load_before": load_before,
        "load_after": load_after,
    }
    return row, log


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="env transitions per seed (ppo.Args.total_steps; default: its default)",
    )
    p.add_argument("--budget-seconds", type=float, default=None, help="cut each seed short after this")
    p.add_argument("--preset", default="reference")
    p.add_argument("--eval-every", type=int, default=None, help="env transitions between evaluations")
    p.add_argument(
        "--fair-seed", type=int, default=7, help="seed of the fair(1000) suite (not the validation seed)"
    )
    p.add_argument("--out", default="runs/bench_ppo", help="folder for summary.csv and evals.csv")
    ns = p.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, logs = [], []
    for seed in ns.seeds:
        row, log = run_seed(seed, ns)
        rows.append(row)
        logs.append(log)
        print(pd.DataFrame([row]).to_string(index=False), flush=True)
        pd.DataFrame(rows).to_csv(out / "summary.csv", index=False)
        pd.concat(logs).to_csv(out / "evals.csv", index=False)
    summary = pd.DataFrame(rows)
    print()
    print(summary.to_string(index=False))
    print(
        f"\nmedian s to 80/80: {summary['s_to_80'].median():.1f}  "
        f"median s to 80/80 @<=12: {summary['s_to_80_at12'].median():.1f}  "
        f"seeds reaching 80/80: {summary['s_to_80'].notna().sum()}/{len(summary)}  "
        f"@<=12: {summary['s_to_80_at12'].notna().sum()}/{len(summary)}  "
        f"min held: {summary['held_after_12'].min():.3f}"
    )
    print("canonical score at every evaluation (test_wins @ test_mean_steps), by seed:")
    for seed, log in zip(ns.seeds, logs):
        cells = [f"{int(w)}@{m:.1f}" for w, m in zip(log["test_wins"], log["test_mean_steps"])]
        print(f"  seed {seed}: " + " ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
