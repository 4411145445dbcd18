"""The rules of docs/rules.md, played through the envs, and the page's tables checked.

Each test cites the section of docs/rules.md it checks. Expected poses are computed by hand
from the formulas with the angles written out; the companion trajectories are the recorded
games of docs/rules.md, "Recorded games" (tests/data/companion_trajectories.json, pinned by
its SHA-256).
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
DATA_SHA256 = "e38daaeb85b357729cdeecb07083084f39e5b289dc19b584181e9df6217db9e0"
OUTCOMES = {"blue_win": Outcome.BLUE_WIN, "red_win": Outcome.RED_WIN, "draw": Outcome.DRAW}
STILL = np.zeros(1)  # red flies straight


def _parallel(preset="reference", **overrides):
    return gs_marl.parallel_env(preset=preset, **overrides)


def test_two_steps_by_hand():
    """docs/rules.md, "One time step" and "Blue's actions": reference preset, greedy red.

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
    np.testing.assert_allclose(
        env.state(), [xb1, yb1, 23 * PI / 12, xr1, yr1, 5 * PI / 12], rtol=0, atol=1e-12
    )
    obs, reward, terminated, truncated, info = env.step(8)
    xb2, yb2 = xb1 + 0.1 * math.cos(PI / 24), yb1 - 0.1 * math.sin(PI / 24)
    xr2, yr2 = xr1 + 0.05, yr1 + 0.1 * math.sin(PI / 3)
    np.testing.assert_allclose(env.state(), [xb2, yb2, 47 * PI / 24, xr2, yr2, PI / 3], rtol=0, atol=1e-12)
    assert info == {"outcome": 0, "step": 2} and not terminated and not truncated
    # docs/rules.md, "Observations": blue's pose in red's frame
    c, s = math.cos(PI / 3), math.sin(PI / 3)
    expected_obs = [
        c * (xb2 - xr2) + s * (yb2 - yr2),
        c * (yb2 - yr2) - s * (xb2 - xr2),
        47 * PI / 24 - PI / 3,
    ]
    np.testing.assert_allclose(obs, expected_obs, rtol=0, atol=1e-12)


def test_paper_preset_blue_turns():
    """docs/rules.md, "Presets": in `paper` blue's turns are 0, +-pi/12, +-pi/6; 4 is +pi/6 slow."""
    env = _parallel("paper")
    env.reset(options={"blue": (3.0, 0.0, 0.0), "red": (0.0, 0.0, PI)})
    env.step({"blue_0": 4, "red_0": STILL})
    np.testing.assert_allclose(
        env.state()[:3], [3 + 0.05 * math.cos(PI / 6), 0.05 * math.sin(PI / 6), PI / 6], rtol=0, atol=1e-12
    )


def test_blue_win():
    """docs/rules.md, "One time step", step 6: blue can fire, red cannot -> blue wins (a
    termination); docs/rules.md, "Rewards": 1 to blue.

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
    """docs/rules.md, "One time step", step 6: the mirror game, red behind blue -> red wins;
    the paper scheme gives red 1 (docs/rules.md, "Rewards")."""
    env = _parallel()
    env.reset(options={"blue": (0.0, 0.0, PI / 2), "red": (-0.3, 0.1, 0.0)})
    obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": STILL})
    assert info["red_0"] == {"outcome": Outcome.RED_WIN, "step": 1}
    assert rew == {"blue_0": 0.0, "red_0": 1.0} and term["blue_0"] and not trunc["blue_0"]


def test_both_can_fire_goes_to_red():
    """docs/rules.md, "One time step", step 6: red can fire -> red wins, both can fire included.

    Head-on at 0.4 m, both fly 0.1 straight: 0.2 m apart, each dead ahead of the other."""
    env = _parallel()
    env.reset(options={"blue": (0.2, 0.0, PI), "red": (-0.2, 0.0, 0.0)})
    obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": STILL})
    blue_fires, red_fires = kernel.can_fire(env.state(), env.config)
    assert blue_fires[0] and red_fires[0]
    assert info["blue_0"]["outcome"] == Outcome.RED_WIN and rew["red_0"] == 1.0 and term["red_0"]


@pytest.mark.parametrize("greedy_red", [False, True])
def test_draw_at_step_100(greedy_red):
    """docs/rules.md, "One time step", step 6: no win by t = max_steps = 100 -> a draw, a
    truncation, reward 0."""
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
    """docs/rules.md, "One time step", step 5: `dist < range` is strict. Blue exactly 0.25 m
    dead ahead of red (and red dead ahead of blue) is not a firing state; 0.2499 m is."""
    env = _parallel()
    env.reset(options={"blue": (0.25, 0.0, PI), "red": (0.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="firing state"):
        env.reset(options={"blue": (0.2499, 0.0, PI), "red": (0.0, 0.0, 0.0)})


# --------------------------------------------------------------------- recorded games
def _companion():
    raw = DATA.read_bytes()
    assert hashlib.sha256(raw).hexdigest() == DATA_SHA256
    return json.loads(raw)


def test_recorded_games_file():
    """docs/rules.md, "Recorded games": 12 games per preset, each with every field, one state
    per action, and the step count its number of actions (the SHA-256 pin is in _companion)."""
    data = _companion()
    assert sorted(data) == ["about", "paper", "reference"]
    assert [len(data[p]) for p in ("reference", "paper")] == [12, 12]
    for game in data["reference"] + data["paper"]:
        assert sorted(game) == ["actions", "blue", "outcome", "red", "states", "steps"]
        assert len(game["actions"]) == len(game["states"]) == game["steps"]
        assert game["red"][:2] == [0.0, 0.0]


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_companion_trajectories(preset):
    """docs/rules.md, "Recorded games": every state within 1e-9, outcome and step count exact,
    both through the Gymnasium env (red fused in the kernel) and the ParallelEnv with red played by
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
            obs, _, pterm, ptrunc, pinfo = par.step({"blue_0": action, "red_0": red.act(obs["red_0"][None])})
            np.testing.assert_allclose(par.state(), expected[k], rtol=0, atol=1e-9)
            last = k == len(game["actions"]) - 1
            assert (term or trunc) == last and (pterm["blue_0"] or ptrunc["blue_0"]) == last
        assert info == pinfo["blue_0"] == {"outcome": OUTCOMES[game["outcome"]], "step": game["steps"]}
        assert trunc == (game["outcome"] == "draw")
    assert counts == {"blue_win": 4, "red_win": 4, "draw": 4}


# --------------------------------------------------------------------- canonical suite
@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_case_41_first_red_turn_is_clockwise(preset):
    """docs/rules.md, "Known facts": case 41 has blue dead astern of red; wrap(-pi) = -pi, so
    red's first heading is pi - R (11*pi/12 reference, 5*pi/6 paper), from the world frame
    (kernel) and from red's own observation (GreedyShooter policy) alike."""
    row = suites.canonical().iloc[40]
    assert int(row["case"]) == 41
    start = {
        "blue": tuple(row[["blue_x", "blue_y", "blue_heading"]]),
        "red": tuple(row[["red_x", "red_y", "red_heading"]]),
    }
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
    """docs/rules.md, "The canonical 80-initialization suite": case 1 and case 80 as stated;
    docs/rules.md, "Known facts": none is a firing state."""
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
        env.reset(
            options={
                "blue": tuple(row[["blue_x", "blue_y", "blue_heading"]]),
                "red": tuple(row[["red_x", "red_y", "red_heading"]]),
            }
        )


@pytest.mark.parametrize(
    "preset, red, blue_slow, blue_fast", [("reference", 0.382, 0.191, 0.382), ("paper", 0.191, 0.095, 0.191)]
)
def test_turn_radii(preset, red, blue_slow, blue_fast):
    """docs/rules.md, "Known facts": the radii of the turn-radius table; slow blue turns on half
    red's radius."""
    cfg = gs_marl.make_config(preset)
    widest = 2 * cfg.blue_turn_step
    assert widest == cfg.red_turn_limit and cfg.blue_speeds[1] == cfg.red_speed
    assert cfg.red_speed / cfg.red_turn_limit == pytest.approx(red, abs=1e-3)
    assert cfg.blue_speeds[0] / widest == pytest.approx(blue_slow, abs=1e-3)
    assert cfg.blue_speeds[1] / widest == pytest.approx(blue_fast, abs=1e-3)


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_first_red_turn_of_every_canonical_case(preset):
    """docs/rules.md, "Known facts": red's first turn is 0 in cases 1-40 (blue on its nose;
    within 1e-15 from red's own observation) and exactly -R in cases 41-80 (blue on its tail)."""
    cfg = gs_marl.make_config(preset)
    _, red_obs = kernel.observe(suites.to_states(suites.canonical()))
    turns = GreedyShooter("red", config=cfg).act(red_obs)
    assert np.abs(turns[:40]).max() < 1e-15 and (turns[40:] == -cfg.red_turn_limit).all()


def test_reversal_convention_where_the_world_formula_turns_the_other_way():
    """docs/rules.md, "Known facts": red heading 0, blue exactly on its tail at (-d, 0): the
    world-frame float64 formula gives +pi (a counter-clockwise turn); gs-marl turns -R."""
    bearing = math.atan2(0.0, -0.7) - 0.0
    assert math.atan2(math.sin(bearing), math.cos(bearing)) == PI
    env = GreedyShooterEnv()
    env.reset(options={"blue": (-0.7, 0.0, 0.0), "red": (0.0, 0.0, 0.0)})
    env.step(2)
    assert env.state()[5] == pytest.approx(2 * PI - env.config.red_turn_limit, abs=1e-12)


def _play(start, actions, cfg):
    """States after each step until the game ends, and (outcome, steps)."""
    state, t, outcome = start[None].copy(), np.zeros(1, np.int64), np.zeros(1, np.int8)
    states = []
    for a in actions:
        kernel.step_actions_inplace(state, t, outcome, np.array([a], np.int64), cfg)
        states.append(state[0].copy())
        if outcome[0]:
            break
    return np.array(states), (int(outcome[0]), int(t[0]))


def _mirror_actions(actions):
    return [5 * (a // 5) + 4 - a % 5 for a in actions]


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_canonical_mirror_images(preset):
    """docs/rules.md, "The canonical 80-initialization suite": in cases 1-40, case
    1 + 5*((8 - k) mod 8) + j played with blue's turns negated replays case 1 + 5*k + j
    mirrored in the x-axis; in cases 41-80 red's first turn is clockwise in both, so it does not."""
    cfg = gs_marl.make_config(preset)
    starts = suites.to_states(suites.canonical())
    rng = np.random.default_rng(11)
    for k in range(8):
        for j in range(5):
            case, image = 5 * k + j, 5 * ((8 - k) % 8) + j  # 0-based rows
            actions = rng.integers(0, 10, 100).tolist()
            ours, result = _play(starts[case], actions, cfg)
            theirs, image_result = _play(starts[image], _mirror_actions(actions), cfg)
            assert result == image_result
            np.testing.assert_allclose(theirs[:, [1, 4]], -ours[:, [1, 4]], rtol=0, atol=1e-9)
            headings = (-ours[:, [2, 5]]) % (2 * PI)
            gap = np.abs((theirs[:, [2, 5]] - headings + PI) % (2 * PI) - PI)
            assert gap.max() < 1e-9
            ours, _ = _play(starts[40 + case], actions[:1], cfg)
            theirs, _ = _play(starts[40 + image], _mirror_actions(actions[:1]), cfg)
            assert ours[0, 5] == theirs[0, 5] == pytest.approx(PI - cfg.red_turn_limit, abs=1e-12)


# --------------------------------------------------------------------- the page's tables
RULES = Path(__file__).resolve().parents[1] / "docs" / "rules.md"


def _section(title: str) -> str:
    text = RULES.read_text(encoding="utf-8")
    head = f"\n## {title}\n"
    assert head in text, f"docs/rules.md has no section {title!r}"
    body = text.split(head, 1)[1]
    return body.split("\n## ", 1)[0]


def _table(title: str, first_column: str) -> list[list[str]]:
    """Rows (cells without backticks) of the table in section ``title`` whose first header
    cell is ``first_column``."""
    lines = _section(title).splitlines()
    for i, line in enumerate(lines):
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first_column:
            rows = []
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                rows.append([c.strip().strip("`") for c in row.strip().strip("|").split("|")])
            return rows
    raise AssertionError(f"no table with first column {first_column!r} in {title!r}")


def _value(text: str):
    """A table cell as a number, a tuple or a string: literals, pi, + - * / and parentheses."""
    import ast
    import operator

    ops = {
        ast.Add: operator.add,
        ast.Sub: operator.sub,
        ast.Mult: operator.mul,
        ast.Div: operator.truediv,
        ast.USub: operator.neg,
        ast.UAdd: operator.pos,
    }

    def ev(node):
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name) and node.id == "pi":
            return PI
        if isinstance(node, ast.Tuple):
            return tuple(ev(e) for e in node.elts)
        if isinstance(node, ast.BinOp):
            return ops[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp):
            return ops[type(node.op)](ev(node.operand))
        raise ValueError(f"not a table value: {text!r}")

    return ev(ast.parse(text, mode="eval").body)


def test_rules_page_presets_table_is_the_configuration():
    """docs/rules.md, "Presets": one row per EngagementConfig field, with each preset's value."""
    import dataclasses

    rows = {row[0]: row for row in _table("Presets", "field")}
    fields = [f.name for f in dataclasses.fields(gs_marl.EngagementConfig)]
    assert sorted(rows) == sorted(fields)
    for name in fields:
        for column, preset in ((1, "reference"), (2, "paper")):
            assert _value(rows[name][column]) == getattr(gs_marl.PRESETS[preset], name), (name, preset)
    assert (
        gs_marl.make_config("reference").position_bound == gs_marl.make_config("paper").position_bound == 25.0
    )


def test_rules_page_blue_actions_table_is_the_kernel():
    """docs/rules.md, "Blue's actions": each action's turn in both presets and its speed."""
    rows = _table("Blue's actions", "a")
    assert [int(row[0]) for row in rows] == list(range(10))
    for column, preset in ((2, "reference"), (3, "paper")):
        turn, speed = kernel.blue_controls(np.arange(10), gs_marl.make_config(preset))
        assert [_value(row[column]) for row in rows] == pytest.approx(turn.tolist(), abs=1e-15)
        assert [float(row[4].split(",")[1]) for row in rows] == speed.tolist()


def test_rules_page_rewards_table_is_the_envs():
    """docs/rules.md, "Rewards": (blue, red) per outcome and scheme, as the ParallelEnv gives them."""
    from gs_marl.envs.parallel import reward_table

    rows = _table("Rewards", "outcome")
    for column, scheme in ((1, "paper"), (2, "zero_sum")):
        table = reward_table(gs_marl.make_config(reward_scheme=scheme))
        for row in rows:
            assert _value(row[column]) == table[Outcome[row[0]]], (scheme, row[0])
    assert sorted(row[0] for row in rows) == ["BLUE_WIN", "DRAW", "RED_WIN"]


def test_rules_page_canonical_table_is_the_suite():
    """docs/rules.md, "The canonical 80-initialization suite": the table's 80 rows are
    suites.canonical(), and the suite follows the enumeration rule."""
    rows = _table("The canonical 80-initialization suite", "case")
    table = [(int(c), _value(r), _value(b), float(d)) for c, r, b, d in rows]
    suite = suites.canonical()
    assert (suite[["blue_y", "red_x", "red_y"]] == 0).all().all()
    assert table == list(zip(suite["case"], suite["red_heading"], suite["blue_heading"], suite["blue_x"]))
    rule = [
        (1 + 40 * r + 5 * k + j, r * PI, k * PI / 4, d)
        for r in (0, 1)
        for k in range(8)
        for j, d in enumerate((0.5, 0.6, 0.7, 0.8, 0.9))
    ]
    assert table == rule
