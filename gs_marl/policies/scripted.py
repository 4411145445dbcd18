"""Scripted policies: the greedy shooter (pure pursuit) and a seeded random policy."""

from __future__ import annotations

import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config
from gs_marl.policies.base import check_side


def _config(config, preset, overrides) -> EngagementConfig:
    if config is not None:
        if overrides:
            raise ValueError("give either config= or preset overrides, not both")
        return config
    return make_config(preset, **overrides)


class GreedyShooter:
    """Pure pursuit: turn toward the opponent as far as one's turn limit allows.

    Red (the greedy shooter of docs/rules.md, "One time step"): turn
    ``clip(wrap(bearing - heading), -R, +R)``, clockwise at an exact reversal; under a
    discrete ``red_actions`` form, the action of red's set whose turn is nearest that one
    (ties to the lower turn; blue's fast actions under ``"blue"``), as int64 indices. Computed
    by ``gs_marl.kernel.greedy_red_actions``, the rule of the kernel's built-in greedy red.
    Blue: the same rule with blue's limit ``2 * blue_turn_step``, snapped to the nearest of
    blue's five turns (numpy's round-half-to-even on ties), at ``speed`` ``"fast"`` or ``"slow"``.
    Computed from the side's own paper-form observation by ``gs_marl.kernel.pursuit_turn``.
    """

    def __init__(
        self,
        side: str = "red",
        config: EngagementConfig | None = None,
        preset: str = "reference",
        speed: str = "fast",
        **overrides,
    ) -> None:
        self.side = check_side(side)
        self.config = _config(config, preset, overrides)
        if speed not in ("slow", "fast"):
            raise ValueError(f"speed must be 'slow' or 'fast', got {speed!r}")
        self.speed = speed

    def act(self, obs: np.ndarray) -> np.ndarray:
        cfg = self.config
        if self.side == "red":
            return kernel.greedy_red_actions(obs, cfg)
        turn = kernel.pursuit_turn(obs, 2 * cfg.blue_turn_step)
        steps = np.round(turn / cfg.blue_turn_step) if cfg.blue_turn_step > 0 else 0 * turn
        index = np.clip(steps, -2, 2).astype(np.int64) + 2
        return index + (5 if self.speed == "fast" else 0)

    def reset(self) -> None:
        pass

    def __repr__(self) -> str:
        return f"GreedyShooter(side={self.side!r}, config={self.config.name!r})"


class RandomPolicy:
    """Uniform random actions from a seeded generator; ``reset()`` restarts the stream.

    Red's are turns in [-R, R], or indices under a discrete ``red_actions`` form."""

    def __init__(
        self,
        side: str = "blue",
        seed: int = 0,
        config: EngagementConfig | None = None,
        preset: str = "reference",
        **overrides,
    ) -> None:
        self.side = check_side(side)
        self.config = _config(config, preset, overrides)
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        n = np.asarray(obs).reshape(-1, 3).shape[0]
        if self.side == "blue":
            return self.rng.integers(0, 10, size=n, dtype=np.int64)
        count = self.config.red_action_count
        if count is not None:
            return self.rng.integers(0, count, size=n, dtype=np.int64)
        limit = self.config.red_turn_limit
        return self.rng.uniform(-limit, limit, size=n)

    def __repr__(self) -> str:
        return f"RandomPolicy(side={self.side!r}, seed={self.seed})"


class Straight:
    """Blue flying straight at its slow speed (action 1): a fixed policy that warms the kernel
    up (compiles it, or loads it from numba's cache) before a sandbox isolates itself."""

    side = "blue"

    def act(self, obs):
        return np.full(np.asarray(obs).shape[0], 1, np.int64)
