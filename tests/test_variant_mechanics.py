"""The variant fields of EngagementConfig: the tie rule, red's action forms, observation noise.

docs/rules.md, "One time step" (the tie rule), "Red's action" (the discrete forms and the
quantized greedy shooter), "Observations" (the noise) and "Presets" (the fields, their
defaults and their validation). At their defaults the fields change nothing: the last tests
replay leaderboard rows bit for bit.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import gs_marl
from gs_marl import kernel, rollout, suites
from gs_marl.config import make_config
from gs_marl.envs.gymnasium_env import GreedyShooterEnv
from gs_marl.envs.vector import GreedyShooterVectorEnv
from gs_marl.kernel import Outcome
from gs_marl.policies import GreedyShooter, RandomPolicy
from gs_marl.scoring.evaluate import trajectory_hashes

PI = math.pi
TWO_PI = 2 * PI
ROOT = Path(__file__).resolve().parents[1]
ORIGIN = (0.0, 0.0, 0.0)


def _one_step(cfg, blue, red, blue_action, red_action):
    env = gs_marl.parallel_env(preset=cfg)
    env.reset(options={"blue": blue, "red": red})
    step = env.step({"blue_0": blue_action, "red_0": red_action})
    return env, step


# --------------------------------------------------------------------- the tie rule
# Blue at the origin heading +x, red 0.3 m ahead heading back at it (not a firing start:
# 0.3 > range 0.25). Blue "slow, straight" (action 2) reaches (0.05, 0); red straight at 0.1
# reaches (0.2, 0): 0.15 m apart, each dead on the other's nose, so both can fire.
TIE_BLUE, TIE_RED = (0.0, 0.0, 0.0), (0.3, 0.0, PI)


@pytest.mark.parametrize("scheme", ["paper", "zero_sum"])
def test_both_firing_is_a_tie_under_ties_draw_and_reds_win_by_default(scheme):
    for ties, outcome, rewards in (
        ("red", Outcome.RED_WIN, (-1.0 if scheme == "zero_sum" else 0.0, 1.0)),
        ("draw", Outcome.TIE, (0.0, 0.0)),
    ):
        cfg = make_config("reference", ties=ties, reward_scheme=scheme)
        env, (obs, rew, term, trunc, info) = _one_step(cfg, TIE_BLUE, TIE_RED, 2, 0.0)
        np.testing.assert_array_equal(
            env.state(), [0.05, 0.0, 0.0, 0.3 + 0.1 * math.cos(PI), 0.1 * math.sin(PI), PI]
        )
        assert info["blue_0"] == {"outcome": outcome, "step": 1}
        assert (rew["blue_0"], rew["red_0"]) == rewards
        assert term == {"blue_0": True, "red_0": True} and trunc == {"blue_0": False, "red_0": False}
        assert env.agents == []
        # the Gymnasium env (red's greedy turn here is 0: blue dead ahead) and the vector env
        genv = GreedyShooterEnv(preset=cfg)
        genv.reset(options={"blue": TIE_BLUE, "red": TIE_RED})
        _, r, te, tr, inf = genv.step(2)
        assert (inf["outcome"], r, te, tr) == (outcome, rewards[0], True, False)
        venv = GreedyShooterVectorEnv(num_envs=2, preset=cfg)
        venv.reset(options={"blue": TIE_BLUE, "red": TIE_RED})
        _, r, te, tr, inf = venv.step(np.array([2, 2]))
        assert inf["outcome"].tolist() == [outcome] * 2 and r.tolist() == [rewards[0]] * 2
        assert te.tolist() == [True, True] and tr.tolist() == [False, False]


def test_outcome_rule_takes_the_tie_rule():
    both, t = np.array([True, True, False, False]), np.array([5, 5, 5, 100])
    red = np.array([True, False, False, False])
    for ties, first in (("red", Outcome.RED_WIN), ("draw", Outcome.TIE)):
        cfg = make_config("reference", ties=ties)
        assert kernel.outcomes(both, red, t, cfg).tolist() == [
            first,
            Outcome.BLUE_WIN,
            Outcome.NONE,
            Outcome.DRAW,
        ]
        assert kernel.outcome_one(True, True, 1, 100, ties == "draw") == first
    assert Outcome.TIE == 4


# --------------------------------------------------------------------- red's action forms
def test_discrete_index_is_the_linspace_turn_at_red_speed():
    # K = 5 in reference (R = pi/12): index 3 is linspace(-R, R, 5)[3] = R/2 = pi/24
    cfg = make_config("reference", red_actions="discrete", red_turn_count=5)
    turn = np.linspace(-PI / 12, PI / 12, 5)[3]
    assert turn == pytest.approx(PI / 24, abs=1e-16)
    red = (0.0, 0.0, PI / 2)
    env, (obs, *_rest) = _one_step(cfg, (1.0, 0.0, 0.0), red, 7, 3)
    hr = (PI / 2 + turn) % TWO_PI
    np.testing.assert_array_equal(env.state(), [1.1, 0.0, 0.0, 0.1 * math.cos(hr), 0.1 * math.sin(hr), hr])
    assert env.action_space("red_0") == gym.spaces.Discrete(5)
    # the element rule is numpy's linspace bit for bit, for every K and index
    for limit in (PI / 12, PI / 6, 0.3, 1.0, PI):
        for count in range(2, 26):
            c = make_config("reference", red_turn_limit=limit, red_actions="discrete", red_turn_count=count)
            turns, speeds = kernel.red_controls(np.arange(count), c)
            np.testing.assert_array_equal(turns, np.linspace(-limit, limit, count))
            assert np.all(speeds == c.red_speed)
    # the default K = 9 has the straight turn, exactly
    turns, _ = kernel.red_controls(np.arange(9), make_config(red_actions="discrete"))
    assert turns[4] == 0.0 and turns[0] == -PI / 12 and turns[8] == PI / 12


def test_blue_form_red_action_is_blues_mapping():
    # reference: red_speed 0.1 = max(blue_speeds), R = pi/12 = 2 * blue_turn_step
    cfg = make_config("reference", red_actions="blue")
    env, _ = _one_step(cfg, (1.0, 0.0, 0.0), (0.0, 0.0, PI / 2), 7, 1)  # 1: -pi/24, slow 0.05
    hr = PI / 2 - PI / 24
    np.testing.assert_allclose(
        env.state(), [1.1, 0.0, 0.0, 0.05 * math.cos(hr), 0.05 * math.sin(hr), hr], rtol=0, atol=1e-15
    )
    assert env.action_space("red_0") == gym.spaces.Discrete(10)
    turns, speeds = kernel.red_controls(np.arange(10), cfg)
    blue_turns, blue_speeds = kernel.blue_controls(np.arange(10), cfg)
    np.testing.assert_array_equal(turns, blue_turns)
    np.testing.assert_array_equal(speeds, blue_speeds)
    env, _ = _one_step(cfg, (1.0, 0.0, 0.0), ORIGIN, 7, 9)  # 9: +pi/12 fast
    np.testing.assert_array_equal(
        env.state()[3:], [0.1 * math.cos(PI / 12), 0.1 * math.sin(PI / 12), PI / 12]
    )


def test_faster_red_moves_at_its_speed():
    cfg = make_config("reference", red_speed=0.12)
    env, _ = _one_step(cfg, (1.0, 0.0, 0.0), ORIGIN, 2, 0.0)
    np.testing.assert_array_equal(env.state(), [1.05, 0.0, 0.0, 0.12, 0.0, 0.0])
    assert cfg.position_bound == pytest.approx(5 + 100 * (0.1 + 0.12))
    r = rollout.play(
        suites.to_states(suites.canonical()), GreedyShooter("blue", config=cfg), cfg, record=True
    )
    steps = np.diff(r.states[:, :, 3:5], axis=0)
    moved = np.hypot(steps[..., 0], steps[..., 1])[
        np.arange(r.states.shape[0] - 1)[:, None] < r.steps[None, :]
    ]
    np.testing.assert_allclose(moved, 0.12, rtol=0, atol=1e-12)


def _reference_greedy(obs, cfg):
    """Nearest turn of red's set to the pursuit turn, ties to the lower one (np.argmin's first)."""
    pursuit = kernel.pursuit_turn(obs, cfg.red_turn_limit)
    if cfg.red_actions == "blue":
        actions = np.arange(5, 10)
    else:
        actions = np.arange(cfg.red_turn_count)
    turns, _ = kernel.red_controls(actions, cfg)
    return actions[np.argmin(np.abs(turns[None, :] - pursuit[:, None]), axis=1)]


DISCRETE_FORMS = [
    dict(red_actions="discrete"),
    dict(red_actions="discrete", red_turn_count=4),
    dict(red_actions="discrete", red_turn_count=2),
    dict(red_actions="blue"),
]


@pytest.mark.parametrize("fields", DISCRETE_FORMS, ids=lambda f: ",".join(map(str, f.values())))
def test_quantized_greedy_shooter_is_the_nearest_turn_and_the_kernels_own(fields):
    cfg = make_config("reference", **fields)
    rng = np.random.default_rng(4)
    obs = np.column_stack([rng.normal(0, 1, 4000), rng.normal(0, 1, 4000), rng.uniform(0, TWO_PI, 4000)])
    got = GreedyShooter("red", config=cfg).act(obs)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, _reference_greedy(obs, cfg))
    # whole games: the kernel's built-in greedy red (red_turn=None) and the policy agree
    starts = np.concatenate([suites.to_states(suites.canonical()), suites.training_starts(rng, 300, cfg)])
    blue = RandomPolicy("blue", seed=2, config=cfg)
    played = rollout.play(starts, blue, cfg, red=GreedyShooter("red", config=cfg), record=True)
    blue.reset()
    state, n = starts.copy(), starts.shape[0]
    t, outcome = np.zeros(n, np.int64), np.zeros(n, np.int8)
    blue_obs, red_obs = kernel.observe(state)
    for k in range(played.blue_actions.shape[0]):
        a = blue.act(blue_obs)
        np.testing.assert_array_equal(a, played.blue_actions[k])
        kernel.step_actions_inplace(state, t, outcome, a, cfg, None, blue_obs, red_obs)
        np.testing.assert_array_equal(state, played.states[k + 1])
    np.testing.assert_array_equal(outcome, played.outcome)
    np.testing.assert_array_equal(t, played.steps)
    # the Gymnasium env's fused red and GreedyShooter as its red_policy: one game, same steps
    fused = GreedyShooterEnv(preset=cfg)
    given = GreedyShooterEnv(preset=cfg, red_policy=GreedyShooter("red", config=cfg))
    o1, _ = fused.reset(seed=3)
    o2, _ = given.reset(seed=3)
    done = False
    while not done:
        np.testing.assert_array_equal(o1, o2)
        o1, r1, te, tr, i1 = fused.step(5)
        o2, r2, _, _, i2 = given.step(5)
        assert (r1, i1) == (r2, i2)
        done = te or tr


def test_quantized_tie_goes_to_the_clockwise_turn():
    # K = 2: turns -R and +R; blue dead ahead gives pursuit turn 0, equally far from both
    cfg = make_config("reference", red_actions="discrete", red_turn_count=2)
    ahead = np.array([[1.0, 0.0, PI]])  # red at (1, 0) in blue's frame heading back at blue
    assert kernel.pursuit_turn(ahead, cfg.red_turn_limit)[0] == 0.0
    assert GreedyShooter("red", config=cfg).act(ahead).tolist() == [0]
    assert (
        kernel.greedy_red_action_one(
            1.0, 0.0, PI, kernel.RED_DISCRETE, cfg.red_turn_limit, 2, cfg.blue_turn_step
        )
        == 0.0
    )
    blue = make_config("reference", red_actions="blue")
    assert GreedyShooter("red", config=blue).act(ahead).tolist() == [7]  # fast, straight


@pytest.mark.parametrize(
    "fields", DISCRETE_FORMS[:1] + DISCRETE_FORMS[3:], ids=lambda f: ",".join(map(str, f.values()))
)
def test_discrete_red_actions_are_checked_strictly(fields):
    cfg = make_config("reference", **fields)
    count = cfg.red_action_count
    env = gs_marl.parallel_env(preset=cfg)
    env.reset(seed=0)
    before = env.state()
    for bad in (
        1.0,
        np.float64(2.0),
        True,
        np.bool_(False),
        float("nan"),
        -1,
        count,
        np.array([0.5]),
        "3",
        None,
        [1, 2],
    ):
        with pytest.raises((TypeError, ValueError), match="red_0"):
            env.step({"blue_0": 7, "red_0": bad})
        np.testing.assert_array_equal(env.state(), before)
        assert env.steps == 0
    for good in (0, np.int64(count - 1), np.array([1]), np.int32(2)):
        e = gs_marl.parallel_env(preset=cfg)
        e.reset(seed=0)
        e.step({"blue_0": 7, "red_0": good})
        assert e.steps == 1
    for bad in (np.zeros(3), np.array([0, count, 1]), np.array([-1, 0, 0]), np.ones(3, bool)):
        with pytest.raises(ValueError, match="red action"):
            rollout.check_red_actions(bad, 3, cfg)
    np.testing.assert_array_equal(rollout.check_red_actions([0, 1, count - 1], 3, cfg), [0, 1, count - 1])
    starts = suites.to_states(suites.canonical())[:3]
    with pytest.raises(ValueError, match="red action"):
        rollout.play(
            starts, GreedyShooter("blue", config=cfg), cfg, red=lambda o: 0.0
        )  # a turn is not an action of a discrete form
    genv = GreedyShooterEnv(preset=cfg, red_policy=lambda o: 0.5)
    genv.reset(seed=0)
    with pytest.raises(ValueError, match="red action"):
        genv.step(7)
    venv = GreedyShooterVectorEnv(num_envs=3, preset=cfg, red_policy=RandomPolicy("red", seed=1, config=cfg))
    venv.reset(seed=0)
    venv.step(np.full(3, 7))


def test_random_red_plays_its_form():
    cfg = make_config("reference", red_actions="discrete", red_turn_count=3)
    a = RandomPolicy("red", seed=0, config=cfg).act(np.zeros((500, 3)))
    assert a.dtype == np.int64 and set(a.tolist()) == {0, 1, 2}


# --------------------------------------------------------------------- observation noise
NOISY = dict(obs_noise_position=0.05, obs_noise_heading=0.1)


class _Recording:
    """A policy that records the actions of the policy it wraps."""

    def __init__(self, policy):
        self.policy, self.side, self.log = policy, policy.side, []

    def act(self, obs):
        a = self.policy.act(obs)
        self.log.append(np.array(a))
        return a


class _Replay:
    def __init__(self, log, side):
        self.log, self.side, self.k = log, side, 0

    def act(self, obs):
        a = self.log[self.k]
        self.k += 1
        return a


def test_noisy_observations_are_seeded_and_the_game_is_the_true_one():
    cfg = make_config("reference", **NOISY)
    clean = make_config("reference")

    def play(seed):
        env = gs_marl.parallel_env(preset=cfg)
        obs, _ = env.reset(seed=seed)
        blue, red = RandomPolicy("blue", seed=5, config=cfg), GreedyShooter("red", config=cfg)
        log = [obs]
        start = env.state()
        moves, infos, errors = [], [], []
        while env.agents:
            true_blue, true_red = kernel.observe(env.state())
            errors.append(np.concatenate([obs["blue_0"] - true_blue[0], obs["red_0"] - true_red[0]]))
            move = {
                "blue_0": int(blue.act(obs["blue_0"][None])[0]),
                "red_0": float(red.act(obs["red_0"][None])[0]),
            }
            obs, rew, term, trunc, info = env.step(move)
            moves.append(move)
            infos.append((env.state(), rew, term, trunc, info))
            log.append(obs)
        return start, log, moves, infos, np.array(errors)

    start, log, moves, infos, errors = play(11)
    _, log2, moves2, infos2, _ = play(11)
    assert moves == moves2
    for a, b in zip(log, log2):
        np.testing.assert_array_equal(a["blue_0"], b["blue_0"])
        np.testing.assert_array_equal(a["red_0"], b["red_0"])
    assert not np.array_equal(play(12)[1][0]["blue_0"], log[0]["blue_0"])
    assert np.all(errors != 0)
    assert np.all(np.abs(errors[:, [0, 1, 3, 4]]) < 0.05 * 6)
    heading = (errors[:, [2, 5]] + PI) % TWO_PI - PI
    assert np.all(np.abs(heading) < 0.1 * 6)
    # the same true start and actions in the noise-free game: the same game, step for step
    env = gs_marl.parallel_env(preset=clean)
    env.reset(options={"blue": start[:3], "red": start[3:]})
    for move, (state, rew, term, trunc, info) in zip(moves, infos):
        _, r2, te2, tr2, i2 = env.step(move)
        np.testing.assert_array_equal(env.state(), state)
        assert (r2, te2, tr2, i2) == (rew, term, trunc, info)
    assert not env.agents


def test_noisy_greedy_red_errs_in_the_gymnasium_env_and_rules_stay_true():
    cfg = make_config("reference", obs_noise_position=0.2, obs_noise_heading=0.3)
    red = _Recording(GreedyShooter("red", config=cfg))
    noisy = GreedyShooterEnv(preset=cfg, red_policy=red)
    obs, _ = noisy.reset(seed=8)
    assert noisy.observation_space.contains(obs)
    start = noisy.state()
    steps, done = [], False
    while not done:
        obs, r, te, tr, info = noisy.step(7)
        assert noisy.observation_space.contains(obs)
        steps.append((noisy.state(), r, te, tr, info))
        done = te or tr
    # the fused noisy default plays the same game (same draws, the policy on red's noisy obs)
    default = GreedyShooterEnv(preset=cfg)
    default.reset(seed=8)
    for state, r, te, tr, info in steps:
        assert default.step(7)[1:] == (r, te, tr, info)
        np.testing.assert_array_equal(default.state(), state)
    # replayed without noise from the same true start with red's recorded actions
    clean = GreedyShooterEnv(preset="reference", red_policy=_Replay(red.log, "red"))
    clean.reset(options={"blue": start[:3], "red": start[3:]})
    errs = []
    for state, r, te, tr, info in steps:
        true_red = kernel.observe(clean.state())[1]
        errs.append(float(red.log[len(errs)][0] - kernel.pursuit_turn(true_red, cfg.red_turn_limit)[0]))
        assert clean.step(7)[1:] == (r, te, tr, info)
        np.testing.assert_array_equal(clean.state(), state)
    assert any(abs(e) > 1e-6 for e in errs)  # the noisy shooter does not play the true pursuit


def test_noisy_observations_stay_in_the_box():
    cfg = make_config("reference", obs_noise_position=100.0, obs_noise_heading=10.0)
    check_env(GreedyShooterEnv(preset=cfg), skip_render_check=True)
    env = gs_marl.parallel_env(preset=cfg)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        for agent in ("blue_0", "red_0"):
            assert env.observation_space(agent).contains(obs[agent])
            assert np.max(np.abs(obs[agent][:2])) <= cfg.position_bound
        if not env.agents:
            break
        obs, *_ = env.step({"blue_0": 7, "red_0": 0.0})
    venv = GreedyShooterVectorEnv(num_envs=64, preset=cfg)
    obs, _ = venv.reset(seed=0)
    for _ in range(30):
        assert venv.observation_space.contains(obs)
        obs, *_ = venv.step(np.full(64, 7))


def test_noisy_vector_env_and_rollout_are_seeded_and_true():
    cfg = make_config("reference", **NOISY)

    def vec(seed):
        venv = GreedyShooterVectorEnv(num_envs=16, preset=cfg)
        out = [venv.reset(seed=seed)[0]]
        for k in range(150):
            obs, r, te, tr, info = venv.step(np.full(16, k % 10))
            out += [obs, r, info["outcome"], venv.world_state()]
        return out

    a, b = vec(3), vec(3)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(vec(4)[0], a[0])

    starts = suites.to_states(suites.canonical())
    blue = GreedyShooter("blue", config=cfg)
    first = rollout.play(starts, blue, cfg, record=True)
    default = trajectory_hashes(first)
    assert trajectory_hashes(rollout.play(starts, blue, cfg, record=True, rng=0)) == default
    assert (
        trajectory_hashes(rollout.play(starts, blue, cfg, record=True, rng=np.random.default_rng(0)))
        == default
    )
    other = rollout.play(starts, blue, cfg, record=True, rng=1)
    assert trajectory_hashes(other) != default
    # the noisy game's actions replayed without noise: the same states, outcomes and steps
    clean = make_config("reference")
    replay = rollout.play(
        starts,
        _Replay(list(first.blue_actions), "blue"),
        clean,
        red=_Replay(list(first.red_actions), "red"),
        record=True,
    )
    np.testing.assert_array_equal(replay.states, first.states)
    np.testing.assert_array_equal(replay.outcome, first.outcome)
    np.testing.assert_array_equal(replay.steps, first.steps)
    # and noise changed the play: the noise-free greedy game differs somewhere
    plain = rollout.play(starts, blue, clean, record=True)
    assert trajectory_hashes(plain) != default


# --------------------------------------------------------------------- the API tests
FORMS = [
    dict(ties="draw"),
    dict(red_actions="discrete"),
    dict(red_actions="discrete", red_turn_count=3),
    dict(red_actions="blue"),
    dict(red_speed=0.12),
    NOISY,
    dict(ties="draw", red_actions="blue", **NOISY),
]


@pytest.mark.parametrize("fields", FORMS, ids=lambda f: ",".join(f"{k}={v}" for k, v in f.items()))
def test_api_checks_pass_for_each_variant_form(fields):
    cfg = make_config("reference", **fields)
    parallel_api_test(gs_marl.parallel_env(preset=cfg), num_cycles=200)
    check_env(GreedyShooterEnv(preset=cfg), skip_render_check=True)
    venv = gym.make_vec(
        "gs_marl/GreedyShooter-v0", num_envs=8, vectorization_mode="vector_entry_point", preset=cfg
    )
    obs, _ = venv.reset(seed=0)
    for _ in range(120):
        obs, *_ = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs)


# --------------------------------------------------------------------- validation
BAD = [
    ("ties", "blue"),
    ("ties", None),
    ("ties", 1),
    ("red_actions", "continuous"),
    ("red_actions", None),
    ("red_turn_count", 1),
    ("red_turn_count", 0),
    ("red_turn_count", 2.5),
    ("red_turn_count", True),
    ("red_turn_count", "9"),
    ("obs_noise_position", -0.1),
    ("obs_noise_heading", -1e-9),
    ("obs_noise_position", math.nan),
    ("obs_noise_heading", math.inf),
    ("obs_noise_heading", True),
    ("targeting_half_angle", 3.2),
    ("red_turn_limit", 3.5),
    ("blue_turn_step", -0.1),
    ("red_speed", 0.0),
    ("max_steps", 0),
]


@pytest.mark.parametrize("name,value", BAD, ids=lambda x: repr(x))
def test_bad_variant_values_raise_naming_the_field(name, value):
    with pytest.raises(ValueError, match=name):
        make_config("reference", **{name: value})
    with pytest.raises(ValueError, match=name):
        gs_marl.parallel_env(**{name: value})


def test_inert_and_inconsistent_red_forms_are_errors():
    for form in ("turn", "blue"):
        with pytest.raises(ValueError, match="red_turn_count"):
            make_config("reference", red_actions=form, red_turn_count=5)
    make_config("reference", red_actions="discrete", red_turn_count=5)
    with pytest.raises(ValueError, match=r"red_speed.*0\.12"):
        make_config("reference", red_actions="blue", red_speed=0.12)
    with pytest.raises(ValueError, match="red_turn_limit"):
        make_config("paper", red_actions="blue", red_turn_limit=PI / 12)
    symmetric = make_config("paper", red_actions="blue")  # paper: R = pi/6 = 2 * pi/12
    assert symmetric.red_action_count == 10
    with pytest.raises(ValueError, match="red_speed"):
        make_config("reference", red_actions="blue", blue_speeds=(0.05, 0.12))


def test_variant_fields_at_their_defaults_keep_the_hash():
    ref, paper = make_config("reference"), make_config("paper")
    # the hashes the leaderboard's rows carry (leaderboard/results.csv, column config_hash)
    with open(ROOT / "leaderboard" / "results.csv", newline="") as f:
        by_preset = {(row["preset"], row["track"]): row["config_hash"] for row in csv.DictReader(f)}
    assert by_preset[("reference", "canonical")] == ref.config_hash()
    assert by_preset[("paper", "paper")] == paper.config_hash()
    explicit = make_config(
        "reference",
        ties="red",
        red_actions="turn",
        red_turn_count=9,
        obs_noise_position=0.0,
        obs_noise_heading=0.0,
    )
    assert explicit.config_hash() == ref.config_hash() and explicit == ref
    hashes = {make_config("reference", **f).config_hash() for f in FORMS}
    assert len(hashes) == len(FORMS) and ref.config_hash() not in hashes
    assert (ref.red_action_count, ref.observation_noise) == (None, False)


@pytest.mark.parametrize("track,preset", [("canonical", "reference"), ("paper", "paper")])
def test_defaults_replay_the_leaderboard_rows_bit_for_bit(track, preset):
    # the pure_pursuit submission (baselines/pure_pursuit: GreedyShooter blue, fast) against
    # the greedy shooter: each case's outcome, steps and trajectory hash as on the board
    with open(ROOT / "leaderboard" / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["submission"] == "pure_pursuit" and r["track"] == track]
    assert len(rows) == 80
    cfg = make_config(preset)
    played = rollout.play(
        suites.to_states(suites.canonical()),
        GreedyShooter(side="blue", preset="reference", speed="fast"),
        cfg,
        record=True,
    )
    names = {1: "blue_win", 2: "red_win", 3: "draw"}
    got = [
        (names[int(o)], str(int(s)), h)
        for o, s, h in zip(played.outcome, played.steps, trajectory_hashes(played))
    ]
    assert got == [(r["outcome"], r["steps"], r["trajectory_hash"]) for r in rows]
