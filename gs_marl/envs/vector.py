"""A native Gymnasium vector env: N games of blue against a scripted red, one kernel call a step."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gs_marl import kernel, suites
from gs_marl.actions import NUM_BLUE_ACTIONS, check_blue_actions, check_red_actions
from gs_marl.config import EngagementConfig
from gs_marl.envs.parallel import (
    observation_space,
    resolve_config,
    start_states,
)
from gs_marl.kernel import Outcome
from gs_marl.policies.base import as_policy, reset_policy
from gs_marl.policies.scripted import GreedyShooter


class GreedyShooterVectorEnv(VectorEnv):
    """``num_envs`` games of :class:`gs_marl.envs.gymnasium_env.GreedyShooterEnv`, stepped together.

    ## Description

    N independent engagements of blue against the greedy shooter (or ``red_policy``); every
    step is one call of :func:`gs_marl.kernel.step_actions_inplace` over all N games, with the
    built-in greedy red computed inside that call. Per game it is exactly the single env
    (the tests compare them step for step), and the step is docs/rules.md, "One time step".

    ## Action Space

    ``MultiDiscrete([10] * N)`` (batched ``Discrete(10)``): blue's action per game, as in the
    single env (``a % 5`` picks the turn, ``a // 5`` the speed; docs/rules.md, "Blue's
    actions").

    ## Observation Space

    ``(N, 3)`` float64, row i blue's pose in red's frame in game i (docs/rules.md,
    "Observations"):

    | Num | Observation                           | Min             | Max            |
    |-----|---------------------------------------|-----------------|----------------|
    | 0   | blue's x in red's frame (m)           | -position_bound | position_bound |
    | 1   | blue's y in red's frame (m)           | -position_bound | position_bound |
    | 2   | blue's heading minus red's, mod 2*pi  | 0               | 2*pi           |

    Under observation noise (``obs_noise_position``, ``obs_noise_heading``) every step's
    observations of both sides get Gaussian noise from the env's ``np_random``
    (:func:`gs_marl.kernel.noisy_observations`: x and y clipped to the bound, the heading mod
    2*pi); red's policy, the greedy shooter included, acts on red's noisy observation, while
    the kernel steps and judges the true states (``world_state()``).

    ## Rewards

    Per game, terminal only: 1 for a blue win (``paper``), or +1 / -1 / 0 (``zero_sum``);
    docs/rules.md, "Rewards".

    ## Starting State

    Each game from the paper's training distribution (docs/rules.md, "Training starts")
    drawn from the env's generator, or the exact poses of ``reset(options=...)`` (below).

    ## Episode End

    Per game: termination on a win (red's when both can fire) or a tie (``ties="draw"``),
    truncation at ``max_steps``.

    ## Autoreset

    ``AutoresetMode.NEXT_STEP`` (as Gymnasium's ``CartPoleVectorEnv``): the step that ends a
    game returns its final observation, reward and termination/truncation; on the next
    ``step`` that game starts afresh from the training distribution (the action given for
    it is ignored), returning its first observation with reward 0, ``terminated`` and
    ``truncated`` False and ``info["step"]`` 0. Restarts are drawn from ``np_random`` in
    batches (at least ``max(num_envs, 1024)`` at a time) and handed out in order, so a seeded
    env replays exactly.

    ## Info

    ``{"outcome": int8 (N,), "step": int64 (N,)}`` (plus Gymnasium's ``"_outcome"`` /
    ``"_step"`` masks, all True): outcome codes of :class:`gs_marl.Outcome` and steps played.

    ## Arguments

    | Parameter     | Type                         | Default       | Description                                      |
    |---------------|------------------------------|---------------|--------------------------------------------------|
    | `num_envs`    | int                          | 1             | games stepped together                           |
    | `preset`      | str or `EngagementConfig`    | `"reference"` | as for the single env                            |
    | `red_policy`  | red policy or None           | None          | a batched red policy (`act(obs[N, 3]) -> actions[N]`, turns or indices of red's action form); None is the greedy shooter inside the kernel |
    | `**overrides` | any `EngagementConfig` field | -             | e.g. `max_steps=200`                             |

    ``reset(seed=..., options={"blue": poses, "red": poses})`` with poses (3,) or (N, 3) sets
    exact starts for all N games (validated as in the single env); later autoresets draw
    from the training distribution of the env's generator.

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        preset: str | EngagementConfig = "reference",
        red_policy: Any = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(
                "GreedyShooterVectorEnv does not render; render a single "
                f"GreedyShooterEnv instead (got render_mode={render_mode!r})"
            )
        self.config = resolve_config(preset, max_cycles, overrides)
        self.num_envs = n = int(num_envs)
        self.render_mode = None
        self.single_action_space = spaces.Discrete(NUM_BLUE_ACTIONS)
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = observation_space(self.config)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.red_policy = None if red_policy is None else as_policy(red_policy, "red")
        self._noisy = self.config.observation_noise
        # Under noise the greedy shooter must act on red's noisy observation, outside the kernel.
        self._red_player = self.red_policy
        if self._red_player is None and self._noisy:
            self._red_player = GreedyShooter("red", config=self.config)
        self.state = np.zeros((n, 6), np.float64)
        self.t = np.zeros(n, np.int64)
        self.outcome = np.zeros(n, np.int8)
        self.blue_obs = np.zeros((n, 3), np.float64)
        self.red_obs = np.zeros((n, 3), np.float64)
        self._red_seen = self.red_obs
        self._prev_done = np.zeros(n, np.bool_)
        self._started = False
        self._clear_pool()
        zero_sum = self.config.reward_scheme == "zero_sum"
        # reward of blue by outcome code (NONE, BLUE_WIN, RED_WIN, DRAW, TIE)
        self._reward_by_outcome = np.array([0.0, 1.0, -1.0 if zero_sum else 0.0, 0.0, 0.0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        start = start_states(options, self.config, self.num_envs)  # raises before any change
        super().reset(seed=seed)
        if start is None:
            start = suites.training_starts(self.np_random, self.num_envs, self.config)
        self.state[:] = start
        self.t[:] = 0
        self.outcome[:] = Outcome.NONE
        self._prev_done[:] = False
        self._clear_pool()
        self._observe_all()
        reset_policy(self._red_player)
        self._started = True
        return self._seen_blue_obs(), self._info()

    def _seen_blue_obs(self) -> np.ndarray:
        """Blue's observations to return; under noise also keeps red's noisy ones for red."""
        if not self._noisy:
            return self.blue_obs.copy()
        blue_seen, self._red_seen = kernel.noisy_observations(
            self.blue_obs, self.red_obs, self.config, self.np_random
        )
        return blue_seen

    def _clear_pool(self) -> None:
        self._pool = np.empty((0, 6))
        self._pool_blue_obs = self._pool_red_obs = np.empty((0, 3))
        self._pool_pos = 0

    def _observe_all(self) -> None:
        blue_obs, red_obs = kernel.observe(self.state)
        self.blue_obs[:] = blue_obs
        self.red_obs[:] = red_obs

    def step(self, actions):
        if not self._started:
            raise RuntimeError("step() called before reset(): call reset() first")
        n = self.num_envs
        a = check_blue_actions(actions, n)
        turns = None
        if self._red_player is not None:
            seen = self._red_seen if self._noisy else self.red_obs.copy()
            turns = check_red_actions(self._red_player.act(seen), n, self.config)
        rewards, terminated, truncated = self._advance(a, turns)
        return self._seen_blue_obs(), rewards, terminated, truncated, self._info()

    def _advance(self, blue: np.ndarray, red: np.ndarray | None):
        """One kernel step of every game; the games that ended last step are frozen in the
        kernel (outcome != NONE) and restart now (NEXT_STEP autoreset). Returns the rewards
        (of the side this env's agent flies), terminated and truncated."""
        kernel.step_actions_inplace(
            self.state, self.t, self.outcome, blue, self.config, red, self.blue_obs, self.red_obs
        )
        done_before = self._prev_done
        if done_before.any():
            idx = np.flatnonzero(done_before)
            starts, blue_obs, red_obs = self._draw_starts(idx.size)
            self.state[idx] = starts
            self.t[idx] = 0
            self.outcome[idx] = Outcome.NONE
            self.blue_obs[idx] = blue_obs
            self.red_obs[idx] = red_obs
        outcome = self.outcome  # restarted games are back to NONE: set means "ended now"
        rewards = self._reward_by_outcome[outcome]
        truncated = outcome == Outcome.DRAW
        terminated = (outcome == Outcome.BLUE_WIN) | (outcome == Outcome.RED_WIN) | (outcome == Outcome.TIE)
        self._prev_done = outcome != Outcome.NONE
        return rewards, terminated, truncated

    def _draw_starts(self, k: int):
        """k starts from the training distribution, with their observations.

        Drawn from ``np_random`` in batches of at least ``max(num_envs, 1024)`` and handed out
        in order, so a handful of finished games per step does not cost a kernel call each.
        """
        parts = []
        while k > 0:
            if self._pool_pos >= self._pool.shape[0]:
                m = max(self.num_envs, 1024)
                self._pool = suites.training_starts(self.np_random, m, self.config)
                self._pool_blue_obs, self._pool_red_obs = kernel.observe(self._pool)
                self._pool_pos = 0
            lo = self._pool_pos
            hi = min(lo + k, self._pool.shape[0])
            parts.append((self._pool[lo:hi], self._pool_blue_obs[lo:hi], self._pool_red_obs[lo:hi]))
            self._pool_pos = hi
            k -= hi - lo
        if len(parts) == 1:
            return parts[0]
        return tuple(np.concatenate(col) for col in zip(*parts))

    def _info(self) -> dict[str, np.ndarray]:
        mask = np.ones(self.num_envs, np.bool_)
        return {"outcome": self.outcome.copy(), "_outcome": mask, "step": self.t.copy(), "_step": mask}

    def world_state(self) -> np.ndarray:
        """The (N, 6) world states ``(xb, yb, hb, xr, yr, hr)``."""
        return self.state.copy()
