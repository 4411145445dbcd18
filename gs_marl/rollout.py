"""Batched play: N games from N starts, both sides driven by policies, through the kernel.

This is how evaluation, training-time tests and the leaderboard play a suite: every case
is one game of one batch, so the 80 canonical cases are one pass of at most ``max_steps``
kernel calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig
from gs_marl.policies.base import ActionError, as_policy, reset_policy
from gs_marl.policies.scripted import GreedyShooter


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


def check_blue_actions(actions, n: int) -> np.ndarray:
    """Blue's actions as int64 (n,), or an :class:`~gs_marl.policies.base.ActionError` (a
    ValueError) naming what is wrong and, where one game is to blame, which. Strict: an
    integer dtype only (a float array, even of whole numbers, a bool array or NaN is an
    error; nothing is cast)."""
    a = np.asarray(actions)
    if a.shape != (n,):
        a = a.reshape(-1) if a.size == n else a
        if a.shape != (n,):
            raise ActionError(f"blue actions must have shape ({n},), got {np.shape(actions)}")
    if a.dtype.kind not in "iu":
        first = 0
        if a.dtype.kind == "f":
            bad = np.flatnonzero(~np.isfinite(a) | (a != np.round(a)))
            first = int(bad[0]) if bad.size else 0
        value = a[first].item() if a.size else None
        raise ActionError(
            f"blue actions must be integers in 0..9, got dtype {a.dtype} (game {first}: {value!r})",
            first if a.size else None,
            value,
        )
    bad = np.flatnonzero((a < 0) | (a > 9))
    if bad.size:
        raise ActionError(
            f"blue action out of range 0..9: {a[bad[0]].item()!r} (game {bad[0]})",
            int(bad[0]),
            a[bad[0]].item(),
        )
    return np.ascontiguousarray(a, dtype=np.int64)


def check_red_turns(turns, n: int, limit: float) -> np.ndarray:
    """Red's turns as float64 (n,) within [-limit, +limit], or a ValueError."""
    r = np.asarray(turns)
    if r.size == n:
        r = r.reshape(n)
    if r.shape != (n,):
        raise ValueError(f"red turns must have shape ({n},), got {np.shape(turns)}")
    if r.dtype.kind not in "fiu":
        raise ActionError(f"red turns must be real numbers, got dtype {r.dtype}")
    r = r.astype(np.float64)
    bad = np.flatnonzero(~np.isfinite(r) | (np.abs(r) > limit))
    if bad.size:
        raise ActionError(
            f"red turn out of range [-{limit:.6g}, {limit:.6g}]: {r[bad[0]]!r} (game {bad[0]})",
            int(bad[0]),
            float(r[bad[0]]),
        )
    return np.ascontiguousarray(r)


def check_red_actions(actions, n: int, config: EngagementConfig) -> np.ndarray:
    """Red's actions in the form of ``config.red_actions`` (docs/rules.md, "Red's action"):
    float64 turns (:func:`check_red_turns`), or for a discrete form int64 indices in
    0..K-1 (an integer dtype only: a float, bool or out-of-range value is a ValueError)."""
    count = config.red_action_count
    if count is None:
        return check_red_turns(actions, n, config.red_turn_limit)
    a = np.asarray(actions)
    if a.size == n:
        a = a.reshape(n)
    if a.shape != (n,):
        raise ValueError(f"red actions must have shape ({n},), got {np.shape(actions)}")
    if a.dtype.kind not in "iu":
        first = a.reshape(-1)[0] if a.size else None
        raise ValueError(
            f"red actions must be integers in 0..{count - 1} (red_actions="
            f"{config.red_actions!r}), got dtype {a.dtype} (first value {first!r})"
        )
    bad = np.flatnonzero((a < 0) | (a >= count))
    if bad.size:
        raise ValueError(f"red action out of range 0..{count - 1}: {a[bad[0]]!r} (game {bad[0]})")
    return np.ascontiguousarray(a, dtype=np.int64)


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
        from gs_marl import suites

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
