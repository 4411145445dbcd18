"""Bad input gets a clear exception and leaves the env exactly as it was."""

import math
import pickle

import numpy as np
import pytest

import gs_marl
from gs_marl.envs.gymnasium_env import GreedyShooterEnv
from gs_marl.envs.wrappers import SingleAgentParallelEnv
from gs_marl.policies import GreedyShooter

START = {"blue": (0.6, 0.1, 1.0), "red": (0.0, 0.0, 0.3)}
R = gs_marl.make_config("reference").red_turn_limit


def _snapshot(env):
    """Everything observable about a ParallelEnv, including its generator."""
    return pickle.dumps(
        (env.state(), env.agents, env.steps, int(env.outcome), env.np_random.bit_generator.state)
    )


def _fresh():
    env = gs_marl.parallel_env()
    env.reset(seed=0, options=START)
    env.step({"blue_0": 2, "red_0": np.zeros(1)})
    return env


BAD_ACTIONS = [
    ({"blue_0": 10, "red_0": np.zeros(1)}, ValueError, r"blue_0.*out of range.*10"),
    ({"blue_0": -1, "red_0": np.zeros(1)}, ValueError, r"blue_0.*out of range"),
    ({"blue_0": 2.5, "red_0": np.zeros(1)}, TypeError, r"blue_0.*integer.*2\.5"),
    ({"blue_0": "3", "red_0": np.zeros(1)}, TypeError, r"blue_0.*integer.*'3'"),
    ({"blue_0": None, "red_0": np.zeros(1)}, TypeError, r"blue_0.*None"),
    ({"blue_0": True, "red_0": np.zeros(1)}, TypeError, r"blue_0.*bool"),
    ({"blue_0": np.array([1, 2]), "red_0": np.zeros(1)}, ValueError, r"blue_0.*shape"),
    ({"blue_0": 2, "red_0": np.array([1.0])}, ValueError, r"red_0.*turn.*1\.0"),
    ({"blue_0": 2, "red_0": np.array([-R - 1e-12])}, ValueError, r"red_0.*turn"),
    ({"blue_0": 2, "red_0": np.array([math.nan])}, ValueError, r"red_0.*nan"),
    ({"blue_0": 2, "red_0": math.inf}, ValueError, r"red_0.*inf"),
    ({"blue_0": 2, "red_0": "left"}, TypeError, r"red_0.*'left'"),
    ({"blue_0": 2, "red_0": np.zeros(2)}, ValueError, r"red_0.*shape"),
    ({"blue_0": 2}, ValueError, r"no entry for agent 'red_0'"),
    ({"red_0": np.zeros(1)}, ValueError, r"no entry for agent 'blue_0'"),
    ({"blue_0": 2, "red_0": np.zeros(1), "green_0": 1}, ValueError, r"unknown agents.*green_0"),
    ([2, 0.0], TypeError, r"dict"),
]


@pytest.mark.parametrize("actions, exc, message", BAD_ACTIONS)
def test_bad_action_is_clear_and_changes_nothing(actions, exc, message):
    env = _fresh()
    before = _snapshot(env)
    with pytest.raises(exc, match=message):
        env.step(actions)
    assert _snapshot(env) == before
    env.step({"blue_0": 2, "red_0": np.zeros(1)})  # and the env still plays on


def test_bad_red_action_does_not_move_blue_either():
    """All actions are checked before the kernel runs: blue's valid action is not applied."""
    env = _fresh()
    before = env.state()
    with pytest.raises(ValueError):
        env.step({"blue_0": 7, "red_0": np.array([math.nan])})
    np.testing.assert_array_equal(env.state(), before)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"blue": (math.nan, 0.0, 0.0), "red": (0.0, 0.0, 0.0)}, r"options\['blue'\].*finite"),
        ({"blue": (0.5, 0.0, 0.0), "red": (0.0, math.inf, 0.0)}, r"options\['red'\].*finite"),
        ({"blue": (0.5, 0.0), "red": (0.0, 0.0, 0.0)}, r"options\['blue'\].*shape"),
        ({"blue": (0.5, 0.0, 0.0, 1.0), "red": (0.0, 0.0, 0.0)}, r"options\['blue'\].*shape"),
        ({"blue": ("a", 0.0, 0.0), "red": (0.0, 0.0, 0.0)}, r"options\['blue'\]"),
        ({"blue": (0.5, 0.0, 0.0)}, r"give both"),
        ({"blue": (0.1, 0.0, math.pi), "red": (0.0, 0.0, 0.0)}, r"firing state \(red and blue"),
        ({"blue": (6.0, 0.0, 0.0), "red": (0.0, 0.0, 0.0)}, r"max_start_separation"),
        ({"blue": (100.0, 0.0, 0.0), "red": (99.0, 0.0, 0.0)}, r"position_bound"),
    ],
)
def test_bad_start_is_clear_and_changes_nothing(options, message):
    env = _fresh()
    before = _snapshot(env)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=123, options=options)  # not even the seed is taken
    assert _snapshot(env) == before
    gym_env = GreedyShooterEnv()
    gym_env.reset(seed=0, options=START)
    state = gym_env.state()
    with pytest.raises(ValueError, match=message):
        gym_env.reset(options=options)
    np.testing.assert_array_equal(gym_env.state(), state)


def test_unknown_option_keys_are_ignored():
    env = gs_marl.parallel_env()
    env.reset(seed=0, options={"options": 1})
    with pytest.raises(TypeError, match="options"):
        env.reset(options=1)


def test_stepping_after_the_end():
    env = gs_marl.parallel_env()
    env.reset(options={"blue": (-0.3, 0.1, 0.0), "red": (0.0, 0.0, math.pi / 2)})
    env.step({"blue_0": 7, "red_0": np.zeros(1)})
    assert env.agents == []
    before = _snapshot(env)
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step({"blue_0": 7, "red_0": np.zeros(1)})
    assert _snapshot(env) == before
    with pytest.raises(RuntimeError, match="before reset"):
        gs_marl.parallel_env().step({"blue_0": 7, "red_0": np.zeros(1)})

    gym_env = GreedyShooterEnv()
    gym_env.reset(options={"blue": (-0.3, 0.1, 0.0), "red": (0.0, 0.0, math.pi / 2)})
    _, _, terminated, _, _ = gym_env.step(7)
    assert terminated
    state = gym_env.state()
    with pytest.raises(RuntimeError, match="after the episode ended"):
        gym_env.step(7)
    np.testing.assert_array_equal(gym_env.state(), state)


@pytest.mark.parametrize(
    "action, exc", [(10, ValueError), (1.5, TypeError), ("a", TypeError), (None, TypeError)]
)
def test_gymnasium_bad_action(action, exc):
    env = GreedyShooterEnv()
    env.reset(seed=0, options=START)
    env.step(2)
    state = env.state()
    with pytest.raises(exc, match="action"):
        env.step(action)
    np.testing.assert_array_equal(env.state(), state)


def test_wrapper_bad_action_changes_nothing():
    calls = []

    class CountingRed(GreedyShooter):
        def act(self, obs):
            calls.append(1)
            return super().act(obs)

    base = gs_marl.parallel_env()
    env = SingleAgentParallelEnv(base, opponent=CountingRed("red"))
    env.reset(seed=0, options=START)
    before = _snapshot(base)
    for bad in ({"blue_0": 11}, {"red_0": np.zeros(1)}, {"blue_0": 2, "red_0": np.zeros(1)}):
        with pytest.raises(ValueError):
            env.step(bad)
    assert _snapshot(base) == before and calls == []


# ------------------------------------------------------------------ strict actions in play
from gs_marl.actions import (  # noqa: E402
    ActionError,  # noqa: E402
    check_blue_actions,
    check_red_actions,
)
from gs_marl.policies.base import PerObservationPolicy  # noqa: E402
from gs_marl.rollout import play  # noqa: E402


@pytest.mark.parametrize(
    "actions, message",
    [
        (np.array([7.0, 2.0]), r"dtype float64 \(game 0: 7\.0\)"),
        (np.array([7.0, 2.5]), r"game 1: 2\.5"),
        (np.array([7.0, math.nan]), r"game 1: nan"),
        (np.array([True, False]), r"dtype bool"),
        (np.array([3, 10]), r"out of range 0\.\.9: 10"),
    ],
)
def test_blue_actions_are_never_cast(actions, message):
    with pytest.raises(ActionError, match=message) as caught:
        check_blue_actions(actions, 2)
    assert isinstance(caught.value, ValueError)


@pytest.mark.parametrize("value", [2.7, 9.99, 7.0, math.nan, True, np.float64(3.0), "3", None])
def test_per_observation_blue_is_strict(value):
    policy = PerObservationPolicy(lambda obs: value, "blue")
    with pytest.raises(ActionError) as caught:
        policy.act(np.zeros((2, 3)))
    assert caught.value.game == 0 and "integers in 0..9" in str(caught.value)


def test_per_observation_blue_accepts_integers():
    policy = PerObservationPolicy(lambda obs: np.array([3]), "blue")
    assert policy.act(np.zeros((2, 3))).tolist() == [3, 3]


@pytest.mark.parametrize("value, message", [(math.nan, "not a finite"), (True, "bool"), ("left", "str")])
def test_per_observation_red_is_strict(value, message):
    with pytest.raises(ActionError, match=message):
        PerObservationPolicy(lambda obs: value, "red").act(np.zeros((1, 3)))


def test_red_turns_checked_on_the_play_path():
    config = gs_marl.make_config("reference")
    starts = np.array([[0.6, 0.1, 1.0, 0.0, 0.0, 0.3]])
    with pytest.raises(ActionError, match="red turn out of range"):
        play(starts, lambda obs: 2, config, red=lambda obs: 10 * R)
    with pytest.raises(ValueError, match="dtype float64"):
        check_red_actions(np.array([1.0]), 1, gs_marl.make_config("reference", red_actions="discrete"))
