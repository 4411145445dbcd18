"""The batched engagement kernel: the one implementation of the rules.

Every env, policy evaluation and tool in gs_marl advances engagements through this module.
It follows docs/rules.md, "One time step" exactly:

1. each aircraft applies its turn, ``h' = (h + turn) mod 2*pi``, then moves one step along
   the new heading, ``x' = x + v*cos(h')``, ``y' = y + v*sin(h')``; both move at once from the
   same pre-step poses;
2. time advances by one step and the firing test is made on the new poses: A can fire on B
   iff ``dist(A, B) < range`` and ``|wrap(h_A - atan2(yB - yA, xB - xA))| < half_angle``;
3. the outcome, in this order: red can fire -> red wins (ties go to red; under the variant
   rule ``ties="draw"`` both able to fire is a tie); else blue can fire -> blue wins; else
   ``t >= max_steps`` -> draw; else play on.

Red's action takes one of the forms of ``config.red_actions`` (docs/rules.md, "Red's
action"): a turn, an index into ``linspace(-R, R, K)`` or one of blue's ten actions;
:func:`red_controls_one` maps it to red's turn and speed, :func:`greedy_red_action_one` is
the greedy shooter's action in that form.

A world state is the float64 6-vector ``(xb, yb, hb, xr, yr, hr)``; a batch is ``state[N, 6]``
with ``t[N]`` (steps played) and ``outcome[N]`` (:class:`Outcome` codes). Games whose outcome
is already decided are frozen: the kernel leaves them unchanged.

The loops are compiled with numba. Each rule is one inlined element function below, public
so that numba code elsewhere (the planner's searches) steps states by the same code:
:func:`wrap_angle`, :func:`can_fire_one`, :func:`outcome_one`, :func:`pursuit_turn_one`,
:func:`blue_controls_one`, :func:`red_controls_one`, :func:`greedy_red_action_one` and
:func:`advance_row` (one game's step, in place). The batched
entry points are loops over them, compiled twice (serial for small N, where thread start-up
would dominate, and parallel over the cores for large N), from the same source.
"""

from __future__ import annotations

import math
import os
import types
from enum import IntEnum
from typing import NamedTuple

# numba's OpenMP threading layer spin-waits between parallel regions by default; on a shared,
# oversubscribed machine that made batched steps many-fold slower (docs/environments.md,
# "Speed"). Passive waiting costs little here, since each parallel region is one whole batch.
# Set OMP_WAIT_POLICY yourself (before importing gs_marl) to choose otherwise.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402
import numpy as np  # noqa: E402

from gs_marl.config import RED_ACTION_FORMS, EngagementConfig  # noqa: E402

TWO_PI = 2.0 * math.pi
#: A relative bearing within this many radians of +pi counts as the exact reversal -pi.
#: In the world frame the spec's ``wrap`` gives -pi for a target dead astern (cases 41-80,
#: so the shooter turns clockwise); computed from an observation in another frame, rounding
#: can land on either side of pi. This tie-break makes the pursuit rule give the world-frame
#: turn from any frame.
REVERSAL_TOLERANCE = 1e-9
#: Below this many games a batch runs on one thread.
PARALLEL_THRESHOLD = 256

STATE_FIELDS = ("xb", "yb", "hb", "xr", "yr", "hr")


class Outcome(IntEnum):
    """Outcome codes reported in ``infos[agent]["outcome"]`` and by the kernel."""

    NONE = 0
    BLUE_WIN = 1
    RED_WIN = 2
    DRAW = 3
    TIE = 4  #: both can fire under ties="draw"


_NONE, _BLUE, _RED, _DRAW, _TIE = 0, 1, 2, 3, 4
#: Red's action forms as the codes the loops take (``RED_ACTION_FORMS.index(form)``).
RED_TURN, RED_DISCRETE, RED_BLUE = (RED_ACTION_FORMS.index(f) for f in ("turn", "discrete", "blue"))
_jit = numba.njit(cache=True, inline="always")


# --------------------------------------------------------------------- element rules
# The rules for one game, compiled with numba and inlined into every caller. They are public
# so that numba code outside the kernel (the planner's searches) steps states by these very
# functions, not by a copy of the rules; call them from numba code, or from Python for checks.
@_jit
def wrap_angle(a):
    """The rules' ``wrap(a) = atan2(sin a, cos a)`` (docs/rules.md, "One time step"),
    computed without trigonometry.

    Maps onto [-pi, pi); equal to the atan2 form within 1e-15 rad, except that an exact +pi
    maps to -pi (the reversal tie-break of :data:`REVERSAL_TOLERANCE`).
    """
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@_jit
def can_fire_one(xa, ya, ha, xt, yt, targeting_range, half_angle):
    """The firing test of docs/rules.md, "One time step", step 5: can the shooter at pose
    (xa, ya, ha) fire on a target at (xt, yt)? Both inequalities strict. One game's
    :func:`can_fire`."""
    dx = xt - xa
    dy = yt - ya
    if not math.sqrt(dx * dx + dy * dy) < targeting_range:
        return False
    return abs(wrap_angle(ha - math.atan2(dy, dx))) < half_angle


@_jit
def outcome_one(red_fires, blue_fires, t, max_steps, ties_draw):
    """The outcome rule of docs/rules.md, "One time step", step 6, as an :class:`Outcome`
    code: if both can fire, TIE when ``ties_draw`` (``ties="draw"``) and else red's win; red
    wins if it can fire, else blue if it can, else a draw once ``t >= max_steps``, else NONE.
    One game's :func:`outcomes`."""
    if red_fires:
        if ties_draw and blue_fires:
            return _TIE
        return _RED
    if blue_fires:
        return _BLUE
    if t >= max_steps:
        return _DRAW
    return _NONE


@_jit
def _pose_in_frame(x, y, h, fx, fy, fh):
    """Pose (x, y, h) expressed in the frame of (fx, fy, fh): the paper-form observation."""
    dx = x - fx
    dy = y - fy
    c = math.cos(fh)
    s = math.sin(fh)
    return c * dx + s * dy, c * dy - s * dx, (h - fh) % TWO_PI


@_jit
def pursuit_turn_one(ox, oy, oh, limit):
    """The greedy shooter's turn (docs/rules.md, "One time step", step 1) from its own pose
    (ox, oy, oh) in the opponent's frame, its paper-form observation. One game's
    :func:`pursuit_turn`.

    The opponent's bearing in one's own frame is ``wrap(atan2(-oy, -ox) - oh)``, the rules'
    ``wrap(atan2(yB - yA, xB - xA) - h_A)`` in another frame; a bearing within
    :data:`REVERSAL_TOLERANCE` of +pi counts as -pi; the turn is clipped to +-limit.
    """
    rel = wrap_angle(math.atan2(-oy, -ox) - oh)
    if rel > math.pi - REVERSAL_TOLERANCE:
        rel = -math.pi
    if rel > limit:
        return limit
    if rel < -limit:
        return -limit
    return rel


@_jit
def blue_controls_one(action, turn_step, slow, fast):
    """Blue's ``(turn, speed)`` for action index 0..9 (docs/rules.md, "Blue's actions"; step 2
    of "One time step"): ``(action % 5 - 2) * turn_step``, slow below 5 and fast from 5.
    One action's :func:`blue_controls`."""
    turn = (action % 5 - 2) * turn_step
    speed = slow if action < 5 else fast
    return turn, speed


@_jit
def red_controls_one(action, form, turn_limit, turn_count, red_speed, turn_step, slow, fast):
    """Red's ``(turn, speed)`` for one action of form ``form`` (docs/rules.md, "Red's action").

    :data:`RED_TURN`: ``action`` is the turn, at ``red_speed``. :data:`RED_DISCRETE`: index
    k = ``action`` in 0..turn_count-1, the turn ``numpy.linspace(-turn_limit, turn_limit,
    turn_count)[k]`` bit for bit (``k * step - turn_limit``, the last one exactly
    ``turn_limit``), at ``red_speed``. :data:`RED_BLUE`: blue's action ``action``
    (:func:`blue_controls_one`). Indices arrive as float64 holding an integer; the caller
    has checked the range.
    """
    if form == RED_TURN:
        return action, red_speed
    k = int(action)
    if form == RED_DISCRETE:
        if k == turn_count - 1:
            return turn_limit, red_speed
        return k * ((turn_limit + turn_limit) / (turn_count - 1)) - turn_limit, red_speed
    return blue_controls_one(k, turn_step, slow, fast)


@_jit
def greedy_red_action_one(ox, oy, oh, form, turn_limit, turn_count, turn_step):
    """The greedy shooter's action in red's action form, from red's observation (ox, oy, oh).

    :data:`RED_TURN`: the pursuit turn :func:`pursuit_turn_one`. A discrete form: the action
    whose turn (:func:`red_controls_one`) is nearest the pursuit turn, a tie going to the
    lower (clockwise) turn; under :data:`RED_BLUE` one of blue's fast actions 5..9 (the
    pursuit limit ``turn_limit`` is ``2 * turn_step`` there). Returned as float64.
    """
    pursuit = pursuit_turn_one(ox, oy, oh, turn_limit)
    if form == RED_TURN:
        return pursuit
    if form == RED_DISCRETE:
        first, count = 0, turn_count
    else:
        first, count = 5, 5
    best = first
    best_gap = math.inf
    for k in range(first, first + count):
        turn, _ = red_controls_one(float(k), form, turn_limit, turn_count, 0.0, turn_step, 0.0, 0.0)
        gap = abs(turn - pursuit)
        if gap < best_gap:  # strict: on a tie the earlier, lower turn stays
            best = k
            best_gap = gap
    return float(best)


@_jit
def advance_row(
    state,
    t,
    outcome,
    i,
    blue_turn,
    blue_speed,
    red_turn,
    red_speed,
    targeting_range,
    half_angle,
    max_steps,
    blue_fires,
    red_fires,
    blue_obs,
    red_obs,
    ties_draw,
):
    """One step of game (row) i of a batch, in place: docs/rules.md, "One time step", steps
    3 to 6, from both sides' turns and speeds; ``ties_draw`` is the tie rule
    (:func:`outcome_one`).

    Both aircraft turn, then move along their new headings from the same pre-step poses;
    ``t[i]`` advances; the firing tests on the new poses set ``blue_fires[i]``,
    ``red_fires[i]`` and ``outcome[i]``; ``blue_obs[i]``/``red_obs[i]`` become both sides'
    observations of the new poses (reusing the headings' sines and cosines). The caller skips
    games already decided.
    """
    hb = (state[i, 2] + blue_turn) % TWO_PI
    cb = math.cos(hb)
    sb = math.sin(hb)
    xb = state[i, 0] + blue_speed * cb
    yb = state[i, 1] + blue_speed * sb
    hr = (state[i, 5] + red_turn) % TWO_PI
    cr = math.cos(hr)
    sr = math.sin(hr)
    xr = state[i, 3] + red_speed * cr
    yr = state[i, 4] + red_speed * sr
    dx = xb - xr
    dy = yb - yr
    blue_obs[i, 0] = cr * dx + sr * dy
    blue_obs[i, 1] = cr * dy - sr * dx
    blue_obs[i, 2] = (hb - hr) % TWO_PI
    red_obs[i, 0] = -(cb * dx + sb * dy)
    red_obs[i, 1] = sb * dx - cb * dy
    red_obs[i, 2] = (hr - hb) % TWO_PI
    state[i, 0] = xb
    state[i, 1] = yb
    state[i, 2] = hb
    state[i, 3] = xr
    state[i, 4] = yr
    state[i, 5] = hr
    t[i] += 1
    rf = can_fire_one(xr, yr, hr, xb, yb, targeting_range, half_angle)
    bf = can_fire_one(xb, yb, hb, xr, yr, targeting_range, half_angle)
    red_fires[i] = rf
    blue_fires[i] = bf
    outcome[i] = outcome_one(rf, bf, t[i], max_steps, ties_draw)


@_jit
def _observe_one(state, i, blue_obs, red_obs):
    bx, by, bh = _pose_in_frame(state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], state[i, 5])
    rx, ry, rh = _pose_in_frame(state[i, 3], state[i, 4], state[i, 5], state[i, 0], state[i, 1], state[i, 2])
    blue_obs[i, 0] = bx
    blue_obs[i, 1] = by
    blue_obs[i, 2] = bh
    red_obs[i, 0] = rx
    red_obs[i, 1] = ry
    red_obs[i, 2] = rh


# --------------------------------------------------------------------- batched loops
def _step_turns_loop(
    state,
    t,
    outcome,
    blue_turn,
    blue_speed,
    red_turn,
    red_speed,
    targeting_range,
    half_angle,
    max_steps,
    ties_draw,
    blue_fires,
    red_fires,
    blue_obs,
    red_obs,
):
    for i in numba.prange(state.shape[0]):
        if outcome[i] == _NONE:
            advance_row(
                state,
                t,
                outcome,
                i,
                blue_turn[i],
                blue_speed[i],
                red_turn[i],
                red_speed[i],
                targeting_range,
                half_angle,
                max_steps,
                blue_fires,
                red_fires,
                blue_obs,
                red_obs,
                ties_draw,
            )


def _step_actions_loop(
    state,
    t,
    outcome,
    actions,
    red_action,
    greedy_red,
    turn_step,
    slow,
    fast,
    red_form,
    red_speed,
    red_turn_limit,
    red_turn_count,
    targeting_range,
    half_angle,
    max_steps,
    ties_draw,
    blue_fires,
    red_fires,
    blue_obs,
    red_obs,
):
    """Blue's discrete actions; red's actions (of form ``red_form``) given, or the greedy
    shooter's if greedy_red.

    ``red_obs`` must hold red's observation of the current poses (greedy red reads it).
    """
    for i in numba.prange(state.shape[0]):
        if outcome[i] == _NONE:
            bt, bv = blue_controls_one(actions[i], turn_step, slow, fast)
            if greedy_red:
                ra = greedy_red_action_one(
                    red_obs[i, 0],
                    red_obs[i, 1],
                    red_obs[i, 2],
                    red_form,
                    red_turn_limit,
                    red_turn_count,
                    turn_step,
                )
            else:
                ra = red_action[i]
            rt, rv = red_controls_one(
                ra, red_form, red_turn_limit, red_turn_count, red_speed, turn_step, slow, fast
            )
            advance_row(
                state,
                t,
                outcome,
                i,
                bt,
                bv,
                rt,
                rv,
                targeting_range,
                half_angle,
                max_steps,
                blue_fires,
                red_fires,
                blue_obs,
                red_obs,
                ties_draw,
            )


def _observe_loop(state, blue_obs, red_obs):
    for i in numba.prange(state.shape[0]):
        _observe_one(state, i, blue_obs, red_obs)


def _can_fire_loop(state, targeting_range, half_angle, blue_fires, red_fires):
    for i in numba.prange(state.shape[0]):
        red_fires[i] = can_fire_one(
            state[i, 3], state[i, 4], state[i, 5], state[i, 0], state[i, 1], targeting_range, half_angle
        )
        blue_fires[i] = can_fire_one(
            state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4], targeting_range, half_angle
        )


def _outcome_loop(blue_fires, red_fires, t, max_steps, ties_draw, outcome):
    for i in numba.prange(t.shape[0]):
        outcome[i] = outcome_one(red_fires[i], blue_fires[i], t[i], max_steps, ties_draw)


def _pursuit_loop(obs, limit, out):
    for i in numba.prange(obs.shape[0]):
        out[i] = pursuit_turn_one(obs[i, 0], obs[i, 1], obs[i, 2], limit)


def _blue_controls_loop(actions, turn_step, slow, fast, turn, speed):
    for i in numba.prange(actions.shape[0]):
        turn[i], speed[i] = blue_controls_one(actions[i], turn_step, slow, fast)


def _red_controls_loop(actions, form, turn_limit, turn_count, red_speed, turn_step, slow, fast, turn, speed):
    for i in numba.prange(actions.shape[0]):
        turn[i], speed[i] = red_controls_one(
            actions[i], form, turn_limit, turn_count, red_speed, turn_step, slow, fast
        )


def _greedy_red_loop(obs, form, turn_limit, turn_count, turn_step, out):
    for i in numba.prange(obs.shape[0]):
        out[i] = greedy_red_action_one(
            obs[i, 0], obs[i, 1], obs[i, 2], form, turn_limit, turn_count, turn_step
        )


def _compile(fn):
    # The parallel twin is the same code under another name: numba's on-disk cache is keyed
    # by the function's qualified name, and the two compilations must not share an entry.
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel")
    twin.__qualname__ = twin.__name__
    return numba.njit(cache=True)(fn), numba.njit(cache=True, parallel=True)(twin)


_LOOPS = {
    fn.__name__: _compile(fn)
    for fn in (
        _step_turns_loop,
        _step_actions_loop,
        _observe_loop,
        _can_fire_loop,
        _outcome_loop,
        _pursuit_loop,
        _blue_controls_loop,
        _red_controls_loop,
        _greedy_red_loop,
    )
}


def _loop(name: str, n: int):
    serial, parallel = _LOOPS[name]
    return parallel if n >= PARALLEL_THRESHOLD else serial


# --------------------------------------------------------------------- public API
class StepResult(NamedTuple):
    state: np.ndarray  #: (N, 6) float64 poses after the step
    t: np.ndarray  #: (N,) int64 steps played
    outcome: np.ndarray  #: (N,) int8 Outcome codes
    blue_fires: np.ndarray  #: (N,) bool: blue can fire on the new poses
    red_fires: np.ndarray  #: (N,) bool: red can fire on the new poses


def as_states(state) -> np.ndarray:
    """A (N, 6) float64 C-contiguous copy of ``state`` (one 6-vector is accepted too)."""
    arr = np.array(state, dtype=np.float64, copy=True, order="C")
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ValueError(f"state must have shape (N, 6) or (6,), got {np.shape(state)}")
    return arr


def step(
    state, t, blue_turn, blue_speed, red_turn, config: EngagementConfig, outcome=None, red_speed=None
) -> StepResult:
    """Advance N engagements one step from explicit turns and speeds.

    Pure: the inputs are not modified. Games whose ``outcome`` is not NONE stay as they are.
    Turns and speeds are taken as given (the envs validate actions before calling this);
    ``red_speed=None`` is ``config.red_speed`` (under ``red_actions="blue"`` red's speed is
    that of its action: :func:`red_controls`).
    """
    s = as_states(state)
    n = s.shape[0]
    tt = np.array(np.broadcast_to(t, (n,)), dtype=np.int64)
    oc = np.zeros(n, np.int8) if outcome is None else np.array(np.broadcast_to(outcome, (n,)), dtype=np.int8)
    bf = np.zeros(n, np.bool_)
    rf = np.zeros(n, np.bool_)
    blue_obs, red_obs = observe(s)
    _loop("_step_turns_loop", n)(
        s,
        tt,
        oc,
        _vec(blue_turn, n),
        _vec(blue_speed, n),
        _vec(red_turn, n),
        _vec(config.red_speed if red_speed is None else red_speed, n),
        config.targeting_range,
        config.targeting_half_angle,
        config.max_steps,
        config.ties == "draw",
        bf,
        rf,
        blue_obs,
        red_obs,
    )
    return StepResult(s, tt, oc, bf, rf)


def step_actions_inplace(
    state, t, outcome, actions, config: EngagementConfig, red_turn=None, blue_obs=None, red_obs=None
):
    """The fast path: advance a batch in place from blue's action indices.

    ``red_turn=None`` lets red play the greedy shooter (pure pursuit from its observation, in
    red's action form: :func:`greedy_red_action_one`); otherwise ``red_turn`` holds red's
    actions in the form of ``config.red_actions``: turns, or action indices under a discrete
    form (taken as given: the envs and :func:`gs_marl.rollout.check_red_actions` check them). ``blue_obs``/``red_obs``, if given, must hold the
    observations of the current poses (as the previous call left them); they are updated in
    place to those of the new poses. Returns ``(blue_fires, red_fires, blue_obs, red_obs)``.
    Arrays must be C-contiguous, ``state`` float64, ``t`` int64, ``outcome`` int8 and
    ``actions`` int64.
    """
    n = state.shape[0]
    bf = np.zeros(n, np.bool_)
    rf = np.zeros(n, np.bool_)
    if blue_obs is None or red_obs is None:
        blue_obs, red_obs = observe(state)
    greedy = red_turn is None
    rt = np.zeros(n, np.float64) if greedy else _vec(red_turn, n)
    slow, fast = config.blue_speeds
    _loop("_step_actions_loop", n)(
        state,
        t,
        outcome,
        actions,
        rt,
        greedy,
        config.blue_turn_step,
        slow,
        fast,
        _RED_FORM_CODES[config.red_actions],
        config.red_speed,
        config.red_turn_limit,
        config.red_turn_count,
        config.targeting_range,
        config.targeting_half_angle,
        config.max_steps,
        config.ties == "draw",
        bf,
        rf,
        blue_obs,
        red_obs,
    )
    return bf, rf, blue_obs, red_obs


def observe(state) -> tuple[np.ndarray, np.ndarray]:
    """Both sides' paper-form observations of (N, 6) states: ``(blue_obs, red_obs)``.

    Blue's is blue's pose in red's frame ``(x_rel, y_rel, (hb - hr) mod 2*pi)``; red's is the
    mirror, red's pose in blue's frame.
    """
    s = as_states(state)
    n = s.shape[0]
    blue_obs = np.empty((n, 3), np.float64)
    red_obs = np.empty((n, 3), np.float64)
    _loop("_observe_loop", n)(s, blue_obs, red_obs)
    return blue_obs, red_obs


def can_fire(state, config: EngagementConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(blue_fires, red_fires)``: who can fire on whom in (N, 6) states."""
    s = as_states(state)
    n = s.shape[0]
    bf = np.zeros(n, np.bool_)
    rf = np.zeros(n, np.bool_)
    _loop("_can_fire_loop", n)(s, config.targeting_range, config.targeting_half_angle, bf, rf)
    return bf, rf


def outcomes(blue_fires, red_fires, t, config: EngagementConfig) -> np.ndarray:
    """The spec's outcome rule per game, as ``Outcome`` codes (int8): red wins if it can fire
    (ties included, or TIE when both can under ``config.ties == "draw"``), else blue if it
    can, else a draw once ``t >= max_steps``, else running.

    The rule :func:`step` applies; public so that a trainer can judge the same poses with the
    firing tests of other configurations (e.g. a margin: ``can_fire`` under a narrower sector
    for blue and a wider one for red).
    """
    bf = np.ascontiguousarray(blue_fires, np.bool_)
    rf = np.ascontiguousarray(red_fires, np.bool_)
    tt = np.ascontiguousarray(t, np.int64)
    if not bf.shape == rf.shape == tt.shape or bf.ndim != 1:
        raise ValueError(
            f"blue_fires, red_fires and t must be 1-D of one length, got shapes "
            f"{bf.shape}, {rf.shape} and {tt.shape}"
        )
    out = np.zeros(tt.shape[0], np.int8)
    _loop("_outcome_loop", tt.shape[0])(bf, rf, tt, config.max_steps, config.ties == "draw", out)
    return out


def pursuit_turn(obs, limit: float) -> np.ndarray:
    """The greedy shooter's turn from a side's own paper-form observation ``obs[N, 3]``."""
    o = np.ascontiguousarray(obs, dtype=np.float64).reshape(-1, 3)
    out = np.empty(o.shape[0], np.float64)
    _loop("_pursuit_loop", o.shape[0])(o, float(limit), out)
    return out


def blue_controls(actions, config: EngagementConfig) -> tuple[np.ndarray, np.ndarray]:
    """Blue's ``(turn, speed)`` for action indices in 0..9 (spec, "Blue's actions")."""
    a = np.ascontiguousarray(actions, dtype=np.int64).reshape(-1)
    turn = np.empty(a.shape[0], np.float64)
    speed = np.empty(a.shape[0], np.float64)
    slow, fast = config.blue_speeds
    _loop("_blue_controls_loop", a.shape[0])(a, config.blue_turn_step, slow, fast, turn, speed)
    return turn, speed


_RED_FORM_CODES = {form: code for code, form in enumerate(RED_ACTION_FORMS)}


def red_form_code(config: EngagementConfig) -> int:
    """``config.red_actions`` as the code the element functions take (:data:`RED_TURN`, ...)."""
    return _RED_FORM_CODES[config.red_actions]


def red_controls(actions, config: EngagementConfig) -> tuple[np.ndarray, np.ndarray]:
    """Red's ``(turn, speed)`` for actions of the form ``config.red_actions`` (unchecked)."""
    a = np.ascontiguousarray(actions, dtype=np.float64).reshape(-1)
    turn = np.empty(a.shape[0], np.float64)
    speed = np.empty(a.shape[0], np.float64)
    slow, fast = config.blue_speeds
    _loop("_red_controls_loop", a.shape[0])(
        a,
        red_form_code(config),
        config.red_turn_limit,
        config.red_turn_count,
        config.red_speed,
        config.blue_turn_step,
        slow,
        fast,
        turn,
        speed,
    )
    return turn, speed


def greedy_red_actions(obs, config: EngagementConfig) -> np.ndarray:
    """The greedy shooter's actions from red's observations ``obs[N, 3]``, in red's form:
    float64 turns (``"turn"``, :func:`pursuit_turn`), else int64 action indices."""
    o = np.ascontiguousarray(obs, dtype=np.float64).reshape(-1, 3)
    out = np.empty(o.shape[0], np.float64)
    _loop("_greedy_red_loop", o.shape[0])(
        o, red_form_code(config), config.red_turn_limit, config.red_turn_count, config.blue_turn_step, out
    )
    return out if config.red_actions == "turn" else out.astype(np.int64)


def noisy_observations(
    blue_obs, red_obs, config: EngagementConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """What each side sees under observation noise (docs/rules.md, "Observations"): new
    arrays, the true ``blue_obs``/``red_obs`` (N, 3) plus Gaussian noise.

    One ``rng.standard_normal((N, 6))`` draw per call (columns: blue's x, y, heading, then
    red's), scaled by ``obs_noise_position`` (x, y) and ``obs_noise_heading``; the heading is
    wrapped back into [0, 2*pi] with ``mod 2*pi``, and x and y are clipped to
    ``[-position_bound, position_bound]`` so that the observations stay in the declared Box.
    Not part of the rules: the kernel steps and judges the true states.
    """
    b = np.asarray(blue_obs, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(red_obs, dtype=np.float64).reshape(-1, 3)
    sp, sh = config.obs_noise_position, config.obs_noise_heading
    z = rng.standard_normal((b.shape[0], 6)) * np.array([sp, sp, sh, sp, sp, sh])
    bound = config.position_bound
    seen = []
    for obs, noise in ((b, z[:, :3]), (r, z[:, 3:])):
        o = obs + noise
        np.clip(o[:, :2], -bound, bound, out=o[:, :2])
        o[:, 2] %= TWO_PI
        seen.append(o)
    return seen[0], seen[1]


def _vec(x, n: int) -> np.ndarray:
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,) and x.flags.c_contiguous:
        return x  # the per-step fast path: already what the loops take
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)))
