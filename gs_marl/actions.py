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


class ActionTypeError(ActionError, TypeError):
    """An action of the wrong type (a float or a bool for an index, a string, an array of the
    wrong dtype): a TypeError as well as an :class:`ActionError`, the exception Gymnasium's
    own envs raise for an action of the wrong type."""


# Scalar types taken without a trip through numpy (the envs' per-step fast path).
_INT_TYPES = frozenset(
    {int, np.int64, np.int32, np.int16, np.int8, np.uint8, np.uint16, np.uint32, np.uint64, np.intp}
)
_FLOAT_TYPES = frozenset({float, np.float64, np.float32, int, np.int64, np.int32})


# --------------------------------------------------------------------------- one action
def discrete_action(value: Any, count: int, who: str = "blue", game: int | None = None) -> int:
    """One action index as an int in ``0..count-1``: a Python or NumPy integer, or a one-element
    integer array. A float (even ``7.0``), a bool, NaN or anything else is an
    :class:`ActionTypeError`, a value out of range an :class:`ActionError`. Nothing is cast.

    The message names ``who`` and the value. With ``game`` (the row of a batch whose
    ``act()`` returned the value) it says what the policy returned, as the sandbox's verdicts
    do: ``returned 2.7 (float); blue's actions must be integers in 0..9``."""
    if type(value) in _INT_TYPES:
        a = int(value)
    else:
        if isinstance(value, (bool, np.bool_)):
            raise _index_error(ActionTypeError, value, count, who, game)
        try:
            arr = np.asarray(value)
        except Exception:  # noqa: BLE001 - any unconvertible object is a type error here
            raise _index_error(ActionTypeError, value, count, who, game) from None
        if arr.size != 1:
            raise _index_error(
                ActionError,
                value,
                count,
                who,
                game,
                f"action must be one integer in 0..{count - 1}, got shape {arr.shape}: {value!r}",
            )
        if arr.dtype.kind not in "iu":
            raise _index_error(
                ActionTypeError,
                value,
                count,
                who,
                game,
                f"actions must be integers in 0..{count - 1}, got {value!r} ({type(value).__name__}, dtype {arr.dtype})",
            )
        a = int(arr.reshape(()))
    if not 0 <= a < count:
        span = f"0..{count - 1}"
        raise _index_error(
            ActionError,
            value,
            count,
            who,
            game,
            f"action out of range {span}: {value!r}",
            f"returned action {a!r}, outside {span}",
        )
    return a


def _index_error(cls, value, count, who, game, given=None, returned=None) -> ActionError:
    """:func:`discrete_action`'s error: ``"WHO: GIVEN"`` for an action given to an env, or
    what the policy returned when ``game`` names its row (default texts: the wrong type)."""
    span, kind = f"0..{count - 1}", f"{value!r} ({type(value).__name__})"
    if game is None:
        return cls(f"{who}: {given or f'actions must be integers in {span}, got {kind}'}", game, value)
    return cls(returned or f"returned {kind}; {who}'s actions must be integers in {span}", game, value)


def blue_action(value: Any, who: str = "blue", game: int | None = None) -> int:
    """One blue action as an int in ``0..NUM_BLUE_ACTIONS - 1`` (:func:`discrete_action`)."""
    return discrete_action(value, NUM_BLUE_ACTIONS, who, game)


def red_turn(value: Any, limit: float, who: str = "red") -> float:
    """One red turn as a float in ``[-limit, +limit]``: a real number or a one-element array;
    an :class:`ActionTypeError` or :class:`ActionError` naming ``who`` and the value."""
    if type(value) is np.ndarray and value.shape == (1,) and value.dtype.kind == "f":
        r = float(value[0])
    elif type(value) in _FLOAT_TYPES:
        r = float(value)
    else:
        if isinstance(value, (bool, np.bool_)):
            raise ActionTypeError(f"{who}: turn must be a real number, got {value!r} (bool)", None, value)
        try:
            arr = np.asarray(value)
        except Exception:  # noqa: BLE001
            raise ActionTypeError(f"{who}: turn must be a real number, got {value!r}", None, value) from None
        if arr.size != 1:
            raise ActionError(
                f"{who}: turn must be one number (shape (1,)), got shape {arr.shape}: {value!r}", None, value
            )
        if arr.dtype.kind not in "fiu":
            raise ActionTypeError(
                f"{who}: turn must be a real number, got {value!r} ({type(value).__name__}, dtype {arr.dtype})",
                None,
                value,
            )
        r = float(arr.reshape(()))
    if not -limit <= r <= limit:  # also false for NaN
        raise ActionError(
            f"{who}: turn must be a finite number in [-{limit!r}, {limit!r}] (the red_turn_limit), got {r!r}",
            None,
            value,
        )
    return r


def red_action(value: Any, config: EngagementConfig, who: str = "red") -> float:
    """One red action in the form of ``config.red_actions``, as the float the kernel takes: a
    turn (:func:`red_turn`) or an index of a discrete form (:func:`discrete_action`)."""
    count = config.red_action_count
    if count is None:
        return red_turn(value, config.red_turn_limit, who)
    return float(discrete_action(value, count, who))


def red_element(value: Any, game: int | None = None) -> int | float:
    """One element of a red ``act()`` array, strictly typed: a real number (a turn) or an
    integer (an index under a discrete ``red_actions`` form); a bool, NaN, infinity or anything
    else is an :class:`ActionError`. The range is the configuration's, checked with the whole
    batch by :func:`check_red_actions`."""
    v = _scalar(value)
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ActionTypeError(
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


# --------------------------------------------------------------------------- a batch of actions
def _batch(actions: Any, n: int, what: str) -> np.ndarray:
    """``actions`` as an array of shape (n,) (any array of n elements is reshaped), or an
    :class:`ActionError` naming ``what``."""
    try:
        a = np.asarray(actions)
    except Exception:  # noqa: BLE001 - a ragged or unconvertible object
        raise ActionTypeError(f"{what} must be an array of {n} values, got {actions!r}") from None
    if a.shape != (n,) and a.size == n:
        a = a.reshape(n)
    if a.shape != (n,):
        raise ActionError(f"{what} must have shape ({n},), got shape {np.shape(actions)}")
    return a


def _first_bad(bad: np.ndarray, live: np.ndarray | None) -> int | None:
    if live is not None:
        bad = bad & live
    hits = np.flatnonzero(bad)
    return int(hits[0]) if hits.size else None


def check_blue_actions(actions, n: int) -> np.ndarray:
    """Blue's actions as int64 (n,), or an :class:`ActionError` (a ValueError; an
    :class:`ActionTypeError` for the wrong dtype) naming what is wrong and, where one game is
    to blame, which. Strict: an integer dtype only (a float array, even of whole numbers, a
    bool array or NaN is an error; nothing is cast)."""
    a = _batch(actions, n, "blue actions")
    span = f"0..{NUM_BLUE_ACTIONS - 1}"
    if a.dtype.kind not in "iu":
        first = 0
        if a.dtype.kind == "f":
            first = _first_bad(~np.isfinite(a) | (a != np.round(a)), None) or 0
        value = a[first].item() if a.size else None
        raise ActionTypeError(
            f"blue actions must be integers in {span}, got dtype {a.dtype} (game {first}: {value!r})",
            first if a.size else None,
            value,
        )
    i = _first_bad((a < 0) | (a >= NUM_BLUE_ACTIONS), None)
    if i is not None:
        raise ActionError(f"blue action out of range {span}: {a[i].item()!r} (game {i})", i, a[i].item())
    return np.ascontiguousarray(a, dtype=np.int64)


def check_red_turns(turns, n: int, limit: float, live: np.ndarray | None = None) -> np.ndarray:
    """Red's turns as float64 (n,) within [-limit, +limit], or an :class:`ActionError` naming
    the first offending game. With ``live`` (a bool mask), only the live games are checked and
    the others' turns come back as 0 (a vector env's games that restart this step)."""
    r = _batch(turns, n, "red turns")
    if r.dtype.kind not in "fiu":
        raise ActionTypeError(f"red turns must be real numbers, got dtype {r.dtype}")
    r = r.astype(np.float64)
    i = _first_bad(~(np.abs(r) <= limit), live)  # NaN fails the comparison
    if i is not None:
        raise ActionError(
            f"red turn out of range [-{limit:.6g}, {limit:.6g}]: {r[i]!r} (game {i})", i, float(r[i])
        )
    return np.ascontiguousarray(r if live is None else np.where(live, r, 0.0))


def check_red_actions(
    actions, n: int, config: EngagementConfig, live: np.ndarray | None = None
) -> np.ndarray:
    """Red's actions in the form of ``config.red_actions`` (docs/rules.md, "Red's action"):
    float64 turns (:func:`check_red_turns`), or for a discrete form int64 indices in
    0..K-1 (an integer dtype only: a float or bool array is an :class:`ActionTypeError`, an
    out-of-range value an :class:`ActionError`). ``live`` as for :func:`check_red_turns`."""
    count = config.red_action_count
    if count is None:
        return check_red_turns(actions, n, config.red_turn_limit, live)
    a = _batch(actions, n, "red actions")
    if a.dtype.kind not in "iu":
        first = a.reshape(-1)[0] if a.size else None
        raise ActionTypeError(
            f"red actions must be integers in 0..{count - 1} (red_actions="
            f"{config.red_actions!r}), got dtype {a.dtype} (first value {first!r})"
        )
    i = _first_bad((a < 0) | (a >= count), live)
    if i is not None:
        raise ActionError(f"red action out of range 0..{count - 1}: {a[i]!r} (game {i})", i, a[i].item())
    return np.ascontiguousarray(a if live is None else np.where(live, a, 0), dtype=np.int64)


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
    i = _first_bad((a < 0) | (a >= NUM_BLUE_ACTIONS), None)
    if i is not None:
        raise ActionError(
            f"returned action {a[i].item()!r}, outside 0..{NUM_BLUE_ACTIONS - 1}", i, a[i].item()
        )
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
