"""The PettingZoo ParallelEnv and AEC env: PettingZoo's own API tests, determinism, the
one-side wrapper, rendering and the registry."""

import pickle
import types

import numpy as np
import pettingzoo
import pytest
from gymnasium import spaces
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import gs_marl
from gs_marl import Outcome
from gs_marl.envs.parallel import GreedyShooterParallelEnv
from gs_marl.envs.wrappers import SingleAgentParallelEnv
from gs_marl.policies import GreedyShooter, RandomPolicy

FAR = {"blue": (3.0, 0.0, 0.0), "red": (0.0, 0.0, np.pi)}


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_parallel_api(preset):
    parallel_api_test(gs_marl.parallel_env(preset=preset), num_cycles=200)


def test_aec_api():
    api_test(gs_marl.env(), num_cycles=200)


def test_render_modes():
    render_test(lambda render_mode=None: gs_marl.env(render_mode=render_mode))


def test_max_cycles():
    # max_cycles_test resets without a seed and samples actions from the spaces; seed both
    # so a random early win cannot make it flaky.
    def seeded(make):
        def factory(max_cycles):
            e = make(max_cycles=max_cycles)
            e.reset(seed=3)
            for agent in e.possible_agents:
                e.action_space(agent).seed(3)
            return e

        return factory

    module = types.SimpleNamespace(parallel_env=seeded(gs_marl.parallel_env), env=seeded(gs_marl.env))
    max_cycles_test(module)
    assert gs_marl.parallel_env(max_cycles=4).config.max_steps == 4


def test_max_cycles_and_max_steps_must_agree():
    assert gs_marl.parallel_env(max_cycles=7, max_steps=7).config.max_steps == 7
    with pytest.raises(ValueError, match="max_cycles"):
        gs_marl.parallel_env(max_cycles=7, max_steps=8)


def test_state():
    state_test(gs_marl.env(), gs_marl.parallel_env())


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_spaces_as_contracted(preset):
    env = gs_marl.parallel_env(preset=preset)
    cfg = env.config
    assert env.possible_agents == ["blue_0", "red_0"]
    assert env.metadata["name"] == "greedy_shooter_v0"
    assert env.action_space("blue_0") == spaces.Discrete(10)
    red = env.action_space("red_0")
    assert isinstance(red, spaces.Box) and red.dtype == np.float64 and red.shape == (1,)
    assert red.low[0] == -cfg.red_turn_limit and red.high[0] == cfg.red_turn_limit
    for agent in env.possible_agents:
        obs_space = env.observation_space(agent)
        assert obs_space.dtype == np.float64 and obs_space.shape == (3,)
        np.testing.assert_array_equal(obs_space.high, [cfg.position_bound, cfg.position_bound, 2 * np.pi])
        np.testing.assert_array_equal(obs_space.low, [-cfg.position_bound, -cfg.position_bound, 0])
    assert env.state_space.shape == (6,) and env.state_space.dtype == np.float64


def test_observations_are_paper_form_and_state_is_world():
    env = gs_marl.parallel_env()
    start = {"blue": (0.5, 0.2, 1.0), "red": (-0.1, 0.3, 2.0)}
    obs, infos = env.reset(options=start)
    np.testing.assert_array_equal(env.state(), [0.5, 0.2, 1.0, -0.1, 0.3, 2.0])
    blue_obs, red_obs = gs_marl.kernel.observe(env.state())
    np.testing.assert_array_equal(obs["blue_0"], blue_obs[0])
    np.testing.assert_array_equal(obs["red_0"], red_obs[0])
    assert infos == {"blue_0": {"outcome": 0, "step": 0}, "red_0": {"outcome": 0, "step": 0}}
    assert all(type(v) is int for info in infos.values() for v in info.values())


def test_red_turn_passes_unrounded():
    env = gs_marl.parallel_env()
    env.reset(options=FAR)
    turn = 0.123456789012345678 * env.config.red_turn_limit
    env.step({"blue_0": 2, "red_0": np.array([turn])})
    assert env.state()[5] == (np.pi + turn) % (2 * np.pi)


def _play(env, seed, steps_rng_seed):
    rng = np.random.default_rng(steps_rng_seed)
    obs, _ = env.reset(seed=seed)
    trace = [env.state()]
    limit = env.config.red_turn_limit
    while env.agents:
        actions = {"blue_0": int(rng.integers(10)), "red_0": rng.uniform(-limit, limit, 1)}
        obs, rew, term, trunc, info = env.step(actions)
        trace.append((env.state(), obs["blue_0"], obs["red_0"], rew, term, trunc, info))
    return trace


def test_whole_episode_determinism():
    """Same seed and actions -> the same episode to the last bit, over whole episodes
    (PettingZoo's parallel_seed_test compares only the first step)."""
    for seed in (0, 1, 2):
        a = _play(gs_marl.parallel_env(), seed, 10 + seed)
        b = _play(gs_marl.parallel_env(), seed, 10 + seed)
        assert len(a) == len(b) > 1
        for x, y in zip(a, b):
            assert pickle.dumps(x) == pickle.dumps(y)


def test_stock_seed_tests():
    parallel_seed_test(gs_marl.parallel_env, num_cycles=100)
    seed_test(gs_marl.env, num_cycles=100)


def test_reset_without_seed_does_not_reseed():
    env = gs_marl.parallel_env()
    env.reset(seed=5)
    first = env.state()
    env.reset()
    second = env.state()
    env.reset(seed=5)
    assert np.array_equal(env.state(), first) and not np.array_equal(second, first)


def test_rewards_and_ends():
    env = gs_marl.parallel_env(reward_scheme="zero_sum")
    # blue ends up dead ahead of red, within range: red wins at step 1
    env.reset(options={"blue": (0.0, 0.0, np.pi / 2), "red": (-0.3, 0.1, 0.0)})
    obs, rew, term, trunc, info = env.step({"blue_0": 7, "red_0": np.zeros(1)})
    assert rew == {"blue_0": -1.0, "red_0": 1.0}
    assert term == {"blue_0": True, "red_0": True} and trunc == {"blue_0": False, "red_0": False}
    assert info["blue_0"] == {"outcome": int(Outcome.RED_WIN), "step": 1}
    assert env.agents == []


def test_pickle_roundtrip():
    env = gs_marl.parallel_env(preset="paper", red_speed=0.12)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config == env.config


def test_rgb_frame():
    env = gs_marl.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.step({"blue_0": 7, "red_0": np.zeros(1)})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert (frame != 255).any()
    assert env.render(mode="rgb_array").shape == frame.shape  # RLlib passes the mode


def test_single_agent_wrapper_blue_vs_greedy():
    base = gs_marl.parallel_env()
    env = SingleAgentParallelEnv(base, opponent=GreedyShooter("red", config=base.config))
    assert env.possible_agents == ["blue_0"]
    parallel_api_test(env, num_cycles=200)
    # it is the built-in game: same trajectory as the Gymnasium env with its fused red
    import gymnasium as gym

    single = gym.make("gs_marl/GreedyShooter-v0").unwrapped
    start = {"blue": (0.6, 0.0, 0.7), "red": (0.0, 0.0, 0.0)}
    env.reset(options=start)
    single.reset(options=start)
    while env.agents:
        obs, rew, term, trunc, info = env.step({"blue_0": 3})
        obs2, rew2, term2, trunc2, info2 = single.step(3)
        np.testing.assert_array_equal(obs["blue_0"], obs2)
        assert (rew["blue_0"], term["blue_0"], trunc["blue_0"], info["blue_0"]) == (
            rew2,
            term2,
            trunc2,
            info2,
        )


def test_single_agent_wrapper_red_vs_scripted_blue():
    base = gs_marl.parallel_env()
    env = SingleAgentParallelEnv(base, opponent=RandomPolicy("blue", seed=1))
    assert env.possible_agents == ["red_0"] and env.opponent_side == "blue"
    parallel_api_test(env, num_cycles=200)
    with pytest.raises(ValueError, match="opponent_side"):
        SingleAgentParallelEnv(base, opponent=lambda obs: 0)


def test_registries():
    par = pettingzoo.make("parallel", gs_marl.PETTINGZOO_ID, preset="paper")
    assert isinstance(par, GreedyShooterParallelEnv) and par.config.name == "paper"
    aec = pettingzoo.make("aec", gs_marl.PETTINGZOO_ID, max_cycles=9)
    assert aec.unwrapped.config.max_steps == 9


def test_docstring_sections():
    # Gymnasium's environment docstring layout (as CartPole's), pointing at the spec's sections
    doc = GreedyShooterParallelEnv.__doc__
    for section in (
        "## Description",
        "## Action Space",
        "## Observation Space",
        "## Rewards",
        "## Starting State",
        "## Episode End",
        "## Arguments",
        "## Version History",
    ):
        assert section in doc
    assert "| Num |" in doc
    flat = " ".join(doc.split())
    for cited in (
        "One time step",
        "Blue's actions",
        "Red's action",
        "Observations",
        "Rewards",
        "Training starts",
        "Presets",
    ):
        assert f'docs/rules.md, "{cited}"' in flat
