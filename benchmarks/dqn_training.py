"""How fast, how well and how steadily the DQN baseline learns (a script, not a test).

For each seed: wall-clock seconds and env steps to the first evaluation scoring 80/80 on
the canonical suite, and to the first scoring 80/80 with a mean steps-to-win of at most
12; the share of evaluations after that one which still score 80/80 ("held"); the
canonical score at every evaluation (written to ``--out``/evals.csv); the final model's and
the validation-selected model's scores. Scoring the canonical suite here is measurement:
the trainer selects its checkpoint on its validation suite only.

    python benchmarks/dqn_training.py --seeds 0 1 2 3 4 --budget-seconds 300
    python benchmarks/dqn_training.py --seeds 0 --paper --budget-seconds 600
    python benchmarks/dqn_training.py --seeds 0 --recipe dqn_paper --preset paper --steps 491520
    python benchmarks/dqn_training.py --logs runs/m10/sp2_s*     # the same figures from finished runs

``--logs DIR...`` trains nothing: it reads the ``log.csv`` and ``args.json`` of finished
``gs-marl train dqn`` runs (the step-budgeted protocol of docs/dqn.md) and prints, per run, the
first 80/80, the first 80/80 at <= 12, how many later evaluations held and the cases lost at the
others; then, per recipe (the runs' ``dqn.Args`` less the seed), how many seeds held every later
evaluation and the share of later evaluations below 80/80.

The clock starts after the optimiser is built (its first construction imports torch._dynamo,
about 4 s once per process) and after ``dqn.warm_up`` (reported as ``warm_up_s``).
The machine's load (``os.getloadavg``) is recorded before and after every run: on a
shared machine wall-clock figures are inflated by other work; the CPU seconds of the
training process (``time.process_time``) are recorded beside them. So is the machine's
speed just before each run (``update_ms``, :func:`update_ms`): the milliseconds one gradient
update of the run's own network takes, on a replay of random transitions. An update is most
of a training step's cost, so seconds measured on days when it differs scale with it.
Beside it, the vector instructions torch uses (``cpu``, ``torch.backends.cpu.
get_cpu_capability``): a seed's trajectory is bitwise repeatable on one machine, and
another machine (other vector units, another path through the BLAS) may round differently
and so train a different run from the same seed.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from gs_marl import suites, training
from gs_marl.cli.train import add_set_argument
from gs_marl.config import make_config, parse_assignments

ROOT = Path(__file__).resolve().parents[1]
dqn = training.load_module(ROOT / "baselines" / "dqn" / "dqn.py")  # as gs-marl train dqn loads it

TARGET_STEPS_TO_WIN = 12.0


def first(frame: pd.DataFrame, mask) -> pd.Series | None:
    hits = frame[mask]
    return None if hits.empty else hits.iloc[0]


def milestones(log: pd.DataFrame) -> dict:
    """From an evaluation log (``steps``, ``test_wins``, ``test_mean_steps``, ``test_lost``): the
    first evaluation at 80/80, the first at 80/80 with a mean of at most 12 steps to win, and of
    the evaluations from that one on, how many there are, how many score 80/80 and the cases
    lost at the others (each set of cases once, with its count)."""
    full = log["test_wins"] == 80
    f80 = first(log, full)
    f12 = first(log, full & (log["test_mean_steps"] <= TARGET_STEPS_TO_WIN))
    out = {"f80": f80, "f12": f12, "later": 0, "later_80": 0, "dips": ""}
    if f12 is not None:
        later = log[log["steps"] >= f12["steps"]]
        lost = later.loc[later["test_wins"] < 80, "test_lost"].astype(str)
        counts = lost.value_counts(sort=False)
        out.update(
            later=len(later),
            later_80=int((later["test_wins"] == 80).sum()),
            dips=" | ".join(c if n == 1 else f"{c} (x{n})" for c, n in counts.items()),
        )
    return out


def recipe_label(args: dict) -> str:
    """The fields of a run's ``args.json`` that differ from ``dqn.Args()``, the seed left out;
    fields the run predates (absent from its ``args.json``) are named after ``predates``."""
    base = dataclasses.asdict(dqn.Args())
    diff = [
        f"{k}={v}"
        for k, v in args.items()
        if k != "seed" and k in base and v != (list(base[k]) if isinstance(base[k], tuple) else base[k])
    ]
    missing = [k for k in base if k not in args]
    if missing:
        diff.append("predates " + ",".join(missing))
    return " ".join(diff) or "defaults"


def summarise_logs(dirs) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per run and per recipe, the held figures of finished ``gs-marl train dqn`` runs."""
    runs = []
    for d in map(Path, dirs):
        if not (d / "log.csv").is_file() or not (d / "args.json").is_file():
            raise FileNotFoundError(
                f"--logs: {d} has no log.csv and args.json (a finished gs-marl train dqn run)"
            )
        args = json.loads((d / "args.json").read_text())
        m = milestones(pd.read_csv(d / "log.csv", dtype={"test_lost": str}))
        runs.append(
            {
                "run": str(d),
                "recipe": recipe_label(args),
                "seed": args["seed"],
                "steps_to_80": m["f80"]["steps"] if m["f80"] is not None else math.nan,
                "steps_to_80_at12": m["f12"]["steps"] if m["f12"] is not None else math.nan,
                "held": f"{m['later_80']}/{m['later']}" if m["f12"] is not None else "-",
                "held_all": m["f12"] is not None and m["later_80"] == m["later"],
                "later": m["later"],
                "below_80": m["later"] - m["later_80"],
                "cases_lost_after_12": m["dips"] or "-",
            }
        )
    runs = pd.DataFrame(runs)
    recipes = (
        runs.groupby("recipe", sort=False)
        .agg(
            seeds=("seed", "size"),
            seeds_held=("held_all", "sum"),
            median_steps_to_80=("steps_to_80", "median"),
            median_steps_to_80_at12=("steps_to_80_at12", "median"),
            later=("later", "sum"),
            below_80=("below_80", "sum"),
        )
        .reset_index()
    )
    recipes["share_below_80"] = recipes["below_80"] / recipes["later"]
    return runs, recipes


def update_ms(args, updates: int = 300, warm: int = 30) -> float:
    """Milliseconds per gradient update of ``args``'s network and loss (batch, double DQN or not,
    Adam, the target's and the evaluated weights' updates) on a uniform replay of random
    transitions, with ``args.torch_threads`` threads: the machine's speed now, for this recipe.
    Its draws come from its own generators: the global RNGs are left as they were."""
    with torch.random.fork_rng():
        torch.manual_seed(0)
        torch.set_num_threads(args.torch_threads)
        q = dqn.QNetwork(args.features, args.hidden)
        target, shown = copy.deepcopy(q), copy.deepcopy(q)
        optimizer = dqn.make_optimizer(q, args)
        online, target_params, shown_params = (list(m.parameters()) for m in (q, target, shown))
        rng = np.random.default_rng(0)
        n = 20_000
        buffer = dqn.ReplayBuffer(n)
        obs = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
        buffer.add(
            obs,
            rng.integers(0, 10, n),
            rng.normal(0.0, 0.1, n).astype(np.float32),
            rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32),
            np.full(n, args.gamma**args.n_step, np.float32),
        )
        for i in range(warm + updates):
            if i == warm:
                start = time.perf_counter()
            loss = dqn.td_loss(q, target, buffer.sample(args.batch_size, rng), args.double_q)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            if (i + 1) % args.target_sync_every == 0:
                dqn.soft_update(target_params, online, args.tau)
            if args.eval_ema > 0:
                dqn.soft_update(shown_params, online, args.eval_ema)
        return 1000.0 * (time.perf_counter() - start) / updates


def run_seed(seed: int, ns) -> tuple[dict, pd.DataFrame]:
    overrides = dict(
        seed=seed, preset=ns.preset, budget_seconds=ns.budget_seconds, total_steps=ns.steps or 10**9
    )
    if ns.eval_every:
        overrides["eval_every"] = ns.eval_every
    try:
        overrides.update(parse_assignments(ns.set, dqn.Args))
    except ValueError as exc:  # a --set item
        raise SystemExit(str(exc)) from None
    recipe = "paper" if ns.paper else ns.recipe
    args = dqn.recipe_args(recipe, **overrides, **({"stop_at_test": False} if recipe == "paper" else {}))
    speed = update_ms(args)
    load_before = os.getloadavg()[0]
    wall = time.perf_counter()
    result = dqn.train(args)
    wall = time.perf_counter() - wall
    load_after = os.getloadavg()[0]
    log = pd.DataFrame(result["log"])
    log.insert(0, "seed", seed)
    m = milestones(log)
    f80, f12, dips = m["f80"], m["f12"], m["dips"]
    held = m["later_80"] / m["later"] if f12 is not None else math.nan
    cfg = make_config(ns.preset)
    canon = suites.to_states(suites.canonical())
    fair = suites.to_states(suites.fair(1000, ns.fair_seed, config=cfg))
    final_c = dqn.evaluate(result["final_network"], canon, cfg)
    best_c = dqn.evaluate(result["best_network"], canon, cfg)
    best_f = dqn.evaluate(result["best_network"], fair, cfg)
    row = {
        "seed": seed,
        "overrides": " ".join(ns.set) or "-",
        "recipe": "paper" if ns.paper else ns.recipe,
        "preset": ns.preset,
        "s_to_80": f80["seconds"] if f80 is not None else math.nan,
        "steps_to_80": f80["steps"] if f80 is not None else math.nan,
        "cpu_s_to_80": f80["cpu_seconds"] if f80 is not None else math.nan,
        "s_to_80_at12": f12["seconds"] if f12 is not None else math.nan,
        "cpu_s_to_80_at12": f12["cpu_seconds"] if f12 is not None else math.nan,
        "steps_to_80_at12": f12["steps"] if f12 is not None else math.nan,
        "held_after_12": held,
        "cases_lost_after_12": dips or "-",
        "evals": len(log),
        "total_steps": int(log["steps"].iloc[-1]),
        "wall_s": wall,
        "warm_up_s": result.get("warm_up_seconds", math.nan),
        "final_test": f"{final_c['wins']}/80 @ {final_c['mean_steps']:.2f}",
        "selected_test": f"{best_c['wins']}/80 @ {best_c['mean_steps']:.2f}",
        "selected_fair1000": best_f["win_rate"],
        "selected_at_step": result["best"].get("steps"),
        "load_before": load_before,
        "load_after": load_after,
        "update_ms": speed,
        "cpu": torch.backends.cpu.get_cpu_capability(),
    }
    return row, log


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--budget-seconds", type=float, default=300.0, help="fixed training budget per seed")
    p.add_argument("--steps", type=int, default=None, help="or a budget in env transitions")
    p.add_argument("--preset", default="reference")
    p.add_argument(
        "--recipe",
        choices=sorted(dqn.RECIPES),
        default="default",
        help="the named recipe of dqn.Args to start from (dqn.RECIPES)",
    )
    p.add_argument("--paper", action="store_true", help="the paper's DQN (--recipe paper), run to the budget")
    p.add_argument("--eval-every", type=int, default=None, help="env transitions between evaluations")
    p.add_argument(
        "--fair-seed", type=int, default=7, help="seed of the fair(1000) suite (not the validation seed)"
    )
    add_set_argument(p, "dqn.Args", "hard_starts=0.2")
    p.add_argument("--out", default="runs/bench_dqn", help="folder for summary.csv and evals.csv")
    p.add_argument(
        "--logs", nargs="+", metavar="DIR", help="train nothing: summarise finished gs-marl train dqn runs"
    )
    ns = p.parse_args(argv)
    if ns.logs:
        try:
            runs, recipes = summarise_logs(ns.logs)
        except FileNotFoundError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(runs.drop(columns=["held_all", "later", "below_80"]).to_string(index=False))
        print()
        print(recipes.to_string(index=False, float_format=lambda x: f"{x:,.3f}" if x < 1 else f"{x:,.0f}"))
        return 0
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, logs = [], []
    for seed in ns.seeds:
        row, log = run_seed(seed, ns)
        rows.append(row)
        logs.append(log)
        print(pd.DataFrame([row]).to_string(index=False), flush=True)
        summary = pd.DataFrame(rows)
        summary.to_csv(out / "summary.csv", index=False)
        pd.concat(logs).to_csv(out / "evals.csv", index=False)
    summary = pd.DataFrame(rows)
    print()
    print(summary.to_string(index=False))
    print(
        f"\nmedian s to 80/80: {summary['s_to_80'].median():.1f} (CPU s {summary['cpu_s_to_80'].median():.1f})  "
        f"median s to 80/80 @<=12: {summary['s_to_80_at12'].median():.1f} (CPU s {summary['cpu_s_to_80_at12'].median():.1f})  "
        f"seeds reaching 80/80: {summary['s_to_80'].notna().sum()}/{len(summary)}  "
        f"@<=12: {summary['s_to_80_at12'].notna().sum()}/{len(summary)}  "
        f"min held: {summary['held_after_12'].min():.3f}  "
        f"ms per update before each run: {summary['update_ms'].min():.2f}-{summary['update_ms'].max():.2f}"
    )
    print("canonical score at every evaluation (test_wins @ test_mean_steps), by seed:")
    for seed, log in zip(ns.seeds, logs):
        cells = [f"{int(w)}@{m:.1f}" for w, m in zip(log["test_wins"], log["test_mean_steps"])]
        print(f"  seed {seed}: " + " ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
