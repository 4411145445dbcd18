"""SB3 PPO's steps per second through GreedyShooterSB3VecEnv against make_vec_env.

    python benchmarks/sb3_vecenv.py            # a few minutes
    python benchmarks/sb3_vecenv.py --quick    # under a minute

Prints one table. Each row is one VecEnv: SB3's ``make_vec_env`` over the Gymnasium env
(``DummyVecEnv``, the N games stepped one by one in Python) with 8 envs, and
:class:`gs_marl.integrations.sb3.GreedyShooterSB3VecEnv` (N games in one kernel call per
step) with 8 and more. Columns: ``env steps/s``, the VecEnv alone under random actions
(resets included); ``PPO steps/s``, ``PPO("MlpPolicy", env, n_steps=N_STEPS)`` learning for
the same number of env transitions (SB3's default network and update; the update is the
same work per transition in every row), after one untimed warm-up iteration. One torch thread
(``torch.set_num_threads(1)``), the CPU device. Timings are wall-clock on a shared machine:
expect noise of tens of percent.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from gs_marl.integrations import require  # noqa: E402


def make_vec(kind: str, n: int, seed: int = 0):
    if kind == "make_vec_env":
        from stable_baselines3.common.env_util import make_vec_env

        import gs_marl  # noqa: F401  (registers the ids)

        return make_vec_env("gs_marl/GreedyShooter-v0", n_envs=n, seed=seed)
    from gs_marl.integrations.sb3 import GreedyShooterSB3VecEnv

    return GreedyShooterSB3VecEnv(num_envs=n, seed=seed)


def env_rate(env, seconds: float) -> float:
    """Env transitions per second under random actions."""
    rng = np.random.default_rng(0)
    env.reset()
    n = env.num_envs
    actions = rng.integers(0, 10, (256, n))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            env.step(a)
        steps += actions.shape[0] * n
    return steps / (time.perf_counter() - start)


def ppo_rate(env, transitions: int, n_steps: int) -> float:
    """Env transitions per second of PPO learning ``transitions`` (after one warm-up rollout)."""
    sb3 = require("stable_baselines3", "benchmarks/sb3_vecenv.py")
    model = sb3.PPO("MlpPolicy", env, n_steps=n_steps, batch_size=64, seed=0, device="cpu", verbose=0)
    model.learn(n_steps * env.num_envs)  # warm-up: numba, torch
    start = time.perf_counter()
    model.learn(transitions, reset_num_timesteps=False)
    return transitions / (time.perf_counter() - start)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="short runs, fewer rows")
    p.add_argument("--transitions", type=int, default=None, help="PPO transitions per row")
    args = p.parse_args(argv)
    torch = require("torch", "benchmarks/sb3_vecenv.py")
    torch.set_num_threads(1)
    seconds = 1.0 if args.quick else 3.0
    transitions = args.transitions or (8_192 if args.quick else 65_536)
    rows = [("make_vec_env", 8), ("GreedyShooterSB3VecEnv", 8), ("GreedyShooterSB3VecEnv", 64)]
    if not args.quick:
        rows.append(("GreedyShooterSB3VecEnv", 256))
    n_steps_total = 2048  # transitions per PPO rollout, split over the envs
    import stable_baselines3

    print(
        f"SB3 {stable_baselines3.__version__}, torch {torch.__version__}, Python "
        f"{platform.python_version()}, {os.cpu_count()} CPUs; PPO on {transitions} transitions, "
        f"rollouts of {n_steps_total} transitions"
    )
    print("| VecEnv | envs | env steps/s | PPO steps/s |\n|---|---:|---:|---:|")
    for kind, n in rows:
        env_sps = env_rate(make_vec(kind, n), seconds)
        ppo_sps = ppo_rate(make_vec(kind, n), transitions, max(n_steps_total // n, 8))
        print(f"| {kind} | {n} | {env_sps:,.0f} | {ppo_sps:,.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
