"""The engagement from red's side: the agent flies red against a blue policy.

Registered as ``gs_marl/GreedyShooterRed-v0`` (and ``gs_marl/GreedyShooterRed-<tokens>-v0``
for every variant of :mod:`gs_marl.variants`, the variant's id with ``GreedyShooter``
read as ``GreedyShooterRed``) when :mod:`gs_marl` is imported::

    import gymnasium as gym
    import gs_marl  # noqa: F401  (registers the ids)
    env = gym.make("gs_marl/GreedyShooterRed-v0", blue_policy="baselines/dqn")
    envs = gym.make_vec("gs_marl/GreedyShooterRed-RedActionsDiscrete-v0", num_envs=1024,
                        vectorization_mode="vector_entry_point")

The vector form asks the blue policy once per step for all N games (``blue.act(obs[N,
3])``) and steps them in one kernel call, so a batched blue (a network, a scripted law)
costs one call per step, not one per game.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector.utils import batch_space

from gs_marl import kernel
from gs_marl.actions import check_blue_actions, check_red_actions, red_action
from gs_marl.config import EngagementConfig
from gs_marl.envs.gymnasium_env import SingleGameEnv
from gs_marl.envs.parallel import (
    red_action_space,
    reward_table,
)
from gs_marl.envs.vector import GreedyShooterVectorEnv
from gs_marl.kernel import Outcome
from gs_marl.policies.base import as_policy, reset_policy
from gs_marl.policies.pursuit import BrakeAndTurn
from gs_marl.submissions.loading import load_policy
from gs_marl.variants import red_env_id as red_env_id  # the red id beside a blue id

_BLUE_WIN, _RED_WIN, _DRAW = int(Outcome.BLUE_WIN), int(Outcome.RED_WIN), int(Outcome.DRAW)
_TIE = int(Outcome.TIE)


def make_blue(blue_policy: Any, config: EngagementConfig) -> Any:
    """The blue opponent: a policy object (or per-observation callable), a submission spec
    string (``baselines/dqn``, ``FILE.py[:attr]``, ``package.module:attr``, loaded with
    :func:`gs_marl.submissions.loading.load_policy` in this process: only specs you trust), or
    None for ``BrakeAndTurn`` under ``config`` (the strongest scripted blue on the
    canonical suite; gs_marl's package holds no trained network)."""
    if blue_policy is None:
        return BrakeAndTurn(config=config)
    if isinstance(blue_policy, str):
        return load_policy(blue_policy, side="blue")
    return as_policy(blue_policy, "blue")


class GreedyShooterRedEnv(SingleGameEnv):
    """Red (the learner) against a blue policy in the 2-D greedy-shooter engagement.

    ## Description

    The mirror of :class:`gs_marl.envs.gymnasium_env.GreedyShooterEnv`: the agent flies red,
    ``blue_policy`` flies blue. Both move at once from the same pre-step poses; whoever then
    has the other closer than ``targeting_range`` and within ``targeting_half_angle`` of its
    heading can fire, red winning when both can (docs/rules.md, "One time step"). A view of
    :class:`gs_marl.envs.parallel.GreedyShooterParallelEnv` with blue played for you: same
    starts, outcomes and arguments.

    ## Action Space

    Red's action form (docs/rules.md, "Red's action"): ``Box(-R, R, (1,), float64)`` with
    ``R = red_turn_limit`` for the continuous turn (the default); ``Discrete(K)`` under
    ``red_actions="discrete"`` (index k turns by ``linspace(-R, R, K)[k]``; the
    ``red-discrete`` variant has K = 9); ``Discrete(10)`` under ``red_actions="blue"`` (the
    ``symmetric`` variant). An action outside the space (NaN included) raises before the
    state changes.

    ## Observation Space

    Red's pose in blue's frame (the paper form of docs/rules.md, "Observations"), float64
    ``(3,)``:

    | Num | Observation                              | Min             | Max            |
    |-----|------------------------------------------|-----------------|----------------|
    | 0   | red's x in blue's frame (m)              | -position_bound | position_bound |
    | 1   | red's y in blue's frame (m)              | -position_bound | position_bound |
    | 2   | red's heading minus blue's, mod 2*pi     | 0               | 2*pi           |

    Under observation noise both observations get Gaussian noise from ``np_random``; the
    blue policy acts on blue's noisy one, the rules step the true state
    (``env.unwrapped.state()``).

    ## Rewards

    Terminal only, from red's side: 1 when red wins, else 0 (``reward_scheme="paper"``);
    with ``reward_scheme="zero_sum"``, +1 / -1 / 0 for a red win / a blue win / a draw or
    tie (docs/rules.md, "Rewards": the red entries of the same table).

    ## Starting State

    As the blue env: the training distribution from the env's seeded generator
    (docs/rules.md, "Training starts"), or exactly ``options={"blue": (x, y, h), "red": (x,
    y, h)}`` (a firing or malformed start raises ``ValueError``).

    ## Episode End

    1. Termination: red can fire (red wins; under ``ties="draw"`` both able to fire is a
       tie, reward 0).
    2. Termination: blue can fire (blue wins).
    3. Truncation: ``max_steps`` steps without a win (a draw).

    ``info`` is ``{"outcome": int(gs_marl.Outcome), "step": steps played}``.

    ## Arguments

    ```python
    >>> import gymnasium as gym, gs_marl
    >>> env = gym.make("gs_marl/GreedyShooterRed-v0", blue_policy=gs_marl.policies.LeadPursuit())
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    ```

    | Parameter     | Type                         | Default       | Description                                        |
    |---------------|------------------------------|---------------|----------------------------------------------------|
    | `preset`      | str or `EngagementConfig`    | `"reference"` | `"reference"` or `"paper"`; docs/rules.md, "Presets" |
    | `render_mode` | str or None                  | None          | `"rgb_array"` or `"human"`                         |
    | `blue_policy` | blue policy, spec str, None  | None          | a batched blue policy of `gs_marl.policies`' protocol, a per-observation callable, or a submission spec (loaded in this process); None is `BrakeAndTurn` |
    | `max_cycles`  | int or None                  | None          | alias of `max_steps`                               |
    | `**overrides` | any `EngagementConfig` field | -             | e.g. `red_actions="discrete"`, `reward_scheme="zero_sum"` |

    ## Vectorized environment

    ``gym.make_vec("gs_marl/GreedyShooterRed-v0", num_envs=N, vectorization_mode="vector_entry_point")``
    gives :class:`GreedyShooterRedVectorEnv`: N games per kernel call, blue asked once a
    step for all N.

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        preset: str | EngagementConfig = "reference",
        render_mode: str | None = None,
        blue_policy: Any = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        self._setup(preset, render_mode, max_cycles, overrides)
        self.action_space = red_action_space(self.config)
        self.blue_policy = make_blue(blue_policy, self.config)
        self._noisy = self.config.observation_noise
        self._red_rewards = {o: r[1] for o, r in reward_table(self.config).items()}
        self._blue_seen = self._game.blue_obs

    @property
    def opponent(self):
        return self.blue_policy

    def _observe(self) -> np.ndarray:
        """Red's observation to return; keeps blue's (noisy, under noise) for blue."""
        game = self._game
        if not self._noisy:
            self._blue_seen = game.blue_obs.copy()
            return game.red_row.copy()
        self._blue_seen, red_seen = kernel.noisy_observations(
            game.blue_obs, game.red_obs, self.config, self.np_random
        )
        return red_seen[0]

    def step(self, action):
        game = self._game
        if not game.started:
            raise RuntimeError("step() called before reset(): call reset() first")
        if game.done:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        r = red_action(action, self.config, "action")
        a = check_blue_actions(self.blue_policy.act(self._blue_seen), 1)
        outcome = game.advance(int(a[0]), r)
        if self.render_mode is not None:
            self._trail.append(game.state[0].copy())
            if self.render_mode == "human":
                self.render()
        return (
            self._observe(),
            self._red_rewards[outcome],
            outcome == _BLUE_WIN or outcome == _RED_WIN or outcome == _TIE,
            outcome == _DRAW,
            {"outcome": outcome, "step": game.t.item()},
        )


class GreedyShooterRedVectorEnv(GreedyShooterVectorEnv):
    """``num_envs`` games of :class:`GreedyShooterRedEnv`, stepped together.

    ## Description

    N independent engagements of red (the agent) against ``blue_policy``. Every step asks
    the blue policy once for all N games (``blue.act(obs[N, 3])``, blue's observations) and
    advances them in one call of :func:`gs_marl.kernel.step_actions_inplace`. Per game it
    is exactly the single env (the tests compare them step for step).

    ## Action Space

    The batch of red's action form: ``Box(-R, R, (N, 1), float64)`` for the continuous
    turn (an ``(N,)`` array is taken too), ``MultiDiscrete([K] * N)`` under a discrete form.

    ## Observation Space

    ``(N, 3)`` float64, row i red's pose in blue's frame in game i (docs/rules.md,
    "Observations"); under noise blue's policy acts on blue's noisy observations.

    ## Rewards

    Per game, terminal only, from red's side: 1 for a red win (``paper``), or +1 / -1 / 0
    for a red win / a blue win / otherwise (``zero_sum``).

    ## Starting State, Episode End, Autoreset, Info

    As :class:`gs_marl.envs.vector.GreedyShooterVectorEnv`: the training distribution or
    ``reset(options={"blue": poses, "red": poses})``; termination on a win or a tie,
    truncation at ``max_steps``; ``AutoresetMode.NEXT_STEP`` (the action given for a game
    that ended last step is ignored, and it restarts from the training distribution);
    ``info`` holds ``"outcome"`` and ``"step"`` per game. The blue policy is reset on
    ``reset()`` only: games that restart on their own do not reset it, so a blue that keeps
    per-game state sees a restarted game continue its row (the scripted blues keep none).

    ## Arguments

    | Parameter     | Type                         | Default       | Description                                      |
    |---------------|------------------------------|---------------|--------------------------------------------------|
    | `num_envs`    | int                          | 1             | games stepped together                           |
    | `preset`      | str or `EngagementConfig`    | `"reference"` | as for the single env                            |
    | `blue_policy` | blue policy, spec str, None  | None          | as for the single env; asked once per step for all N games |
    | `**overrides` | any `EngagementConfig` field | -             | e.g. `red_actions="discrete"`                    |

    ## Version History

    * v0: initial release.
    """

    def __init__(
        self,
        num_envs: int = 1,
        preset: str | EngagementConfig = "reference",
        blue_policy: Any = None,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__(num_envs, preset, None, render_mode, max_cycles, **overrides)
        n = self.num_envs
        self.single_action_space = red_action_space(self.config)
        self.action_space = batch_space(self.single_action_space, n)
        self.blue_policy = make_blue(blue_policy, self.config)
        self._red_player = None  # red is the agent here
        self._discrete = self.config.red_action_count is not None
        self._blue_seen = self.blue_obs
        self._reward_by_outcome = np.array([reward_table(self.config)[o][1] for o in range(5)])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        _, info = super().reset(seed=seed, options=options)
        reset_policy(self.blue_policy)
        return self._seen_red_obs(), info

    def _seen_red_obs(self) -> np.ndarray:
        """Red's observations to return; keeps blue's (noisy, under noise) for blue."""
        if not self._noisy:
            self._blue_seen = self.blue_obs.copy()
            return self.red_obs.copy()
        self._blue_seen, red_seen = kernel.noisy_observations(
            self.blue_obs, self.red_obs, self.config, self.np_random
        )
        return red_seen

    def step(self, actions):
        if not self._started:
            raise RuntimeError("step() called before reset(): call reset() first")
        n = self.num_envs
        red = self._check_red(actions)
        blue = check_blue_actions(self.blue_policy.act(self._blue_seen), n)
        rewards, terminated, truncated = self._advance(blue, red)
        return self._seen_red_obs(), rewards, terminated, truncated, self._info()

    def _check_red(self, actions) -> np.ndarray:
        """Red's N actions in the kernel's form (float64 turns or int64 indices), or an
        ActionError (a ValueError; a TypeError too for the wrong dtype) naming the first
        offending game. The games that ended last step restart whatever their action, so
        theirs is not checked."""
        return check_red_actions(actions, self.num_envs, self.config, live=~self._prev_done)
