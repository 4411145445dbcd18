"""Red env benchmark: env-steps per second of red against a blue policy, vector vs single.

    python benchmarks/red_env.py            # about a minute
    python benchmarks/red_env.py --quick    # a few seconds per row
    python benchmarks/red_env.py --blue baselines/dqn --num-envs 1024

For each blue opponent (default: the scripted ``BrakeAndTurn`` and, when torch and
``baselines/dqn`` are there, the shipped DQN) it times two ways of playing N games of red
against it with random red turns, autoresets included, no SB3 involved:

- ``vector``: :class:`gs_marl.envs.red.GreedyShooterRedVectorEnv`, one kernel call and one
  ``blue.act(obs[N, 3])`` per step for all N games;
- ``N singles``: a loop over N :class:`gs_marl.envs.red.GreedyShooterRedEnv`, each asking
  blue for its one game every step (what a hand-written adapter around a one-game env does).

Counts env-steps (one game advanced one step). Wall-clock on a shared machine: expect noise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from gs_marl.envs.red import GreedyShooterRedEnv, GreedyShooterRedVectorEnv  # noqa: E402
from gs_marl.policies import BrakeAndTurn  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def vector_rate(blue, n: int, seconds: float) -> float:
    env = GreedyShooterRedVectorEnv(n, blue_policy=blue)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    limit = env.config.red_turn_limit
    actions = rng.uniform(-limit, limit, (64, n, 1))
    env.step(actions[0])  # compile / warm up outside the clock
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions[steps % 64])
        steps += 1
    return steps * n / (time.perf_counter() - start)


def singles_rate(blue, n: int, seconds: float) -> float:
    envs = [GreedyShooterRedEnv(blue_policy=blue) for _ in range(n)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng = np.random.default_rng(0)
    limit = envs[0].config.red_turn_limit
    actions = rng.uniform(-limit, limit, (64, 1))
    played, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for e in envs:
            _, _, term, trunc, _ = e.step(actions[played % 64])
            played += 1
            if term or trunc:
                e.reset()
    return played / (time.perf_counter() - start)


def blues(names: list[str]):
    out = []
    for name in names:
        if name == "brake_and_turn":
            out.append((name, BrakeAndTurn()))
            continue
        try:
            from gs_marl.submissions.loading import load_policy

            out.append((name, load_policy(str(ROOT / name) if (ROOT / name).exists() else name, side="blue")))
        except Exception as exc:  # noqa: BLE001 - a missing optional opponent is skipped, said so
            print(f"skip {name}: {type(exc).__name__}: {exc}", file=sys.stderr)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="0.5 s per row and N = 256 only")
    p.add_argument("--seconds", type=float, default=3.0, help="seconds per row (default 3)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[64, 1024], metavar="N")
    p.add_argument("--blue", nargs="+", default=["brake_and_turn", "baselines/dqn"], metavar="SPEC")
    args = p.parse_args(argv)
    seconds = 0.5 if args.quick else args.seconds
    sizes = [256] if args.quick else args.num_envs
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    print(f"red env steps/s, random red turns, reference preset, {seconds:g} s per row")
    print(f"{'blue':<16} {'N':>6} {'vector':>14} {'N singles':>14} {'ratio':>7}")
    for name, blue in blues(args.blue):
        for n in sizes:
            vec = vector_rate(blue, n, seconds)
            one = singles_rate(blue, n, seconds)
            print(f"{name:<16} {n:>6} {vec:>14,.0f} {one:>14,.0f} {vec / one:>6.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
