"""The scripted guidance laws of gs_marl.policies.pursuit against their docstring formulas.

Each law is re-derived here in scalar ``math`` (one observation at a time) and compared on
hand-made observations; a few cases also pin literal values worked out by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gs_marl import rollout, suites
from gs_marl.config import make_config
from gs_marl.policies import (
    BrakeAndTurn,
    GreedyShooter,
    LagPursuit,
    LeadPursuit,
    LeadPursuitRed,
    ProportionalNavigation,
    PurePursuit,
)
from gs_marl.policies.pursuit import intercept_time

CFG = make_config("reference")
STEP = CFG.blue_turn_step
L = 2 * STEP
V_RED = CFG.red_speed
SLOW, FAST = CFG.blue_speeds

#: Hand-made observations (x, y, h): own pose in the opponent's frame, none on a tie.
OBS = np.array(
    [
        [1.0, 0.0, math.pi],  # dead ahead of red, nose on red
        [1.0, 0.0, 1.4],  # ahead of red, nose off to the left
        [0.0, 1.0, -math.pi / 2 % (2 * math.pi)],  # abeam of red, nose on red
        [-0.6, 0.1, 0.05],  # behind red, nearly lined up
        [-0.6, 0.3, 1.0],  # behind red, nose well off
        [0.3, -0.4, 2.0],
        [0.7, 0.2, 4.0],
        [-0.2, -0.5, 5.5],
    ]
)


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def bearing(o, px: float = 0.0, py: float = 0.0) -> float:
    """beta(px, py): the point's bearing off one's nose, in [-pi, pi)."""
    x, y, h = o
    return wrap(math.atan2(py - y, px - x) - h)


def clip(v: float, limit: float) -> float:
    return max(-limit, min(limit, v))


def snap(turn: float, fast: bool) -> int:
    k = max(-2, min(2, round(turn / STEP)))  # Python's round is half-to-even, like numpy's
    return k + 2 + (5 if fast else 0)


def intercept(o, vt: float, vo: float, horizon: float) -> float:
    x, y, _ = o
    a, b, c = vt * vt - vo * vo, -2 * vt * x, x * x + y * y
    roots = []
    if abs(a) < 1e-12:
        if b < 0:
            roots = [c / -b]
    elif b * b - 4 * a * c >= 0:
        d = math.sqrt(b * b - 4 * a * c)
        roots = [r for r in ((-b - d) / (2 * a), (-b + d) / (2 * a)) if r >= 0]
    tau = min(roots) if roots else math.sqrt(c) / vo
    return max(0.0, min(horizon, tau))


# ------------------------------------------------------------------ intercept time
@pytest.mark.parametrize(
    "obs, vt, vo, horizon, expected, meets",
    [
        ((1.0, 0.0, 0.0), 0.1, 0.1, 100, 5.0, True),  # equal speeds: r^2 / (2 v_t x)
        ((1.0, 0.0, 0.0), 0.1, 0.05, 100, 20 / 3, True),  # slower chaser ahead: the smaller root
        ((-1.0, 0.0, 0.0), 0.1, 0.05, 100, 20.0, False),  # slower chaser behind: no root, r / v_o
        ((-1.0, 0.0, 0.0), 0.1, 0.05, 10, 10.0, False),  # ... clipped to the horizon
        ((0.0, 1.0, 0.0), 0.05, 0.1, 100, math.sqrt(4 / 3) / 0.1, True),  # faster chaser abeam
    ],
)
def test_intercept_time_hand_cases(obs, vt, vo, horizon, expected, meets):
    tau = intercept_time(np.array([obs]), vt, vo, horizon)[0]
    assert tau == pytest.approx(expected, rel=1e-12)
    if meets:  # the meeting condition itself
        assert math.hypot(vt * tau - obs[0], obs[1]) == pytest.approx(vo * tau, rel=1e-9)


def test_intercept_time_matches_formula():
    for vt, vo in ((V_RED, FAST), (V_RED, SLOW), (FAST, V_RED), (SLOW, V_RED)):
        got = intercept_time(OBS, vt, vo, 10.0)
        want = [intercept(o, vt, vo, 10.0) for o in OBS]
        np.testing.assert_allclose(got, want, rtol=1e-12)


# ------------------------------------------------------------------ blue laws
@pytest.mark.parametrize("speed", ["slow", "fast"])
def test_pure_pursuit(speed):
    got = PurePursuit(speed, config=CFG).act(OBS)
    want = [snap(clip(bearing(o), L), speed == "fast") for o in OBS]
    assert got.dtype == np.int64 and got.tolist() == want
    assert got.tolist() == GreedyShooter("blue", config=CFG, speed=speed).act(OBS).tolist()
    # nose on red: straight on; red off the left wing (+pi/2): the full left turn
    assert PurePursuit(speed, config=CFG).act([[1.0, 0.0, math.pi], [1.0, 0.0, math.pi / 2]]).tolist() == [
        snap(0, speed == "fast"),
        snap(L, speed == "fast"),
    ]


@pytest.mark.parametrize("speed", ["slow", "fast"])
def test_lead_pursuit(speed):
    v = FAST if speed == "fast" else SLOW
    for horizon in (1.0, 10.0):
        got = LeadPursuit(speed, horizon=horizon, config=CFG).act(OBS)
        want = [
            snap(clip(bearing(o, V_RED * intercept(o, V_RED, v, horizon)), L), speed == "fast") for o in OBS
        ]
        assert got.tolist() == want


def test_lead_pursuit_hand_case():
    # Abeam of red at (0, 1), nose on red. Aim point one step ahead of red at (0.1, 0):
    # bearing atan2(-1, 0.1) + pi/2 = 0.0997 rad = 0.76 turn steps -> one step left, slow.
    obs = [[0.0, 1.0, 3 * math.pi / 2]]
    assert LeadPursuit("slow", horizon=1.0, config=CFG).act(obs).tolist() == [3]
    # Horizon 10 moves the aim to (1, 0), pi/4 off the nose: the full left turn, fast.
    assert LeadPursuit("fast", horizon=10.0, config=CFG).act(obs).tolist() == [9]
    # Pure pursuit of the same observation flies straight.
    assert PurePursuit("fast", config=CFG).act(obs).tolist() == [7]


@pytest.mark.parametrize("speed", ["slow", "fast"])
def test_lag_pursuit(speed):
    for lag in (0.0, 3.0, 6.0):
        got = LagPursuit(speed, lag_steps=lag, config=CFG).act(OBS)
        want = [snap(clip(bearing(o, -V_RED * lag), L), speed == "fast") for o in OBS]
        assert got.tolist() == want
    assert (
        LagPursuit(speed, lag_steps=0.0, config=CFG).act(OBS).tolist()
        == PurePursuit(speed, config=CFG).act(OBS).tolist()
    )


def los_rate(o, vb: float) -> float:
    """The line of sight's turn rate by finite differences of world-frame angles."""
    x, y, h = o
    dt = 1e-7
    before = math.atan2(-y, -x)  # blue -> red, in red's frame at time 0
    bx, by = x + vb * math.cos(h) * dt, y + vb * math.sin(h) * dt
    rx = V_RED * dt  # red flies along its +x axis
    after = math.atan2(0.0 - by, rx - bx)
    return wrap(after - before) / dt


@pytest.mark.parametrize("speed", ["slow", "fast"])
def test_proportional_navigation(speed):
    v = FAST if speed == "fast" else SLOW
    law = ProportionalNavigation(gain=3.0, speed=speed, config=CFG)
    rate = law.line_of_sight_rate(OBS)
    np.testing.assert_allclose(rate, [los_rate(o, v) for o in OBS], rtol=1e-5, atol=1e-9)
    want = []
    for o, lam in zip(OBS, rate):
        turn = clip(bearing(o), L) if abs(bearing(o)) > math.pi / 2 else clip(3.0 * lam, L)
        want.append(snap(turn, speed == "fast"))
    assert law.act(OBS).tolist() == want
    # Hand case: ahead of red at (1, 0), heading 1.4, fast: lambda_dot =
    # (-1)(-0.1 sin 1.4) - 0 = 0.0985 rad/step; 3x = 0.296 > L -> full left turn, fast.
    assert law.line_of_sight_rate([[1.0, 0.0, 1.4]])[0] == pytest.approx(v * math.sin(1.4))


def test_brake_and_turn():
    law = BrakeAndTurn(config=CFG)
    got = law.act(OBS)
    want = []
    for o in OBS:
        beta = bearing(o, V_RED * intercept(o, V_RED, SLOW, 10.0))
        aspect = abs(math.atan2(o[1], o[0]))
        slow = abs(beta) > math.pi / 6 or aspect < math.pi / 2
        want.append(snap(clip(beta, L), not slow))
    assert got.tolist() == want
    # Behind red and lined up: fast. In front of red: brake. Behind, nose far off: brake.
    assert law.act([[-0.6, 0.0, 0.0]]).tolist() == [7]
    assert law.act([[0.6, 0.0, math.pi]]).tolist() == [2]
    assert law.act([[-0.6, 0.0, math.pi / 2]]).tolist() == [0]


# ------------------------------------------------------------------ red
def test_lead_pursuit_red():
    limit = CFG.red_turn_limit
    red = LeadPursuitRed(config=CFG)
    got = red.act(OBS)
    want = [clip(bearing(o, FAST * intercept(o, FAST, V_RED, 10.0)), limit) for o in OBS]
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.all(np.abs(got) <= limit)
    # blue ahead of red's nose, coming at it: intercept at (0.5, 0), straight on
    assert red.act([[1.0, 0.0, math.pi]])[0] == pytest.approx(0.0, abs=1e-12)
    # abeam: aim (1, 0) is pi/4 off the nose -> red's full left turn
    assert red.act([[0.0, 1.0, 3 * math.pi / 2]])[0] == pytest.approx(limit)
    # horizon 0 is the greedy shooter
    np.testing.assert_array_equal(
        LeadPursuitRed(horizon=0.0, config=CFG).act(OBS), GreedyShooter("red", config=CFG).act(OBS)
    )


@pytest.mark.parametrize(
    "law",
    [
        PurePursuit("slow"),
        LeadPursuit("fast"),
        LeadPursuit("slow"),
        LagPursuit(),
        ProportionalNavigation(),
        BrakeAndTurn(),
    ],
)
def test_laws_play_the_canonical_suite(law):
    starts = suites.to_states(suites.canonical())
    for red in (None, LeadPursuitRed(config=CFG)):
        first = rollout.play(starts, law, CFG, red=red)
        again = rollout.play(starts, law, CFG, red=red)
        np.testing.assert_array_equal(first.outcome, again.outcome)
        np.testing.assert_array_equal(first.steps, again.steps)
