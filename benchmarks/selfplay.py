"""When does PSRO self-play meet its goals? One ``gs-marl selfplay`` run per seed, timed.

For each seed it runs ``gs-marl selfplay --budget-minutes M`` (the run's own settings, plus
``--set`` overrides) into ``OUT/seed_S`` and reads its ``log.csv``. Per seed it reports the
wall-clock seconds (at the end of the iteration, including its exploitability search) at which
each goal was first met:

- ``blue``: the iteration's new blue wins 80/80 canonical cases against the greedy shooter
  and loses fewer canonical cases to the run's best-response search (the capped setting of
  the log, ``exploit_max_states`` states per start per step) than every blue of
  ``--board-blues`` (the shipped DQN and PPO) loses to the same search, run here once;
- ``red``: the iteration's new red beats the shipped DQN on at least 40 canonical cases;
- ``nash_conv``: the NashConv estimate has fallen below its first iteration's value;

and whether the estimate fell at every iteration. A seed whose ``OUT/seed_S/done`` exists is
not rerun (the benchmark resumes). Seconds depend on the machine's load: note it beside them.

    python benchmarks/selfplay.py --seeds 0 1 2 --budget-minutes 30 --out runs/bench_selfplay
    python benchmarks/selfplay.py --quick      # one seed, two short iterations (a smoke run)
    python benchmarks/selfplay.py --reference-search baselines/selfplay_blue baselines/ppo

``--reference-search SPEC ...`` runs only the best-response red search at its reference setting
(``gs_marl.exploit.SearchSettings()``: 60,000 states per start per step) on each blue spec,
in this process, the policy asked in chunks of 65,536 rows (a whole frontier in one batch can
overrun the sandbox's memory limit under ``gs-marl exploit``), and prints its canonical losses.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
QUICK = [
    "oracle_steps=8192",
    "first_oracle_steps=8192",
    "eval_every=4096",
    "validation_size=50",
    "payoff_size=40",
    "exploit_max_states=200",
]


def first_seconds(frame: pd.DataFrame, met: pd.Series) -> float:
    hits = frame.loc[met, "seconds_with_exploit"]
    return float(hits.iloc[0]) if len(hits) else float("nan")


def summarize(frame: pd.DataFrame, blue_losses: int) -> dict:
    nash_conv = frame["nash_conv"].to_numpy()
    blue = (frame["blue_canonical_vs_greedy"] == 80) & (frame["blue_exploit_losses"] < blue_losses)
    return {
        "iterations": len(frame),
        "seconds": float(frame["seconds_with_exploit"].iloc[-1]),
        "blue_goal_s": first_seconds(frame, blue),
        "red_goal_s": first_seconds(frame, frame["red_canonical_vs_dqn"] >= 40),
        "nash_conv_goal_s": first_seconds(frame, frame["nash_conv"] < nash_conv[0]),
        "nash_conv_first": float(nash_conv[0]),
        "nash_conv_last": float(nash_conv[-1]),
        "nash_conv_falls_every_iteration": bool(np.all(np.diff(nash_conv) < 0)),
        "best_blue_exploit_losses": float(
            frame.loc[frame["blue_canonical_vs_greedy"] == 80, "blue_exploit_losses"].min()
        ),
        "best_red_vs_dqn": int(frame["red_canonical_vs_dqn"].max()),
    }


def board_losses(specs: list[str], run_dir: Path, out: Path) -> dict[str, float]:
    """Canonical losses of each blue spec to the run's capped search (cached in OUT)."""
    cache = out / "board_losses.json"
    if cache.exists():
        return json.loads(cache.read_text())
    from gs_marl import training
    from gs_marl.submissions.loading import load_policy

    psro = training.load_module(ROOT / "baselines" / "selfplay" / "psro.py")  # as its train.py loads it
    args = psro.Args(
        **{
            k: tuple(v) if isinstance(v, list) else v
            for k, v in json.loads((run_dir / "args.json").read_text()).items()
        }
    )
    config = psro.engagement(args.preset)
    result = {}
    for spec in specs:
        member = psro.Member(spec, "blue", load_policy(spec))
        result[spec] = psro.exploit_losses(member, config, args)[0]
    cache.write_text(json.dumps(result))
    return result


class Chunked:
    """A stateless blue policy asked in chunks of rows (the same actions, less memory)."""

    side = "blue"

    def __init__(self, policy, rows: int = 65_536):
        self.policy, self.rows = policy, rows

    def act(self, obs):
        return np.concatenate(
            [self.policy.act(obs[i : i + self.rows]) for i in range(0, len(obs), self.rows)]
        )

    def reset(self):
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()


def reference_search(specs: list[str]) -> int:
    import time

    from gs_marl import make_config, suites
    from gs_marl.exploit import SearchSettings, best_response
    from gs_marl.submissions.loading import load_policy

    config, settings = make_config("reference"), SearchSettings()
    print(settings.describe("blue"))
    for spec in specs:
        start = time.perf_counter()
        result = best_response(
            suites.to_states(suites.canonical()), Chunked(load_policy(spec)), config, "blue", settings
        )
        lost = [line for line in result.lines if line.steps is not None]
        steps = np.mean([line.steps for line in lost]) if lost else float("nan")
        print(
            f"{spec}: loses {len(lost)} of 80 to the search, red's wins {steps:.2f} steps on average "
            f"({time.perf_counter() - start:.0f} s); lost: {' '.join(str(line.case) for line in lost)}",
            flush=True,
        )
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--budget-minutes", type=float, default=30.0)
    p.add_argument("--iterations", type=int, default=12)
    p.add_argument("--preset", default="reference")
    p.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="passed to gs-marl selfplay"
    )
    p.add_argument(
        "--board-blues",
        nargs="+",
        default=["baselines/dqn", "baselines/ppo"],
        help="the blues the blue goal must beat, searched with the run's capped setting",
    )
    p.add_argument("--quick", action="store_true", help="one seed, two short iterations")
    p.add_argument("--out", default="runs/bench_selfplay")
    p.add_argument(
        "--reference-search", nargs="+", metavar="SPEC", help="only search these blues (see above)"
    )
    a = p.parse_args(argv)
    if a.reference_search:
        return reference_search(a.reference_search)
    settings = list(a.set)
    seeds, iterations, budget = a.seeds, a.iterations, a.budget_minutes
    if a.quick:
        seeds, iterations, budget, settings = seeds[:1], 2, 0.0, QUICK + settings
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, threshold = [], None
    for seed in seeds:
        run_dir = out / f"seed_{seed}"
        if not (run_dir / "done").exists():
            command = [
                sys.executable,
                "-m",
                "gs_marl.cli",
                "selfplay",
                "--seed",
                str(seed),
                "--preset",
                a.preset,
            ]
            command += ["--iterations", str(iterations), "--budget-minutes", str(budget)]
            command += ["--out", str(run_dir), "--no-progress", "--baselines-dir", str(ROOT / "baselines")]
            for item in settings:
                command += ["--set", item]
            env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
            print("running:", " ".join(command), flush=True)
            subprocess.run(command, check=True, env=env)
            (run_dir / "done").write_text("")
        if threshold is None:
            threshold = board_losses(a.board_blues, run_dir, out)
            print(f"board blues' losses to the capped search: {threshold}", flush=True)
        rows.append({"seed": seed, **summarize(pd.read_csv(run_dir / "log.csv"), min(threshold.values()))})
    table = pd.DataFrame(rows)
    table.to_csv(out / "summary.csv", index=False)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(table.to_string(index=False))
    print(f"wrote {out / 'summary.csv'} (load average now: {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
