"""Batched play: N games from N starts, both sides driven by policies, through the kernel.

This is how evaluation, training-time tests and the leaderboard play a suite: every case
is one game of one batch, so the 80 canonical cases are one pass of at most ``max_steps``
kernel calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gs_marl import kernel, suites
from gs_marl.actions import check_blue_actions, check_red_actions, check_red_turns
from gs_marl.config import EngagementConfig
from gs_marl.policies.base import as_policy, reset_policy
from gs_marl.policies.scripted import GreedyShooter

__all__ = [
    "DEFAULT_NOISE_SEED",
    "Rollout",
    "check_blue_actions",
    "check_red_actions",
    "check_red_turns",
    "play",
]


@dataclass
class Rollout:
    outcome: np.ndarray  #: (N,) int8 Outcome codes
    steps: np.ndarray  #: (N,) int64 steps played
    final_state: np.ndarray  #: (N, 6)
    states: np.ndarray | None = None  #: (T + 1, N, 6) world states, start first, if recorded
    blue_actions: np.ndarray | None = None  #: (T, N) blue's actions, if recorded
    #: (T, N) red's actions, if recorded: turns, or int64 indices under a discrete red form
    red_actions: np.ndarray | None = None


#: The seed of the observation noise when :func:`play` is given no ``rng`` for a noisy
#: configuration, so that a replay (the leaderboard plays every suite twice) is exact.
DEFAULT_NOISE_SEED = 0


def play(
    starts,
    blue,
    config: EngagementConfig,
    red=None,
    record: bool = False,
    rng: np.random.Generator | int | None = None,
) -> Rollout:
    """Play every start to its end. ``red=None`` is the greedy shooter of ``config``.

    Both policies are ``reset()`` first and then asked for all N games every step.
    Bad actions raise ``ValueError`` (see :func:`check_blue_actions`,
    :func:`check_red_actions`). Under observation noise each side's policy sees its noisy
    observation (:func:`gs_marl.kernel.noisy_observations`, one draw per step, the starts'
    first), drawn from ``rng`` (a Generator or a seed; None is :data:`DEFAULT_NOISE_SEED`);
    the games are stepped and judged on the true states. Without noise ``rng`` is unused.
    """
    if hasattr(starts, "columns"):  # a suite table: suites.canonical(), fair(), load_csv()
        starts = suites.to_states(suites.validate(starts, config))
    state = kernel.as_states(starts)
    n = state.shape[0]
    blue = as_policy(blue, "blue")
    red = GreedyShooter("red", config=config) if red is None else as_policy(red, "red")
    reset_policy(blue)
    reset_policy(red)
    t = np.zeros(n, np.int64)
    outcome = np.zeros(n, np.int8)
    bf, rf = kernel.can_fire(state, config)
    if np.any(bf | rf):
        i = int(np.flatnonzero(bf | rf)[0])
        raise ValueError(f"start {i} is a firing state: {state[i].tolist()}")
    blue_obs, red_obs = kernel.observe(state)
    noise = None
    if config.observation_noise:
        noise = np.random.default_rng(DEFAULT_NOISE_SEED if rng is None else rng)
    states = [state.copy()] if record else None
    blue_log, red_log = ([], []) if record else (None, None)
    while np.any(outcome == 0):
        if noise is None:
            blue_seen, red_seen = blue_obs.copy(), red_obs.copy()
        else:
            blue_seen, red_seen = kernel.noisy_observations(blue_obs, red_obs, config, noise)
        a = check_blue_actions(blue.act(blue_seen), n)
        r = check_red_actions(red.act(red_seen), n, config)
        kernel.step_actions_inplace(
            state, t, outcome, a, config, red_turn=r, blue_obs=blue_obs, red_obs=red_obs
        )
        if record:
            states.append(state.copy())
            blue_log.append(a)
            red_log.append(r)
    return Rollout(
        outcome=outcome,
        steps=t,
        final_state=state,
        states=np.stack(states) if record else None,
        blue_actions=np.stack(blue_log) if record else None,
        red_actions=np.stack(red_log) if record else None,
    )
