"""The Gymnasium env: env_checker, registration, options, swapping red, the docstring."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gs_marl
from gs_marl import Outcome
from gs_marl.envs.gymnasium_env import GreedyShooterEnv
from gs_marl.envs.vector import GreedyShooterVectorEnv
from gs_marl.policies import GreedyShooter, RandomPolicy


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_check_env(preset):
    check_env(gym.make(gs_marl.GYMNASIUM_ID, preset=preset).unwrapped, skip_render_check=False)


def test_check_env_rgb_array():
    check_env(gym.make(gs_marl.GYMNASIUM_ID, render_mode="rgb_array").unwrapped)


def test_make_with_module_prefix_and_overrides():
    env = gym.make("gs_marl:gs_marl/GreedyShooter-v0", preset="paper", max_steps=7)
    assert env.unwrapped.config.max_steps == 7 and env.unwrapped.config.red_turn_limit == np.pi / 6
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float64 and obs.shape == (3,) and info == {"outcome": 0, "step": 0}


def test_draw_is_truncation_at_max_steps():
    env = GreedyShooterEnv(max_steps=5)
    env.reset(options={"blue": (3.0, 0.0, 0.0), "red": (-1.0, 0.0, np.pi)})
    for k in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(7)
        assert info["step"] == k
    assert (reward, terminated, truncated, info["outcome"]) == (0.0, False, True, Outcome.DRAW)


def test_default_red_equals_greedy_shooter_policy():
    """The fused kernel red and GreedyShooter("red") passed as red_policy play the same game."""
    cfg = gs_marl.make_config("paper")
    fused = GreedyShooterEnv(preset=cfg)
    explicit = GreedyShooterEnv(preset=cfg, red_policy=GreedyShooter("red", config=cfg))
    blue = RandomPolicy("blue", seed=4)
    for seed in range(5):
        o1, _ = fused.reset(seed=seed)
        o2, _ = explicit.reset(seed=seed)
        done = False
        while not done:
            a = int(blue.act(o1[None])[0])
            o1, r1, t1, u1, i1 = fused.step(a)
            o2, r2, t2, u2, i2 = explicit.step(a)
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(fused.state(), explicit.state())
            assert (r1, t1, u1, i1) == (r2, t2, u2, i2)
            done = t1 or u1


def test_swapped_red_policy_is_used():
    env = GreedyShooterEnv(red_policy=lambda obs: 0.0 * obs[0])  # red flies straight
    env.reset(options={"blue": (3.0, 0.0, 0.0), "red": (0.0, 0.0, 1.0)})
    env.step(2)
    assert env.state()[5] == 1.0


def test_bad_red_policy_output_is_clear_and_changes_nothing():
    env = GreedyShooterEnv(red_policy=lambda obs: 10.0)
    env.reset(options={"blue": (3.0, 0.0, 0.0), "red": (0.0, 0.0, 1.0)})
    before = env.state()
    with pytest.raises(ValueError, match="red turn"):
        env.step(2)
    np.testing.assert_array_equal(env.state(), before)


@pytest.mark.parametrize("env_class", [GreedyShooterEnv, GreedyShooterVectorEnv])
def test_docstring_sections(env_class):
    # Gymnasium's environment docstring layout (as CartPole's), pointing at the spec's sections
    doc = env_class.__doc__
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
    for cited in ("One time step", "Blue's actions", "Observations", "Rewards", "Training starts"):
        assert f'docs/rules.md, "{cited}"' in " ".join(doc.split())


def test_human_render_returns_none_and_closes(tmp_path):
    env = GreedyShooterEnv(render_mode="human")
    env.reset(seed=0)
    env.step(7)
    assert env.render() is None
    env.close()
    from gs_marl import render

    rgb = GreedyShooterEnv(render_mode="rgb_array")
    rgb.reset(seed=0)
    rgb.step(7)
    frame = rgb.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    render.save_png(tmp_path / "game.png", np.array([rgb.state()]), rgb.config)
    assert (tmp_path / "game.png").stat().st_size > 0
