"""Engine benchmark: env-steps per second of every env, beside a plain-Python yardstick.

    python benchmarks/engine.py            # about half a minute
    python benchmarks/engine.py --seconds 0.5

Prints one table. Every row plays the reference preset from the training distribution with
random blue actions (red the greedy shooter unless stated), resets included, and counts
env-steps (one game advanced one step). The yardstick is the rules written the obvious way
for one game in pure Python (``math``): the one allowed second copy of the rules, kept here
as a benchmark baseline only, and checked against the kernel before anything is timed.
Timings are wall-clock on a shared machine: expect noise of tens of percent. gs_marl sets
``OMP_WAIT_POLICY=PASSIVE`` unless it is set (a spin-waiting OpenMP layer collapses on an
oversubscribed machine); ``OMP_WAIT_POLICY=ACTIVE python benchmarks/engine.py`` shows the
difference.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium as gym  # noqa: E402

import gs_marl  # noqa: E402
from gs_marl import kernel, suites  # noqa: E402
from gs_marl.envs.gymnasium_env import GreedyShooterEnv  # noqa: E402
from gs_marl.envs.vector import GreedyShooterVectorEnv  # noqa: E402
from gs_marl.policies import GreedyShooter  # noqa: E402

TWO_PI = 2 * math.pi


# --------------------------------------------------------------------- yardstick
class PlainGame:
    """BENCHMARK BASELINE ONLY: one game, the rules of docs/rules.md written the obvious way.

    Not used by gs_marl; the package's one implementation is gs_marl.kernel. Red is the
    greedy shooter (docs/rules.md, "One time step", step 1).
    """

    def __init__(self, config, state):
        self.c = config
        self.xb, self.yb, self.hb, self.xr, self.yr, self.hr = map(float, state)
        self.t = 0

    @staticmethod
    def wrap(a):
        return math.atan2(math.sin(a), math.cos(a))

    def can_fire(self, xa, ya, ha, xt, yt):
        c = self.c
        return (
            math.hypot(xt - xa, yt - ya) < c.targeting_range
            and abs(self.wrap(ha - math.atan2(yt - ya, xt - xa))) < c.targeting_half_angle
        )

    def step(self, action):
        c = self.c
        red_turn = self.wrap(math.atan2(self.yb - self.yr, self.xb - self.xr) - self.hr)
        red_turn = max(-c.red_turn_limit, min(c.red_turn_limit, red_turn))
        blue_turn = (action % 5 - 2) * c.blue_turn_step
        blue_speed = c.blue_speeds[action // 5]
        self.hb = (self.hb + blue_turn) % TWO_PI
        self.xb += blue_speed * math.cos(self.hb)
        self.yb += blue_speed * math.sin(self.hb)
        self.hr = (self.hr + red_turn) % TWO_PI
        self.xr += c.red_speed * math.cos(self.hr)
        self.yr += c.red_speed * math.sin(self.hr)
        self.t += 1
        if self.can_fire(self.xr, self.yr, self.hr, self.xb, self.yb):
            return 2
        if self.can_fire(self.xb, self.yb, self.hb, self.xr, self.yr):
            return 1
        return 3 if self.t >= c.max_steps else 0

    def state(self):
        return (self.xb, self.yb, self.hb, self.xr, self.yr, self.hr)


def check_yardstick(config, games=20):
    """The yardstick and the kernel play the same games (within 1e-9, same outcomes)."""
    rng = np.random.default_rng(0)
    starts = suites.training_starts(rng, games, config)
    for start in starts:
        plain = PlainGame(config, start)
        env = GreedyShooterEnv(preset=config)
        env.reset(options={"blue": start[:3], "red": start[3:]})
        for _ in range(config.max_steps):
            a = int(rng.integers(10))
            outcome = plain.step(a)
            _, _, term, trunc, info = env.step(a)
            assert np.allclose(plain.state(), env.state(), rtol=0, atol=1e-9), "yardstick != kernel"
            assert outcome == info["outcome"], "yardstick and kernel outcomes differ"
            if term or trunc:
                break


# --------------------------------------------------------------------- timed loops
def timed(block, seconds):
    """Runs ``block()`` (returns env-steps done) over and over for ``seconds`` after a warm-up.

    Returns ``(mean, best)`` env-steps/s: all steps over all time, and the fastest block (on
    a shared machine the best block shows what the code does when it gets the cores).
    """
    block()
    done, spent, best = 0, 0.0, 0.0
    while spent < seconds:
        start = time.perf_counter()
        steps = block()
        elapsed = time.perf_counter() - start
        done += steps
        spent += elapsed
        best = max(best, steps / elapsed)
    return done / spent, best


def yardstick(config, seconds):
    rng = np.random.default_rng(1)
    starts = suites.training_starts(rng, 256, config)
    actions = rng.integers(0, 10, 4096).tolist()
    played = [0]

    def block():
        steps = 0
        while steps < 2000:  # whole episodes, about 2000 steps
            game = PlainGame(config, starts[played[0] % 256])
            played[0] += 1
            outcome = 0
            while outcome == 0:
                outcome = game.step(actions[steps % 4096])
                steps += 1
        return steps

    return timed(block, seconds)


def parallel_env_rate(config, seconds, red_policy=False):
    env = gs_marl.parallel_env(preset=config)
    rng = np.random.default_rng(2)
    blue = rng.integers(0, 10, 4096).tolist()
    red_turns = [np.array([x]) for x in rng.uniform(-config.red_turn_limit, config.red_turn_limit, 4096)]
    shooter = GreedyShooter("red", config=config)
    env.reset(seed=0)

    def block():
        steps = 0
        while steps < 2000:
            obs, _ = env.reset()
            while env.agents:
                i = steps % 4096
                red = shooter.act(obs["red_0"][None]) if red_policy else red_turns[i]
                obs, *_ = env.step({"blue_0": blue[i], "red_0": red})
                steps += 1
        return steps

    return timed(block, seconds)


def gymnasium_rate(config, seconds, made=True):
    env = gym.make(gs_marl.GYMNASIUM_ID, preset=config) if made else GreedyShooterEnv(preset=config)
    blue = np.random.default_rng(3).integers(0, 10, 4096).tolist()
    env.reset(seed=0)

    def block():
        steps = 0
        while steps < 2000:
            env.reset()
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(blue[steps % 4096])
                done = term or trunc
                steps += 1
        return steps

    return timed(block, seconds)


def vector_rate(config, n, seconds):
    envs = GreedyShooterVectorEnv(n, preset=config)
    pool = [np.random.default_rng(4 + k).integers(0, 10, n) for k in range(8)]
    calls_per_block = max(10, 20_000 // n)
    envs.reset(seed=0)

    def block():
        for k in range(calls_per_block):
            envs.step(pool[k % 8])
        return calls_per_block * n

    return timed(block, seconds)


def kernel_rate(config, n, seconds):
    starts = suites.training_starts(np.random.default_rng(5), n, config)
    pool = [np.random.default_rng(6 + k).integers(0, 10, n) for k in range(8)]
    state = starts.copy()
    t = np.zeros(n, np.int64)
    outcome = np.zeros(n, np.int8)
    blue_obs, red_obs = kernel.observe(state)

    def block():
        # the first 10 steps from fresh starts (games that end stay frozen in the kernel)
        state[:] = starts
        t[:] = 0
        outcome[:] = 0
        blue_obs[:], red_obs[:] = kernel.observe(state)
        for k in range(10):
            kernel.step_actions_inplace(state, t, outcome, pool[k % 8], config, None, blue_obs, red_obs)
        return 10 * n

    return timed(block, seconds)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="timing budget per row")
    parser.add_argument("--preset", default="reference")
    args = parser.parse_args(argv)
    config = gs_marl.make_config(args.preset)
    check_yardstick(config)
    s = args.seconds
    load_before = os.getloadavg()[0]
    rows = [("yardstick: plain Python, one game (rules in `math`)", yardstick(config, s))]
    rows += [
        ("ParallelEnv, one game (red turns given)", parallel_env_rate(config, s)),
        ("ParallelEnv, one game + GreedyShooter red policy", parallel_env_rate(config, s, True)),
        ("Gymnasium env via gym.make (fused greedy red)", gymnasium_rate(config, s)),
        ("Gymnasium env, unwrapped", gymnasium_rate(config, s, made=False)),
    ]
    for n in (1, 1024, 65536):
        rows.append((f"vector env, N={n}", vector_rate(config, n, s)))
    rows.append(("kernel step_actions_inplace alone, N=65536", kernel_rate(config, 65536, s)))
    base = rows[0][1][0]
    goals = {1: 40_000, 7: 10_000_000}  # row index -> goal (issue 2, "Benchmark")
    import numba

    print(
        f"gs_marl engine benchmark: preset {args.preset}, {s:g} s per row, "
        f"{os.cpu_count()} CPUs visible, python {platform.python_version()}, "
        f"load average {load_before:.1f} before / {os.getloadavg()[0]:.1f} after"
    )
    print(
        f"numba {numba.__version__}: {numba.get_num_threads()} threads, threading layer "
        f"{numba.threading_layer()}, OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', '(unset)')}"
    )
    print("yardstick checked against the kernel: same states (1e-9) and outcomes on 20 games")
    print("mean: all steps / all time; best: fastest block; ratios are of the means")
    print()
    print(
        f"| {'what':<52} | {'mean steps/s':>13} | {'best block':>13} | {'x yardstick':>11} "
        f"| {'goal (mean)':>19} |"
    )
    print(f"|{'-' * 54}|{'-' * 15}|{'-' * 15}|{'-' * 13}|{'-' * 21}|")
    for i, (name, (mean, best)) in enumerate(rows):
        goal = f">= {goals[i]:,}" if i in goals else ""
        if goal:
            goal += " ok" if mean >= goals[i] else " MISS"
        print(f"| {name:<52} | {mean:>13,.0f} | {best:>13,.0f} | {mean / base:>11.2f} | {goal:>19} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
