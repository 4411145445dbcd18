"""The greedy-shooter engagement as a PettingZoo ParallelEnv: ``blue_0`` against ``red_0``.

A thin view over :mod:`gs_marl.kernel`: this module checks actions and start poses, keeps
one game's arrays and turns the kernel's outcome codes into PettingZoo's dicts. The rules
(docs/rules.md) live in the kernel only.

Module functions, as in PettingZoo's own environment modules::

    from gs_marl.envs import parallel
    par = parallel.parallel_env(preset="paper", red_speed=0.12)   # ParallelEnv
    aec = parallel.env(max_cycles=50)                             # AEC, order-enforced
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle, seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from gs_marl import kernel, render, suites
from gs_marl.actions import NUM_BLUE_ACTIONS, blue_action, red_action, red_turn
from gs_marl.config import EngagementConfig, make_config
from gs_marl.kernel import Outcome

BLUE, RED = "blue_0", "red_0"
AGENTS = (BLUE, RED)
TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------- shared helpers
def resolve_config(
    preset: str | EngagementConfig, max_cycles: int | None, overrides: dict[str, Any]
) -> EngagementConfig:
    """``make_config(preset, **overrides)``, with PettingZoo's ``max_cycles`` as an alias of
    ``max_steps`` (``pettingzoo.test.max_cycles_test`` passes it)."""
    if max_cycles is not None:
        if "max_steps" in overrides and overrides["max_steps"] != max_cycles:
            raise ValueError(
                f"max_cycles={max_cycles!r} and max_steps={overrides['max_steps']!r}"
                " disagree: max_cycles is an alias of max_steps, give one"
            )
        overrides = {**overrides, "max_steps": max_cycles}
    return make_config(preset, **overrides)


def observation_space(config: EngagementConfig) -> spaces.Box:
    """One side's paper-form observation: ``(x_rel, y_rel, heading_rel)``, float64."""
    p = config.position_bound
    return spaces.Box(low=np.array([-p, -p, 0.0]), high=np.array([p, p, TWO_PI]), dtype=np.float64)


def state_space(config: EngagementConfig) -> spaces.Box:
    """The world 6-vector ``(xb, yb, hb, xr, yr, hr)``.

    Starts lie within ``position_bound`` of the origin in each coordinate and each aircraft
    moves at most ``max_steps`` times its top speed, so ``2 * position_bound`` bounds every
    reachable coordinate."""
    p = 2.0 * config.position_bound
    low = np.array([-p, -p, 0.0, -p, -p, 0.0])
    high = np.array([p, p, TWO_PI, p, p, TWO_PI])
    return spaces.Box(low=low, high=high, dtype=np.float64)


def red_action_space(config: EngagementConfig) -> spaces.Space:
    """``Box(-R, R, (1,))`` for red's continuous turn, ``Discrete(K)`` / ``Discrete(10)`` for
    the discrete forms (docs/rules.md, "Red's action")."""
    count = config.red_action_count
    if count is not None:
        return spaces.Discrete(count)
    limit = config.red_turn_limit
    return spaces.Box(low=-limit, high=limit, shape=(1,), dtype=np.float64)


def start_states(options: Any, config: EngagementConfig, n: int = 1) -> np.ndarray | None:
    """The exact start given by reset options ``{"blue": (x, y, h), "red": (x, y, h)}``.

    Returns (n, 6) world states, or None when the options name no start (other keys are
    ignored). With ``n > 1`` each pose may also be an (n, 3) array. Headings are taken
    modulo 2*pi. A ValueError names the field for a malformed pose, a non-finite value, a
    coordinate beyond ``position_bound``, a separation beyond ``max_start_separation`` or a
    start where someone can already fire (there is no silent redraw).
    """
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(f"reset options must be a dict or None, got {options!r}")
    given = [k for k in ("blue", "red") if k in options]
    if not given:
        return None
    if len(given) == 1:
        raise ValueError(
            f"reset options give {given[0]!r} but not "
            f"{'red' if given[0] == 'blue' else 'blue'!r}: give both start poses"
        )
    poses = []
    for side in ("blue", "red"):
        raw = options[side]
        try:
            pose = np.array(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"options[{side!r}] must be (x, y, heading) numbers, got {raw!r}") from None
        if pose.shape == (3,):
            pose = np.broadcast_to(pose, (n, 3))
        elif pose.shape != (n, 3):
            want = "(3,)" if n == 1 else f"(3,) or ({n}, 3)"
            raise ValueError(
                f"options[{side!r}] must have shape {want} (x, y, heading), got shape {pose.shape}: {raw!r}"
            )
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"options[{side!r}] must be finite numbers, got {raw!r}")
        bound = config.position_bound
        if np.any(np.abs(pose[:, :2]) > bound):
            raise ValueError(f"options[{side!r}]: a coordinate is beyond position_bound {bound!r}: {raw!r}")
        poses.append(pose)
    state = np.ascontiguousarray(np.concatenate(poses, axis=1))
    state[:, 2] %= TWO_PI
    state[:, 5] %= TWO_PI
    sep = np.hypot(state[:, 0] - state[:, 3], state[:, 1] - state[:, 4])
    far = np.flatnonzero(sep > config.max_start_separation)
    if far.size:
        i = int(far[0])
        raise ValueError(
            f"start {'' if n == 1 else f'{i} '}separation {sep[i]!r} is beyond "
            f"max_start_separation {config.max_start_separation!r}"
        )
    bf, rf = kernel.can_fire(state, config)
    firing = np.flatnonzero(bf | rf)
    if firing.size:
        i = int(firing[0])
        who = " and ".join(s for s, f in (("red", rf[i]), ("blue", bf[i])) if f)
        raise ValueError(
            f"start {'' if n == 1 else f'{i} '}is a firing state ({who} can already "
            f"fire): {state[i].tolist()}"
        )
    return state


def reward_table(config: EngagementConfig) -> dict[int, tuple[float, float]]:
    """(blue, red) reward for each outcome code (docs/rules.md, "Rewards")."""
    loss = -1.0 if config.reward_scheme == "zero_sum" else 0.0
    return {
        Outcome.NONE: (0.0, 0.0),
        Outcome.BLUE_WIN: (1.0, loss),
        Outcome.RED_WIN: (loss, 1.0),
        Outcome.DRAW: (0.0, 0.0),
        Outcome.TIE: (0.0, 0.0),
    }


class Game:
    """One engagement's arrays, advanced in place by the kernel (shared by the envs)."""

    __slots__ = (
        "config",
        "state",
        "t",
        "outcome",
        "actions",
        "red_turns",
        "blue_obs",
        "red_obs",
        "blue_row",
        "red_row",
        "started",
    )

    def __init__(self, config: EngagementConfig) -> None:
        self.config = config
        self.state = np.zeros((1, 6), np.float64)
        self.t = np.zeros(1, np.int64)
        self.outcome = np.zeros(1, np.int8)
        self.actions = np.zeros(1, np.int64)
        self.red_turns = np.zeros(1, np.float64)
        self.blue_obs = np.zeros((1, 3), np.float64)
        self.red_obs = np.zeros((1, 3), np.float64)
        self.blue_row = self.blue_obs[0]  # views: the per-step copies skip the indexing
        self.red_row = self.red_obs[0]
        self.started = False

    def start(self, state: np.ndarray) -> None:
        self.state[:] = state
        self.t[0] = 0
        self.outcome[0] = Outcome.NONE
        blue_obs, red_obs = kernel.observe(self.state)
        self.blue_obs[:] = blue_obs
        self.red_obs[:] = red_obs
        self.started = True

    def advance(self, action: int, turn: float | None) -> int:
        """One step; ``turn`` is red's action (a turn, or an index as a float under a discrete
        form); None lets the kernel play red's greedy shooter. Returns the outcome."""
        self.actions[0] = action
        if turn is None:
            kernel.step_actions_inplace(
                self.state, self.t, self.outcome, self.actions, self.config, None, self.blue_obs, self.red_obs
            )
        else:
            self.red_turns[0] = turn
            kernel.step_actions_inplace(
                self.state,
                self.t,
                self.outcome,
                self.actions,
                self.config,
                self.red_turns,
                self.blue_obs,
                self.red_obs,
            )
        return self.outcome.item()

    @property
    def done(self) -> bool:
        return self.outcome[0] != Outcome.NONE


# --------------------------------------------------------------------- the env
class GreedyShooterParallelEnv(ParallelEnv, EzPickle):
    """The 2-D greedy-shooter engagement, both sides agents (Anderson & Senapathy, 2019).

    ## Description

    Two aircraft fly in the plane at constant altitude. ``blue_0`` (the paper's learner)
    chooses a turn and a speed each step; ``red_0`` turns by a continuous amount (in the
    paper it is the scripted greedy shooter, which :class:`~gs_marl.policies.GreedyShooter`
    plays). Both move at once from the same pre-step poses; then whoever has the other inside
    its targeting sector (closer than ``targeting_range`` and within
    ``targeting_half_angle`` of its heading) can fire. The step, exactly: docs/rules.md,
    "One time step".

    ## Action Space

    ``blue_0``: ``Discrete(10)``. Action ``a`` turns by ``(a % 5 - 2) * blue_turn_step`` and
    flies at ``blue_speeds[a // 5]``: 0-4 slow, 5-9 fast; 2 is "slow, straight", 7 "fast,
    straight" (docs/rules.md, "Blue's actions").

    ``red_0``: ``Box(-R, R, shape=(1,), float64)`` with ``R = red_turn_limit``: the turn, used
    unrounded (docs/rules.md, "Red's action"). Under ``red_actions="discrete"`` it is
    ``Discrete(red_turn_count)`` (index k turns by ``linspace(-R, R, K)[k]``), under
    ``red_actions="blue"`` ``Discrete(10)`` with blue's mapping. Out-of-range, NaN or
    wrong-typed actions (a float or bool for a discrete form) raise before the state changes.

    ## Observation Space

    Each agent sees its own pose in the other's frame (the paper form of docs/rules.md,
    "Observations"), a float64 ``(3,)``:

    | Num | Observation                                  | Min              | Max             |
    |-----|----------------------------------------------|------------------|-----------------|
    | 0   | x of own position in the opponent's frame    | -position_bound  | position_bound  |
    | 1   | y of own position in the opponent's frame    | -position_bound  | position_bound  |
    | 2   | own heading minus opponent's, mod 2*pi (rad) | 0                | 2*pi            |

    ``blue_0`` gets blue's pose in red's frame, ``red_0`` the mirror. With
    ``obs_noise_position`` / ``obs_noise_heading`` each observation carries Gaussian noise
    drawn from ``np_random`` (x and y clipped to the bound, the heading taken mod 2*pi);
    ``state()`` and the rules stay true. ``position_bound`` is
    ``max_start_separation + max_steps * (max(blue_speeds) + red_speed)`` (25 m in both
    presets). ``state()`` is the world 6-vector ``(xb, yb, hb, xr, yr, hr)`` in
    ``state_space`` (coordinates within ``2 * position_bound``, headings in [0, 2*pi]).

    ## Rewards

    Terminal only (docs/rules.md, "Rewards"). ``reward_scheme="paper"`` (default): the winner
    gets 1, otherwise 0 (a draw gives both 0). ``"zero_sum"``: winner +1, loser -1, draw 0.

    ## Starting State

    Without options, the paper's training distribution (docs/rules.md, "Training starts")
    from the env's seeded generator (:func:`gs_marl.suites.training_starts`): red at the
    origin with a uniform heading, blue at N(0, start_std^2) in x and y with a uniform
    heading, redrawn while someone can fire.
    ``reset(options={"blue": (x, y, h), "red": (x, y, h)})`` sets an exact start; a firing
    start, a NaN, a wrong length, a coordinate beyond ``position_bound`` or a separation
    beyond ``max_start_separation`` raises ``ValueError`` (no silent redraw). Other option
    keys are ignored.

    ## Episode End

    Checked after each step on the new poses, in this order (docs/rules.md, "One time step"):

    1. Termination: red can fire (red wins, including when both can fire; under
       ``ties="draw"`` both able to fire is a tie, ``Outcome.TIE``, 0 to both).
    2. Termination: blue can fire (blue wins).
    3. Truncation: ``max_steps`` steps played without a win (a draw).

    Both agents leave ``agents`` on the step that ends the game. ``infos[agent]`` is
    ``{"outcome": int(gs_marl.Outcome), "step": steps played}`` (0 none, 1 blue win, 2 red
    win, 3 draw, 4 tie). Stepping after the end raises ``RuntimeError``.

    ## Arguments

    ```python
    >>> import gs_marl
    >>> env = gs_marl.parallel_env(preset="reference", render_mode=None, red_speed=0.12)
    >>> obs, infos = env.reset(seed=0, options={"blue": (0.5, 0.0, 0.0), "red": (0.0, 0.0, 0.0)})

    ```

    | Parameter     | Type                       | Default       | Description                                        |
    |---------------|----------------------------|---------------|----------------------------------------------------|
    | `preset`      | str or `EngagementConfig`  | `"reference"` | `"reference"` (companion code) or `"paper"` (Table 1); docs/rules.md, "Presets" |
    | `render_mode` | str or None                | None          | `"rgb_array"` (uint8 frame) or `"human"` (window)  |
    | `max_cycles`  | int or None                | None          | alias of `max_steps` (PettingZoo's name)           |
    | `**overrides` | any `EngagementConfig` field | -           | e.g. `red_speed=0.12`, `max_steps=200`, `reward_scheme="zero_sum"` |

    ## Version History

    * v0: initial release (``greedy_shooter_v0``; Gymnasium id ``gs_marl/GreedyShooter-v0``).
    """

    metadata = {
        "name": "greedy_shooter_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        preset: str | EngagementConfig = "reference",
        render_mode: str | None = None,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        EzPickle.__init__(self, preset=preset, render_mode=render_mode, max_cycles=max_cycles, **overrides)
        self.config = resolve_config(preset, max_cycles, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.observation_spaces = {a: observation_space(self.config) for a in AGENTS}
        self.action_spaces = {BLUE: spaces.Discrete(NUM_BLUE_ACTIONS), RED: red_action_space(self.config)}
        self.state_space = state_space(self.config)
        self._game = Game(self.config)
        self._rewards = reward_table(self.config)
        self._red_limit = self.config.red_turn_limit
        self._red_discrete = self.config.red_action_count is not None
        self._noisy = self.config.observation_noise
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._trail: list[np.ndarray] = []
        self._viewer = None
        self._frames = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    @property
    def np_random(self) -> np.random.Generator:
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        start = start_states(options, self.config)  # raises before anything changes
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        if start is None:
            start = suites.training_starts(self.np_random, 1, self.config)
        game = self._game
        game.start(start)
        self.agents = list(AGENTS)
        if self.render_mode is not None:
            self._trail = [game.state[0].copy()]
        infos = {BLUE: {"outcome": 0, "step": 0}, RED: {"outcome": 0, "step": 0}}
        obs = self._observations()
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def check_actions(self, actions: Any) -> tuple[int, float]:
        """Blue's action and red's turn from an actions dict, or a clear error (state untouched)."""
        if not self.agents:
            if not self._game.started:
                raise RuntimeError("step() called before reset(): call reset() first")
            raise RuntimeError(
                "step() called after the episode ended (agents is empty): call reset() to start a new episode"
            )
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict {{agent: action}}, got {actions!r}")
        try:
            a = actions[BLUE]
        except KeyError:
            raise ValueError(
                f"actions has no entry for agent {BLUE!r} (got keys {sorted(map(str, actions))})"
            ) from None
        try:
            r = actions[RED]
        except KeyError:
            raise ValueError(
                f"actions has no entry for agent {RED!r} (got keys {sorted(map(str, actions))})"
            ) from None
        if len(actions) != 2:
            extra = sorted(str(k) for k in actions if k not in AGENTS)
            raise ValueError(f"actions has entries for unknown agents {extra} (agents are {list(AGENTS)})")
        if self._red_discrete:
            return blue_action(a, BLUE), red_action(r, self.config, RED)
        return blue_action(a, BLUE), red_turn(r, self._red_limit, RED)

    def _observations(self) -> dict[str, np.ndarray]:
        game = self._game
        if self._noisy:
            blue_seen, red_seen = kernel.noisy_observations(
                game.blue_obs, game.red_obs, self.config, self.np_random
            )
            return {BLUE: blue_seen[0], RED: red_seen[0]}
        return {BLUE: game.blue_row.copy(), RED: game.red_row.copy()}

    def step(self, actions: dict):
        a, r = self.check_actions(actions)
        game = self._game
        outcome = game.advance(a, r)
        step = game.t.item()
        if self._noisy:
            obs = self._observations()
        else:
            obs = {BLUE: game.blue_row.copy(), RED: game.red_row.copy()}
        infos = {BLUE: {"outcome": outcome, "step": step}, RED: {"outcome": outcome, "step": step}}
        if outcome == 0:
            rewards = {BLUE: 0.0, RED: 0.0}
            terminations = {BLUE: False, RED: False}
            truncations = {BLUE: False, RED: False}
        else:
            rb, rr = self._rewards[outcome]
            rewards = {BLUE: rb, RED: rr}
            won = outcome != Outcome.DRAW
            terminations = {BLUE: won, RED: won}
            truncations = {BLUE: not won, RED: not won}
            self.agents = []
        if self.render_mode is not None:
            self._trail.append(game.state[0].copy())
            if self.render_mode == "human":
                self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self._game.state[0].copy()

    @property
    def outcome(self) -> Outcome:
        """The current game's outcome (NONE while it plays on)."""
        return Outcome(int(self._game.outcome[0]))

    @property
    def steps(self) -> int:
        """Steps played in the current game."""
        return int(self._game.t[0])

    def render(self, mode: str | None = None):
        """A frame of the game so far. ``mode`` overrides ``render_mode`` (RLlib passes it)."""
        mode = mode or self.render_mode
        if mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode: pass "
                "render_mode='rgb_array' or 'human' to the constructor"
            )
            return None
        if mode not in self.metadata["render_modes"]:
            raise ValueError(f"render mode must be one of {self.metadata['render_modes']}, got {mode!r}")

        trail = np.array(self._trail) if self._trail else self._game.state.copy()
        if mode == "rgb_array":
            if self._frames is None:
                self._frames = render.FrameRenderer()
            return self._frames.frame(trail, self.config, step=self.steps, outcome=int(self.outcome))
        if self._viewer is None:
            self._viewer = render.Viewer(fps=self.metadata["render_fps"])
        self._viewer.show(trail, self.config, step=self.steps, outcome=self.outcome)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


# --------------------------------------------------------------------- module functions
def parallel_env(
    preset: str | EngagementConfig = "reference",
    render_mode: str | None = None,
    max_cycles: int | None = None,
    **overrides: Any,
) -> GreedyShooterParallelEnv:
    """The ParallelEnv; every argument is documented on :class:`GreedyShooterParallelEnv`."""
    return GreedyShooterParallelEnv(
        preset=preset, render_mode=render_mode, max_cycles=max_cycles, **overrides
    )


def raw_env(
    preset: str | EngagementConfig = "reference",
    render_mode: str | None = None,
    max_cycles: int | None = None,
    **overrides: Any,
):
    """The AEC form without PettingZoo's order-enforcing wrapper."""
    return parallel_to_aec_wrapper(parallel_env(preset, render_mode, max_cycles, **overrides))


def env(
    preset: str | EngagementConfig = "reference",
    render_mode: str | None = None,
    max_cycles: int | None = None,
    **overrides: Any,
):
    """The AEC form (``parallel_to_aec``): blue then red act each cycle."""
    return parallel_to_aec(parallel_env(preset, render_mode, max_cycles, **overrides))
