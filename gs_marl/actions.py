"""The action contract of each side, scalar and batched, written once.

Blue's actions are integers in ``0..NUM_BLUE_ACTIONS - 1`` (docs/rules.md, "Blue's actions");
red's are turns in ``[-red_turn_limit, red_turn_limit]`` or, under a discrete form, integer
indices (docs/rules.md, "Red's action"). The envs, :func:`gs_marl.rollout.play` and the
sandbox's guards all check actions here; nothing is cast.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gs_marl.config import EngagementConfig

#: Blue's action set: indices 0..9 (kernel.blue_controls maps each to a turn and a speed).
NUM_BLUE_ACTIONS = 10


class ActionError(ValueError):
    """An action outside its side's contract. ``game`` is the row of the batch that returned
    it (None when the whole array is wrong), ``value`` the offending value."""

    def __init__(self, message: str, game: int | None = None, value: Any = None) -> None:
        super().__init__(message)
        self.game = game
        self.value = value


def blue_action(value: Any, game: int | None = None) -> int:
    """One blue action, strictly: an integer (Python or NumPy, not bool) in 0..9. A float,
    even ``7.0``, a bool, NaN or anything else is an :class:`ActionError`; nothing is cast."""
    v = _scalar(value)
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise ActionError(
            f"returned {value!r} ({type(value).__name__}); blue's actions must be integers in 0..9",
            game,
            value,
        )
    if not 0 <= int(v) <= 9:
        raise ActionError(f"returned action {int(v)!r}, outside 0..9", game, value)
    return int(v)


def red_action(value: Any, game: int | None = None) -> int | float:
    """One red action, strictly typed: a real number (a turn) or an integer (an index under a
    discrete ``red_actions`` form); a bool, NaN, infinity or anything else is an
    :class:`ActionError`. The range is the configuration's, checked by
    :func:`check_red_actions`."""
    v = _scalar(value)
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ActionError(
            f"returned {value!r} ({type(value).__name__}); red's actions must be "
            "real turns or integer indices",
            game,
            value,
        )
    if isinstance(v, (float, np.floating)) and not np.isfinite(v):
        raise ActionError(f"returned {float(v)!r}, not a finite action", game, value)
    return v.item() if isinstance(v, np.generic) else v


def _scalar(value: Any) -> Any:
    """A NumPy 0-d or one-element array as its element; anything else unchanged."""
    if isinstance(value, np.ndarray) and value.size == 1:
        return value.reshape(-1)[0]
    return value


def check_blue_actions(actions, n: int) -> np.ndarray:
    """Blue's actions as int64 (n,), or an :class:`ActionError` (a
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


# --------------------------------------------------------------------------- what act() returned
def returned_blue(out: Any, n: int) -> np.ndarray:
    """What a blue ``act()`` returned for ``n`` observations, strictly (the sandbox's guard: no
    reshaping, no casting): int64 ``(n,)``, or an :class:`ActionError` saying what it returned
    (``"returned action 10, outside 0..9"``) and, where one game is to blame, which."""
    a = _returned_array(out, n)
    if a.dtype.kind == "f":
        nan = np.flatnonzero(~np.isfinite(a))
        if nan.size:
            i = int(nan[0])
            raise ActionError(f"returned {a[i].item()!r}, not a finite action", i, a[i].item())
    if a.dtype.kind not in "iu":
        first = 0
        if a.dtype.kind == "f":
            fractional = np.flatnonzero(a != np.round(a))
            first = int(fractional[0]) if fractional.size else 0
        value = a[first].item() if a.size else None
        raise ActionError(
            f"returned dtype {a.dtype} (first value {value!r}); blue's actions must be integers in 0..9",
            first if a.size else None,
            value,
        )
    bad = np.flatnonzero((a < 0) | (a >= NUM_BLUE_ACTIONS))
    if bad.size:
        i = int(bad[0])
        raise ActionError(f"returned action {a[i].item()!r}, outside 0..9", i, a[i].item())
    return np.ascontiguousarray(a, dtype=np.int64)


def returned_red(out: Any, n: int, config: EngagementConfig) -> np.ndarray:
    """What a red ``act()`` returned, strictly, against red's contract under ``config``: int64
    indices of a discrete form, or float64 turns within ``[-red_turn_limit, red_turn_limit]``;
    else an :class:`ActionError` like :func:`returned_blue`'s."""
    a = _returned_array(out, n)
    value = a[0].item() if a.size else None
    count = config.red_action_count
    if count is not None:
        if a.dtype.kind not in "iu":
            raise ActionError(
                f"returned dtype {a.dtype} (first value {value!r}); red's actions must be integers "
                f"in 0..{count - 1} (red_actions={config.red_actions!r})",
                0 if a.size else None,
                value,
            )
        bad = np.flatnonzero((a < 0) | (a >= count))
        if bad.size:
            i = int(bad[0])
            raise ActionError(f"returned action {a[i].item()!r}, outside 0..{count - 1}", i, a[i].item())
        return np.ascontiguousarray(a, dtype=np.int64)
    if a.dtype.kind not in "fiu":
        raise ActionError(
            f"returned dtype {a.dtype} (first value {value!r}); red's turns must be real numbers",
            0 if a.size else None,
            value,
        )
    r = a.astype(np.float64)
    limit = config.red_turn_limit
    bad = np.flatnonzero(~(np.abs(r) <= limit))  # NaN and infinity included
    if bad.size:
        i = int(bad[0])
        what = "not a finite turn" if not np.isfinite(r[i]) else f"outside [-{limit:.6g}, {limit:.6g}]"
        raise ActionError(f"returned turn {r[i].item()!r}, {what}", i, r[i].item())
    return np.ascontiguousarray(r)


def _returned_array(out: Any, n: int) -> np.ndarray:
    try:
        a = np.asarray(out)
    except Exception as exc:
        raise ActionError(f"returned {type(out).__name__}, not an array: {exc}") from None
    if a.shape != (n,):
        raise ActionError(f"returned shape {a.shape}, expected ({n},) for {n} observations")
    return a
