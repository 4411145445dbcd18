"""The red env (the agent flies red against a blue policy) and its native vector form."""

import gymnasium as gym
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env

import gs_marl
from gs_marl import Outcome, suites
from gs_marl.config import make_config
from gs_marl.envs.red import GreedyShooterRedEnv, GreedyShooterRedVectorEnv, red_env_id
from gs_marl.policies import BrakeAndTurn, GreedyShooter, LeadPursuit
from gs_marl.rollout import play

RED_ID = "gs_marl/GreedyShooterRed-v0"
RED_DISCRETE_ID = "gs_marl/GreedyShooterRed-RedActionsDiscrete-v0"


class CountingBlue:
    """BrakeAndTurn that counts its act() calls and the games each call covered."""

    side = "blue"

    def __init__(self):
        self.inner = BrakeAndTurn()
        self.calls = []

    def act(self, obs):
        self.calls.append(np.asarray(obs).shape[0])
        return self.inner.act(obs)


@pytest.mark.parametrize(
    "env_id", [RED_ID, RED_DISCRETE_ID, "gs_marl/GreedyShooterRed-RedActionsBlue-TiesDraw-v0"]
)
def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)


def test_ids_and_spaces():
    assert red_env_id(gs_marl.GYMNASIUM_ID) == RED_ID
    cont, disc = gym.make(RED_ID).unwrapped, gym.make(RED_DISCRETE_ID).unwrapped
    limit = make_config("reference").red_turn_limit
    assert cont.action_space == gym.spaces.Box(-limit, limit, (1,), np.float64)
    assert disc.action_space == gym.spaces.Discrete(9)
    assert isinstance(cont.blue_policy, BrakeAndTurn)  # the documented default
    envs = gym.make_vec(RED_DISCRETE_ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(envs, GreedyShooterRedVectorEnv)
    assert envs.action_space == gym.spaces.MultiDiscrete([9] * 4)


def test_red_playing_the_greedy_shooter_reproduces_the_blue_side_games():
    """Red's agent turning as the greedy shooter does gives the canonical games of
    rollout.play with the same blue: same outcomes, same steps."""
    config = make_config("reference")
    starts = suites.to_states(suites.canonical())
    reference = play(starts, BrakeAndTurn(), config)
    env = GreedyShooterRedVectorEnv(len(starts), blue_policy=BrakeAndTurn())
    obs, _ = env.reset(options={"blue": starts[:, :3], "red": starts[:, 3:]})
    greedy = GreedyShooter("red", config=config)
    outcome = np.zeros(len(starts), np.int8)
    steps = np.zeros(len(starts), np.int64)
    while not outcome.all():
        obs, reward, term, trunc, info = env.step(greedy.act(obs)[:, None])
        ended = (info["outcome"] != 0) & (outcome == 0)
        outcome[ended] = info["outcome"][ended]
        steps[ended] = info["step"][ended]
        np.testing.assert_array_equal(reward[ended], (info["outcome"][ended] == Outcome.RED_WIN) * 1.0)
    np.testing.assert_array_equal(outcome, reference.outcome)
    np.testing.assert_array_equal(steps, reference.steps)


@pytest.mark.parametrize("overrides", [{}, {"red_actions": "discrete", "red_turn_count": 9}])
def test_vector_games_equal_single_games_step_for_step(overrides):
    n = 12
    starts = suites.training_starts(np.random.default_rng(5), n, make_config("reference", **overrides))
    vec = GreedyShooterRedVectorEnv(n, blue_policy=LeadPursuit(), reward_scheme="zero_sum", **overrides)
    singles = [
        GreedyShooterRedEnv(blue_policy=LeadPursuit(), reward_scheme="zero_sum", **overrides)
        for _ in range(n)
    ]
    vobs, _ = vec.reset(seed=1, options={"blue": starts[:, :3], "red": starts[:, 3:]})
    sobs = [e.reset(options={"blue": s[:3], "red": s[3:]})[0] for e, s in zip(singles, starts)]
    np.testing.assert_array_equal(vobs, np.array(sobs))
    rng = np.random.default_rng(0)
    live = np.ones(n, bool)
    while live.any():
        if overrides:
            actions = rng.integers(0, 9, n)
        else:
            actions = rng.uniform(-1, 1, (n, 1)) * vec.config.red_turn_limit
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        for i in np.flatnonzero(live):
            obs, rew, term, trunc, info = singles[i].step(actions[i])
            np.testing.assert_array_equal(vobs[i], obs)
            assert (vrew[i], vterm[i], vtrunc[i]) == (rew, term, trunc)
            assert (vinfo["outcome"][i], vinfo["step"][i]) == (info["outcome"], info["step"])
            np.testing.assert_array_equal(vec.world_state()[i], singles[i].state())
            live[i] = not (term or trunc)


def test_blue_is_asked_once_per_step_for_all_games():
    blue = CountingBlue()
    envs = GreedyShooterRedVectorEnv(64, blue_policy=blue)
    envs.reset(seed=0)
    for _ in range(30):
        envs.step(envs.action_space.sample())
    assert blue.calls == [64] * 30


def test_seeded_runs_are_identical():
    def run(seed):
        env = GreedyShooterRedVectorEnv(16, red_actions="discrete", red_turn_count=9)
        env.action_space.seed(seed)
        out = [env.reset(seed=seed)[0]]
        for _ in range(150):  # through autoresets
            out.append(env.step(env.action_space.sample())[0])
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
    single = [GreedyShooterRedEnv().reset(seed=9)[0] for _ in range(2)]
    np.testing.assert_array_equal(*single)


def test_rewards_are_reds():
    """A start where red turns into blue at once: red wins, reward 1 (paper) to red."""
    env = GreedyShooterRedEnv(blue_policy=lambda obs: 2)  # blue flies slow and straight
    obs, _ = env.reset(options={"blue": (0.4, 0.0, 0.0), "red": (0.0, 0.0, 0.0)})
    total, done = 0.0, False
    while not done:
        obs, reward, term, trunc, info = env.step(np.array([0.0]))
        total += reward
        done = term or trunc
    assert info["outcome"] == Outcome.RED_WIN and total == 1.0


def test_blue_from_a_submission_spec():
    env = GreedyShooterRedEnv(blue_policy="baselines/lead_pursuit")
    assert type(env.blue_policy).__name__ == "LeadPursuit"
    env.reset(seed=0)
    env.step(np.array([0.1]))


@pytest.mark.parametrize(
    "action, error",
    [
        (np.array([1.0]), ValueError),
        (np.array([np.nan]), ValueError),
        (True, TypeError),
        (np.zeros(2), ValueError),
    ],
)
def test_bad_actions_raise_before_the_state_changes(action, error):
    env = GreedyShooterRedEnv()
    env.reset(seed=0)
    before = env.state()
    with pytest.raises(error):
        env.step(action)
    np.testing.assert_array_equal(env.state(), before)


def test_vector_bad_actions_name_the_game():
    envs = GreedyShooterRedVectorEnv(4)
    envs.reset(seed=0)
    before = envs.world_state()
    with pytest.raises(ValueError, match="game 2"):
        envs.step(np.array([0.0, 0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(3))
    discrete = GreedyShooterRedVectorEnv(4, red_actions="discrete", red_turn_count=9)
    discrete.reset(seed=0)
    with pytest.raises(ValueError, match="game 1"):
        discrete.step(np.array([0, 9, 0, 0]))
    with pytest.raises(TypeError):
        discrete.step(np.zeros(4))
    np.testing.assert_array_equal(envs.world_state(), before)


def test_a_superseded_variant_retires_its_red_id_too():
    from gs_marl.variants import RetiredVariantError, Variant, VariantRegistry

    reg = VariantRegistry(namespace="gs_marl_redtest", register_envs=True)
    try:
        old_id = reg.register(Variant("quick", 0, "q", overrides={"red_speed": 0.12}))
        assert gym.make(red_env_id(old_id)).unwrapped.config.red_speed == 0.12
        new_id = reg.register(
            Variant("quick", 1, "q", overrides={"red_speed": 0.12, "max_steps": 60}), supersedes=old_id
        )
        with pytest.raises(RetiredVariantError, match=f"use {red_env_id(new_id)}"):
            gym.make(red_env_id(old_id))
        assert gym.make(red_env_id(new_id)).unwrapped.config.max_steps == 60
    finally:
        for registry in (gym.registry, pettingzoo.parallel_registry, pettingzoo.aec_registry):
            for key in [k for k in registry if k.startswith("gs_marl_redtest/")]:
                del registry[key]
