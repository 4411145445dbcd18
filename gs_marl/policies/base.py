"""The policy protocol every env wrapper, evaluator and the leaderboard use.

A policy plays one side (``"blue"`` or ``"red"``) of N games at once::

    class MyPolicy:
        side = "blue"                      # optional; "blue" is assumed
        def act(self, obs):                # obs: float64 array (N, 3), paper-form
            return actions                 # blue: int array (N,) in 0..9
                                           # red:  float64 array (N,) of turns in [-R, +R],
                                           #       or int indices under a discrete
                                           #       red_actions form (docs/rules.md,
                                           #       "Red's action")
        def reset(self):                   # optional: called before each batch of games
            ...

``obs[i]`` is that side's own pose in the opponent's frame (``gs_marl.kernel.observe``). The
N games of one batch start together and ``act`` sees all N every step, also those already
decided (their actions are ignored), so a stateful policy can index games by row. A policy
must be deterministic given its ``reset()``: the leaderboard plays every suite twice and
compares trajectories.

A plain callable taking one observation (3,) and returning one action is accepted too:
:func:`as_policy` wraps it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gs_marl.actions import blue_action, red_element

SIDES = ("blue", "red")


@runtime_checkable
class Policy(Protocol):
    """Batched policy: ``act(obs[N, 3]) -> actions[N]``; optional ``reset()`` and ``side``."""

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class PerObservationPolicy:
    """Wraps a callable ``fn(obs[3]) -> action`` into the batched protocol.

    Each return value is checked like one element of an ``act()`` array (:func:`blue_action`,
    :func:`red_element`), never cast: ``2.7`` is an :class:`ActionError` naming the game and
    the value, not action 2."""

    def __init__(self, fn: Callable[[np.ndarray], Any], side: str = "blue") -> None:
        self.fn = fn
        self.side = check_side(side)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, 3)
        if self.side == "blue":
            return np.array([blue_action(self.fn(o), "blue", i) for i, o in enumerate(obs)], dtype=np.int64)
        values = [red_element(self.fn(o), i) for i, o in enumerate(obs)]
        integral = all(isinstance(v, int) for v in values)
        return np.array(values, dtype=np.int64 if integral else np.float64)

    def reset(self) -> None:
        reset = getattr(self.fn, "reset", None)
        if callable(reset):
            reset()

    def __repr__(self) -> str:
        return f"PerObservationPolicy({self.fn!r}, side={self.side!r})"


def as_policy(obj: Any, side: str | None = None) -> Any:
    """``obj`` if it has ``act``, else a per-observation callable wrapped as a policy."""
    if callable(getattr(obj, "act", None)):
        if side is not None and getattr(obj, "side", side) != side:
            raise ValueError(f"policy plays side {obj.side!r}, but side {side!r} was asked for")
        return obj
    if callable(obj):
        return PerObservationPolicy(obj, side or "blue")
    raise TypeError(f"not a policy: {obj!r} has no act() method and is not callable")


def policy_side(policy: Any) -> str:
    return check_side(getattr(policy, "side", "blue"))


def reset_policy(policy: Any) -> None:
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()


def check_side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return side
