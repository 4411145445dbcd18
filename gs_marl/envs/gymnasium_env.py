"""The engagement as a single-agent Gymnasium env: blue against a scripted red.

Registered as ``gs_marl/GreedyShooter-v0`` when :mod:`gs_marl` is imported::

    import gymnasium as gym
    import gs_marl  # noqa: F401  (registers the id; or use "gs_marl:gs_marl/GreedyShooter-v0")
    env = gym.make("gs_marl/GreedyShooter-v0", preset="paper")
    envs = gym.make_vec("gs_marl/GreedyShooter-v0", num_envs=1024,
                        vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gs_marl import kernel, render, suites
from gs_marl.actions import NUM_BLUE_ACTIONS, blue_action, check_red_actions
from gs_marl.config import EngagementConfig
from gs_marl.envs.parallel import (
    Game,
    observation_space,
    resolve_config,
    reward_table,
    start_states,
    state_space,
)
from gs_marl.kernel import Outcome
from gs_marl.policies.base import as_policy, reset_policy
from gs_marl.policies.scripted import GreedyShooter

_BLUE_WIN, _RED_WIN, _DRAW = int(Outcome.BLUE_WIN), int(Outcome.RED_WIN), int(Outcome.DRAW)
_TIE = int(Outcome.TIE)


class SingleGameEnv(gym.Env):
    """What the one-game envs (blue's :class:`GreedyShooterEnv`, red's
    ``gs_marl.envs.red.GreedyShooterRedEnv``) share: the world state and the drawing of the
    game kept in ``self._game``, with the poses so far in ``self._trail``, and the reset
    (a start, the scripted side's policy ``self.opponent`` reset)."""

    def _setup(self, preset, render_mode, max_cycles, overrides) -> None:
        """What both constructors do first: the configuration, the render mode, the spaces
        of the observations and the state, an idle game and nothing drawn yet."""
        self.config = resolve_config(preset, max_cycles, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.observation_space = observation_space(self.config)
        self.state_space = state_space(self.config)
        self._game = Game(self.config)
        self._trail: list[np.ndarray] = []
        self._viewer = None
        self._frames = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        start = start_states(options, self.config)  # raises before anything changes
        super().reset(seed=seed)
        if start is None:
            start = suites.training_starts(self.np_random, 1, self.config)
        self._game.start(start)
        reset_policy(self.opponent)
        if self.render_mode is not None:
            self._trail = [self._game.state[0].copy()]
            if self.render_mode == "human":
                self.render()
        return self._observe(), {"outcome": 0, "step": 0}

    def state(self) -> np.ndarray:
        """The world 6-vector ``(xb, yb, hb, xr, yr, hr)``."""
        return self._game.state[0].copy()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode: pass render_mode='rgb_array' or 'human' to gym.make"
            )
            return None

        trail = np.array(self._trail) if self._trail else self._game.state.copy()
        kwargs = dict(step=int(self._game.t[0]), outcome=int(self._game.outcome[0]))
        if self.render_mode == "rgb_array":
            if self._frames is None:
                self._frames = render.FrameRenderer()
            return self._frames.frame(trail, self.config, **kwargs)
        if self._viewer is None:
            self._viewer = render.Viewer(fps=self.metadata["render_fps"])
        self._viewer.show(trail, self.config, **kwargs)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


class GreedyShooterEnv(SingleGameEnv):
    """Blue (the learner) against a scripted red in the 2-D greedy-shooter engagement.

    ## Description

    The paper's training env (Anderson & Senapathy, 2019). The agent flies blue; red is the
    greedy shooter (pure pursuit, turning toward blue by at most ``red_turn_limit`` a step)
    unless another red policy is given. Both move at once from the same pre-step poses;
    whoever then has the other closer than ``targeting_range`` and within
    ``targeting_half_angle`` of its heading can fire. The step, exactly: docs/rules.md,
    "One time step". It is a view of :class:`gs_marl.envs.parallel.GreedyShooterParallelEnv`
    with red played for you: same spaces, starts, outcomes and arguments.

    ## Action Space

    ``Discrete(10)``: action ``a`` turns by ``(a % 5 - 2) * blue_turn_step`` at speed
    ``blue_speeds[a // 5]`` (0-4 slow, 5-9 fast; 2 "slow, straight", 7 "fast, straight"; see
    docs/rules.md, "Blue's actions").

    ## Observation Space

    Blue's pose in red's frame (the paper form of docs/rules.md, "Observations"), float64
    ``(3,)``:

    | Num | Observation                              | Min             | Max            |
    |-----|------------------------------------------|-----------------|----------------|
    | 0   | blue's x in red's frame (m)              | -position_bound | position_bound |
    | 1   | blue's y in red's frame (m)              | -position_bound | position_bound |
    | 2   | blue's heading minus red's, mod 2*pi     | 0               | 2*pi           |

    ``position_bound = max_start_separation + max_steps * (max(blue_speeds) + red_speed)``.
    Under observation noise (``obs_noise_position``, ``obs_noise_heading``) blue's and red's
    observations get Gaussian noise from ``np_random`` (x and y clipped to the bound, the
    heading mod 2*pi); red's policy, the greedy shooter included, acts on red's noisy one,
    while the rules step the true state. The world 6-vector ``(xb, yb, hb, xr, yr, hr)`` is
    ``env.unwrapped.state()``.

    ## Rewards

    Terminal only: 1 when blue wins, else 0 (``reward_scheme="paper"``); with
    ``reward_scheme="zero_sum"``, +1 / -1 / 0 for a win / loss / draw (docs/rules.md,
    "Rewards").

    ## Starting State

    The paper's training distribution from the env's seeded generator (docs/rules.md,
    "Training starts": red at the origin, uniform heading; blue at N(0, start_std^2) in x and
    y, uniform heading; firing starts redrawn), or exactly
    ``options={"blue": (x, y, h), "red": (x, y, h)}`` (a firing or malformed start raises
    ``ValueError``).

    ## Episode End

    In this order, after each step (docs/rules.md, "One time step"):

    1. Termination: red can fire (red wins; also when both can, except under ``ties="draw"``:
       a tie, reward 0).
    2. Termination: blue can fire (blue wins).
    3. Truncation: ``max_steps`` (100) steps without a win (a draw).

    ``info`` is ``{"outcome": int(gs_marl.Outcome), "step": steps played}``.

    ## Arguments

    ```python
    >>> import gymnasium as gym, gs_marl
    >>> env = gym.make("gs_marl/GreedyShooter-v0", preset="paper", red_speed=0.12)

    ```

    | Parameter     | Type                        | Default       | Description                                         |
    |---------------|-----------------------------|---------------|-----------------------------------------------------|
    | `preset`      | str or `EngagementConfig`   | `"reference"` | `"reference"` (companion code) or `"paper"` (Table 1); docs/rules.md, "Presets" |
    | `render_mode` | str or None                 | None          | `"rgb_array"` or `"human"`                          |
    | `red_policy`  | red policy or None          | None          | any red policy of the `gs_marl.policies` protocol, acting in red's action form (`red_actions`); None is `GreedyShooter("red")` computed inside the kernel |
    | `max_cycles`  | int or None                 | None          | alias of `max_steps` (PettingZoo's name)            |
    | `**overrides` | any `EngagementConfig` field | -            | e.g. `max_steps=200`, `reward_scheme="zero_sum"`    |

    ## Vectorized environment

    ``gym.make_vec("gs_marl/GreedyShooter-v0", num_envs=N, vectorization_mode="vector_entry_point")``
    gives :class:`gs_marl.envs.vector.GreedyShooterVectorEnv`, N games in one kernel call.

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        preset: str | EngagementConfig = "reference",
        render_mode: str | None = None,
        red_policy: Any = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        self._setup(preset, render_mode, max_cycles, overrides)
        self.action_space = spaces.Discrete(NUM_BLUE_ACTIONS)
        # red_policy=None is the greedy shooter, computed inside the kernel's fused step
        # (the same pursuit rule GreedyShooter.act calls, bit for bit).
        # (Under observation noise red acts on its noisy observation: GreedyShooter.act.)
        self._noisy = self.config.observation_noise
        self._fused_red = red_policy is None and not self._noisy
        self.red_policy = (
            GreedyShooter("red", config=self.config) if red_policy is None else as_policy(red_policy, "red")
        )
        self._blue_rewards = {o: r[0] for o, r in reward_table(self.config).items()}

    @property
    def opponent(self):
        return self.red_policy

    def _observe(self) -> np.ndarray:
        """Blue's observation to return; under noise also keeps red's noisy one for red."""
        game = self._game
        if not self._noisy:
            return game.blue_row.copy()
        blue_seen, self._red_seen = kernel.noisy_observations(
            game.blue_obs, game.red_obs, self.config, self.np_random
        )
        return blue_seen[0]

    def step(self, action):
        game = self._game
        if not game.started:
            raise RuntimeError("step() called before reset(): call reset() first")
        if game.done:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        a = blue_action(action, "action")
        if self._fused_red:
            outcome = game.advance(a, None)
        else:
            seen = self._red_seen if self._noisy else game.red_obs.copy()
            move = check_red_actions(self.red_policy.act(seen), 1, self.config)
            outcome = game.advance(a, float(move[0]))
        if self.render_mode is not None:
            self._trail.append(game.state[0].copy())
            if self.render_mode == "human":
                self.render()
        obs = self._observe() if self._noisy else game.blue_row.copy()
        return (
            obs,
            self._blue_rewards[outcome],
            outcome == _BLUE_WIN or outcome == _RED_WIN or outcome == _TIE,
            outcome == _DRAW,
            {"outcome": outcome, "step": game.t.item()},
        )
