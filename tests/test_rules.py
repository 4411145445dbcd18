"""The rules of shared/spec/engagement.md, played through the envs.

Each test cites the spec section it checks. Expected poses are computed by hand from the
spec's formulas with the angles written out; the companion trajectories are the spec's
recorded games (tests/data/companion_trajectories.json, a verbatim copy of
shared/spec/companion_trajectories.json).
"""

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

import gs_marl
from gs_marl import Outcome, kernel, suites
from gs_marl.envs.gymnasium_env import GreedyShooterEnv
from gs_marl.policies import GreedyShooter

PI = math.pi
DATA = Path(__file__).parent / "data" / "companion_trajectories.json"
SPEC_DATA = Path(__file__).resolve().parents[2] / "shared" / "spec" / "companion_trajectories.json"
DATA_SHA256 = "e38daaeb85b357729cdeecb07083084f39e5b289dc19b584181e9df6217db9e0"
OUTCOMES = {"blue_win": Outcome.BLUE_WIN, "red_win": Outcome.RED_WIN, "draw": Outcome.DRAW}
STILL = np.zeros(1)  # red flies straight


def _parallel(preset="reference", **overrides):
    return gs_marl.parallel_env(preset=preset, **overrides)


def test_two_steps_by_hand():
    """Spec "One time step" and "Blue's actions", reference preset, red the greedy shooter.

    Start: blue (1, 0, 0), red (0, 0, pi/2). Step 1: red's bearing to blue is 0, so
    wrap(0 - pi/2) = -pi/2 clips to -R = -pi/12 and red's heading becomes 5*pi/12; blue's
    action 0 is turn -2*pi/24 at the slow 0.05, heading (0 - pi/12) mod 2*pi = 23*pi/12.
    Each then moves along its NEW heading. Step 2: red again turns -pi/12 (to pi/3); blue's
    action 8 is +pi/24 at the fast 0.1, heading 47*pi/24.
    """
    env = GreedyShooterEnv()
    env.reset(options={"blue": (1.0, 0.0, 0.0), "red": (0.0, 0.0, PI / 2)})
    env.step(0)
    xb1, yb1 = 1 + 0.05 * math.cos(PI / 12), -0.05 * math.sin(PI / 12)
    xr1, yr1 = 0.1 * math.cos(5 * PI / 12), 0.1 * math.sin(5 * PI / 12)
    np.testing.assert_allclose(env.state(), [xb1, yb1, 23 * PI / 12, xr1, yr1, 5 * PI / 12],
                               rtol=0, atol=1e-12)
    obs, reward, terminated, truncated, info = env.step(8)
    xb2, yb2 = xb1 + 0.1 * math.cos(PI / 24), yb1 - 0.1 * math.sin(PI / 24)
    xr2, yr2 = xr1 + 0.05, yr1 + 0.1 * math.sin(PI / 3)
    np.testing.assert_allclose(env.state(), [xb2, yb2, 47 * PI / 24, xr2, yr2, PI / 3],
                               rtol=0, atol=1e-12)
    assert info == {"outcome": 0, "step": 2} and not terminated and not truncated
    # "Observations (paper form)": blue's pose in red's frame
    c, s = math.cos(PI / 3), math.sin(PI / 3)
    expected_obs = [c * (xb2 - xr2) + s * (yb2 - yr2), c * (yb2 - yr2) - s * (xb2 - xr2),
                    47 * PI / 24 - PI / 3]
    np.testing.assert_allclose(obs, expected_obs, rtol=0, atol=1e-12)


def test_paper_preset_blue_turns():
    """Spec "Presets": in `paper`, blue's turns are 0, +-pi/12, +-pi/6; action 4 is +pi/6 slow."""
    env = _parallel("paper")
    env.reset(options={"blue": (3.0, 0.0, 0.0), "red": (0.0, 0.0, PI)})
    env.step({"blue_0": 4, "red_0": STILL})
    np.testing.assert_allclose(env.state()[:3], [3 + 0.05 * math.cos(PI / 6), 0.05 * math.sin(PI / 6), PI / 6],
                               rtol=0, atol=1e-12)


def test_blue_win():
    """Spec "Outcome": blue can fire, red cannot -> blue wins (termination), reward 1 to blue.

    Blue (-0.3, 0.1, 0) flies fast to (-0.2, 0.1); red (0, 0, pi/2) flies to (0, 0.1): red is
    0.2 dead ahead of blue; blue is abeam of red, outside red's sector."""
    env = _parallel()
    env.reset(options={"blue": (-0.3, 0.1, 0.0), "red": (0.0, 0.0, PI / 2)})
    obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": STILL})
    assert info["blue_0"] == {"outcome": Outcome.BLUE_WIN, "step": 1}
    assert rew == {"blue_0": 1.0, "red_0": 0.0}
    assert term == {"blue_0": True, "red_0": True} and trunc == {"blue_0": False, "red_0": False}
    assert env.agents == []


def test_red_win():
    """Spec "Outcome": the mirror game, red behind blue -> red wins; paper rewards 1 to red."""
    env = _parallel()
    env.reset(options={"blue": (0.0, 0.0, PI / 2), "red": (-0.3, 0.1, 0.0)})
    obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": STILL})
    assert info["red_0"] == {"outcome": Outcome.RED_WIN, "step": 1}
    assert rew == {"blue_0": 0.0, "red_0": 1.0} and term["blue_0"] and not trunc["blue_0"]


def test_both_can_fire_goes_to_red():
    """Spec "Outcome", first rule: red can fire -> red wins, "this includes both can fire".

    Head-on at 0.4 m, both fly 0.1 straight: 0.2 m apart, each dead ahead of the other."""
    env = _parallel()
    env.reset(options={"blue": (0.2, 0.0, PI), "red": (-0.2, 0.0, 0.0)})
    obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": STILL})
    blue_fires, red_fires = kernel.can_fire(env.state(), env.config)
    assert blue_fires[0] and red_fires[0]
    assert info["blue_0"]["outcome"] == Outcome.RED_WIN and rew["red_0"] == 1.0 and term["red_0"]


@pytest.mark.parametrize("greedy_red", [False, True])
def test_draw_at_step_100(greedy_red):
    """Spec "Outcome": no win by t = max_steps = 100 -> draw, a truncation, reward 0."""
    start = {"blue": (3.0, 0.0, 0.0), "red": (0.0, 0.0, PI)}
    if greedy_red:  # the shooter chases at 0.1, never gaining on blue's fast 0.1
        env = GreedyShooterEnv()
        env.reset(options=start)
        for k in range(1, 101):
            obs, rew, term, trunc, info = env.step(7)
            assert (term, trunc) == (False, k == 100)
        assert info == {"outcome": Outcome.DRAW, "step": 100} and rew == 0.0
        return
    env = _parallel()
    env.reset(options=start)
    for k in range(1, 101):
        obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": STILL})
        assert trunc["blue_0"] == (k == 100) and not term["blue_0"]
    assert info["red_0"] == {"outcome": Outcome.DRAW, "step": 100}
    assert rew == {"blue_0": 0.0, "red_0": 0.0} and env.agents == []


def test_firing_test_is_strict_in_range():
    """Spec "One time step" 3: `dist < range` is strict. Blue exactly 0.25 m dead ahead of
    red (and red dead ahead of blue) is not a firing state; 0.2499 m is."""
    env = _parallel()
    env.reset(options={"blue": (0.25, 0.0, PI), "red": (0.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="firing state"):
        env.reset(options={"blue": (0.2499, 0.0, PI), "red": (0.0, 0.0, 0.0)})


# --------------------------------------------------------------------- recorded games
def _companion():
    raw = DATA.read_bytes()
    assert hashlib.sha256(raw).hexdigest() == DATA_SHA256
    return json.loads(raw)


def test_companion_data_is_the_specs():
    data = _companion()
    assert sorted(data) == ["about", "paper", "reference"]
    assert [len(data[p]) for p in ("reference", "paper")] == [12, 12]
    if SPEC_DATA.exists():  # next to the spec in the workspace; absent in CI
        assert json.loads(SPEC_DATA.read_bytes()) == data


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_companion_trajectories(preset):
    """Spec "Recorded games": every state within 1e-9, outcome and step count exact, both
    through the Gymnasium env (red fused in the kernel) and the ParallelEnv with red played by
    GreedyShooter from its own observation."""
    games = _companion()[preset]
    counts = {o: 0 for o in OUTCOMES}
    for game in games:
        counts[game["outcome"]] += 1
        start = {"blue": game["blue"], "red": game["red"]}
        expected = np.array(game["states"])
        gym_env = GreedyShooterEnv(preset=preset)
        gym_env.reset(options=start)
        par = gs_marl.parallel_env(preset=preset)
        obs, _ = par.reset(options=start)
        red = GreedyShooter("red", config=par.config)
        for k, action in enumerate(game["actions"]):
            _, _, term, trunc, info = gym_env.step(action)
            np.testing.assert_allclose(gym_env.state(), expected[k], rtol=0, atol=1e-9)
            obs, _, pterm, ptrunc, pinfo = par.step(
                {"blue_0": action, "red_0": red.act(obs["red_0"][None])})
            np.testing.assert_allclose(par.state(), expected[k], rtol=0, atol=1e-9)
            last = k == len(game["actions"]) - 1
            assert (term or trunc) == last and (pterm["blue_0"] or ptrunc["blue_0"]) == last
        assert info == pinfo["blue_0"] == {"outcome": OUTCOMES[game["outcome"]], "step": game["steps"]}
        assert trunc == (game["outcome"] == "draw")
    assert counts == {"blue_win": 4, "red_win": 4, "draw": 4}


# --------------------------------------------------------------------- canonical suite
@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_case_41_first_red_turn_is_clockwise(preset):
    """Spec "Known facts": case 41 has blue dead astern of red; wrap(-pi) = -pi, so red's
    first heading is pi - R (11*pi/12 reference, 5*pi/6 paper), from the world frame (kernel)
    and from red's own observation (GreedyShooter policy) alike."""
    row = suites.canonical().iloc[40]
    assert int(row["case"]) == 41
    start = {"blue": tuple(row[["blue_x", "blue_y", "blue_heading"]]),
             "red": tuple(row[["red_x", "red_y", "red_heading"]])}
    expected = {"reference": 11 * PI / 12, "paper": 5 * PI / 6}[preset]
    env = GreedyShooterEnv(preset=preset)
    env.reset(options=start)
    env.step(2)
    assert env.state()[5] == pytest.approx(expected, abs=1e-12)
    par = gs_marl.parallel_env(preset=preset)
    obs, _ = par.reset(options=start)
    turn = GreedyShooter("red", config=par.config).act(obs["red_0"][None])
    assert turn[0] == -par.config.red_turn_limit
    par.step({"blue_0": 2, "red_0": turn})
    assert par.state()[5] == pytest.approx(expected, abs=1e-12)


def test_canonical_table():
    """Spec "The canonical 80-initialization suite": case 1 and case 80 as stated, none firing."""
    suite = suites.canonical()
    assert len(suite) == 80 and list(suite["case"]) == list(range(1, 81))
    first = suite.iloc[0]
    last = suite.iloc[79]
    assert tuple(first[list(suites.POSE_COLUMNS)]) == (0.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert tuple(last[list(suites.POSE_COLUMNS)]) == (0.9, 0.0, 7 * PI / 4, 0.0, 0.0, PI)
    for preset in ("reference", "paper"):
        blue_fires, red_fires = kernel.can_fire(suites.to_states(suite), gs_marl.make_config(preset))
        assert not (blue_fires | red_fires).any()
    env = _parallel()
    for _, row in suite.iterrows():  # every case is a valid exact start
        env.reset(options={"blue": tuple(row[["blue_x", "blue_y", "blue_heading"]]),
                           "red": tuple(row[["red_x", "red_y", "red_heading"]])})


def test_reference_turn_radii():
    """Spec "Known facts": the shooter turns on ~0.38 m in `reference`, slow blue on ~0.19 m."""
    cfg = gs_marl.make_config("reference")
    assert cfg.red_speed / cfg.red_turn_limit == pytest.approx(0.382, abs=1e-3)
    assert cfg.blue_speeds[0] / (2 * cfg.blue_turn_step) == pytest.approx(0.191, abs=1e-3)
