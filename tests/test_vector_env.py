"""The native vector env: make_vec, autoreset (NEXT_STEP), seeding, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import gs_marl
from gs_marl import Outcome
from gs_marl.envs.vector import GreedyShooterVectorEnv
from gs_marl.policies import RandomPolicy


def test_make_vec_vector_entry_point():
    envs = gym.make_vec(
        gs_marl.GYMNASIUM_ID, num_envs=8, vectorization_mode="vector_entry_point", preset="paper"
    )
    assert isinstance(envs, GreedyShooterVectorEnv) and envs.num_envs == 8
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = envs.reset(seed=0)
    assert obs.shape == (8, 3) and obs.dtype == np.float64
    assert envs.observation_space.contains(obs)
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == (8,)
    assert set(info) >= {"outcome", "step"}


def test_sync_vectorization_also_works():
    envs = gym.make_vec(gs_marl.GYMNASIUM_ID, num_envs=2, vectorization_mode="sync")
    envs.reset(seed=0)
    envs.step(np.array([2, 7]))


def test_seeded_reset_is_reproducible():
    a, b = GreedyShooterVectorEnv(16), GreedyShooterVectorEnv(16)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(0)
    for _ in range(150):  # through several autoresets
        act = rng.integers(0, 10, 16)
        ra, rb = a.step(act), b.step(act)
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.world_state(), b.world_state())


def test_next_step_autoreset():
    envs = GreedyShooterVectorEnv(2, max_steps=3)
    far = np.array([[3.0, 0.0, 0.0], [3.5, 0.0, 0.0]])
    envs.reset(seed=0, options={"blue": far, "red": (0.0, 0.0, np.pi)})
    for k in (1, 2):
        _, rew, term, trunc, info = envs.step(np.array([7, 7]))
        assert not term.any() and not trunc.any() and list(info["step"]) == [k, k]
    obs, rew, term, trunc, info = envs.step(np.array([7, 7]))
    assert trunc.all() and not term.any() and (info["outcome"] == Outcome.DRAW).all()
    final = envs.world_state()
    obs, rew, term, trunc, info = envs.step(np.array([7, 7]))  # the reset step
    assert not trunc.any() and not term.any() and (rew == 0).all()
    assert list(info["step"]) == [0, 0] and (info["outcome"] == 0).all()
    assert not np.array_equal(envs.world_state(), final)
    np.testing.assert_array_equal(obs, gs_marl.kernel.observe(envs.world_state())[0])


def test_red_policy_in_vector_env():
    envs = GreedyShooterVectorEnv(4, red_policy=RandomPolicy("red", seed=0))
    envs.reset(seed=1)
    for _ in range(20):
        envs.step(np.full(4, 2))


def test_bad_actions_leave_state_unchanged():
    envs = GreedyShooterVectorEnv(4)
    envs.reset(seed=0)
    before = envs.world_state()
    for bad, exc in (
        (np.array([0, 1, 2, 10]), ValueError),
        (np.array([0, 1, 2]), ValueError),
        (np.array([0.5, 1, 2, 3]), TypeError),
        (np.array([-1, 0, 0, 0]), ValueError),
    ):
        with pytest.raises(exc):
            envs.step(bad)
        np.testing.assert_array_equal(envs.world_state(), before)
    with pytest.raises(ValueError, match="firing state"):
        envs.reset(options={"blue": (0.1, 0.0, np.pi), "red": (0.0, 0.0, 0.0)})
    np.testing.assert_array_equal(envs.world_state(), before)
    with pytest.raises(RuntimeError, match="reset"):
        GreedyShooterVectorEnv(2).step(np.array([0, 0]))
