"""The batched kernel's own contract: purity, frozen games, serial == parallel, observations.

The rules themselves (docs/rules.md) are tested in test_rules.py.
"""

import math

import numpy as np
import pytest

from gs_marl import kernel, suites
from gs_marl.config import make_config


def _batch(n, seed=0):
    cfg = make_config("reference")
    return cfg, suites.training_starts(np.random.default_rng(seed), n, cfg)


def test_step_is_pure_and_matches_inplace_path():
    cfg, s0 = _batch(64)
    before = s0.copy()
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 10, 64)
    turn, speed = kernel.blue_controls(actions, cfg)
    _, red_obs = kernel.observe(s0)
    red_turn = kernel.pursuit_turn(red_obs, cfg.red_turn_limit)
    pure = kernel.step(s0, 0, turn, speed, red_turn, cfg)
    np.testing.assert_array_equal(s0, before)
    s = s0.copy()
    t = np.zeros(64, np.int64)
    oc = np.zeros(64, np.int8)
    bf, rf, _, _ = kernel.step_actions_inplace(s, t, oc, actions, cfg)  # red greedy, fused
    np.testing.assert_array_equal(s, pure.state)
    np.testing.assert_array_equal(oc, pure.outcome)
    np.testing.assert_array_equal(bf, pure.blue_fires)
    np.testing.assert_array_equal(rf, pure.red_fires)


def test_decided_games_are_frozen():
    cfg, s0 = _batch(8)
    oc = np.array([0, 1, 2, 3, 0, 1, 2, 3], np.int8)
    res = kernel.step(s0, 5, 0.0, 0.1, 0.0, cfg, outcome=oc)
    frozen = oc != 0
    np.testing.assert_array_equal(res.state[frozen], s0[frozen])
    np.testing.assert_array_equal(res.t[frozen], 5)
    np.testing.assert_array_equal(res.t[~frozen], 6)
    assert not np.array_equal(res.state[~frozen], s0[~frozen])


def test_serial_and_parallel_loops_agree_bit_for_bit(monkeypatch):
    cfg, s0 = _batch(1000, seed=3)
    actions = np.random.default_rng(4).integers(0, 10, 1000)
    results = []
    for threshold in (10**9, 1):  # all serial, then all parallel
        monkeypatch.setattr(kernel, "PARALLEL_THRESHOLD", threshold)
        s, t, oc = s0.copy(), np.zeros(1000, np.int64), np.zeros(1000, np.int8)
        bo, ro = kernel.observe(s)
        for _ in range(30):
            kernel.step_actions_inplace(s, t, oc, actions, cfg, blue_obs=bo, red_obs=ro)
        results.append((s, t, oc, bo, ro))
    for a, b in zip(*results):
        np.testing.assert_array_equal(a, b)


def test_inplace_observations_equal_observe():
    cfg, s = _batch(50, seed=5)
    t, oc = np.zeros(50, np.int64), np.zeros(50, np.int8)
    _, _, bo, ro = kernel.step_actions_inplace(s, t, oc, np.full(50, 7), cfg)
    bo2, ro2 = kernel.observe(s)
    np.testing.assert_allclose(bo, bo2, atol=1e-15)
    np.testing.assert_allclose(ro, ro2, atol=1e-15)


def test_wrap_matches_spec_atan2_form():
    # docs/rules.md, "One time step": wrap(a) = atan2(sin a, cos a); the kernel's arithmetic
    # form agrees (docs/rules.md, "Known facts")
    a = np.random.default_rng(0).uniform(-3 * math.pi, 3 * math.pi, 10_000)
    ours = np.array([kernel.wrap_angle.py_func(x) for x in a])
    np.testing.assert_allclose(ours, np.arctan2(np.sin(a), np.cos(a)), atol=2e-15)
    assert kernel.wrap_angle.py_func(-math.pi) == -math.pi


def test_pursuit_reversal_tie_turns_clockwise_from_any_frame():
    # docs/rules.md, "Known facts": dead astern (cases 41-80), red's first turn is -R,
    # whatever the frame the bearing is computed in
    cfg = make_config("reference")
    for k in range(8):
        state = np.array([[0.7, 0.0, k * math.pi / 4, 0.0, 0.0, math.pi]])
        _, red_obs = kernel.observe(state)
        assert kernel.pursuit_turn(red_obs, cfg.red_turn_limit)[0] == -cfg.red_turn_limit


def test_as_states_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        kernel.as_states(np.zeros((3, 5)))


def test_outcomes_is_the_rule_step_applies():
    # docs/rules.md, "One time step", steps 5-6: red wins if it can fire (ties too), else blue,
    # else a draw at the limit
    cfg, s0 = _batch(2000, seed=5)
    actions = np.random.default_rng(6).integers(0, 10, 2000)
    s, t, oc = s0.copy(), np.full(2000, 95, np.int64), np.zeros(2000, np.int8)
    bo, ro = kernel.observe(s)
    seen = set()
    for _ in range(6):
        running = oc == 0
        bf, rf, bo, ro = kernel.step_actions_inplace(s, t, oc, actions, cfg, blue_obs=bo, red_obs=ro)
        again = kernel.outcomes(bf, rf, t, cfg)
        np.testing.assert_array_equal(again[running], oc[running])
        seen |= set(oc[running].tolist())
    assert seen == {0, 1, 2, 3}
    np.testing.assert_array_equal(
        kernel.outcomes([True, True, False, False], [True, False, True, False], [1, 1, 1, 100], cfg),
        [kernel.Outcome.RED_WIN, kernel.Outcome.BLUE_WIN, kernel.Outcome.RED_WIN, kernel.Outcome.DRAW],
    )


def test_outcomes_rejects_mismatched_shapes():
    cfg = make_config("reference")
    with pytest.raises(ValueError, match="shapes"):
        kernel.outcomes(np.zeros(3, bool), np.zeros(2, bool), np.zeros(3, np.int64), cfg)


def test_public_element_rules_replay_the_parallel_env_bit_for_bit():
    # docs/rules.md, "One time step": the scalar rules the planner's numba searches call
    # (pursuit_turn_one, blue_controls_one, advance_row, can_fire_one, outcome_one) give the
    # env's own states, observations and outcomes, step by step, to a blue win (14 steps), a
    # red win (21) and a draw (100)
    import gs_marl

    cfg = make_config("reference")
    slow, fast = cfg.blue_speeds
    games = (
        ((-0.6, 0.1, 0.0), 3, kernel.Outcome.BLUE_WIN, 14),
        ((-0.6, 0.0, 0.0), 4, kernel.Outcome.RED_WIN, 21),
        ((-0.6, 0.0, 0.0), 7, kernel.Outcome.DRAW, 100),
    )
    for blue, action, outcome, steps in games:
        env = gs_marl.parallel_env(preset=cfg)
        obs, _ = env.reset(options={"blue": blue, "red": (0.0, 0.0, 0.0)})
        s = env.state()[None, :].copy()
        t, oc = np.zeros(1, np.int64), np.zeros(1, np.int8)
        bf, rf = np.zeros(1, np.bool_), np.zeros(1, np.bool_)
        bo, ro = np.zeros((1, 3)), np.zeros((1, 3))
        bt, bv = kernel.blue_controls_one(action, cfg.blue_turn_step, slow, fast)
        assert (bt, bv) == tuple(x[0] for x in kernel.blue_controls([action], cfg))
        while oc[0] == kernel.Outcome.NONE:
            rt = kernel.pursuit_turn_one(*obs["red_0"], cfg.red_turn_limit)
            assert rt == kernel.pursuit_turn(obs["red_0"], cfg.red_turn_limit)[0]
            kernel.advance_row(
                s,
                t,
                oc,
                0,
                bt,
                bv,
                rt,
                cfg.red_speed,
                cfg.targeting_range,
                cfg.targeting_half_angle,
                cfg.max_steps,
                bf,
                rf,
                bo,
                ro,
                False,
            )
            obs, _, _, _, infos = env.step({"blue_0": action, "red_0": rt})
            np.testing.assert_array_equal(s[0], env.state())
            np.testing.assert_array_equal(bo[0], obs["blue_0"])
            np.testing.assert_array_equal(ro[0], obs["red_0"])
            assert oc[0] == infos["blue_0"]["outcome"] and t[0] == infos["blue_0"]["step"]
            red_fires = kernel.can_fire_one(
                *s[0, 3:6], *s[0, 0:2], cfg.targeting_range, cfg.targeting_half_angle
            )
            blue_fires = kernel.can_fire_one(
                *s[0, 0:3], *s[0, 3:5], cfg.targeting_range, cfg.targeting_half_angle
            )
            assert (blue_fires, red_fires) == (bf[0], rf[0])
            assert (blue_fires, red_fires) == tuple(x[0] for x in kernel.can_fire(s, cfg))
            assert kernel.outcome_one(red_fires, blue_fires, t[0], cfg.max_steps, False) == oc[0]
        assert (oc[0], t[0]) == (outcome, steps)
    assert kernel.wrap_angle(3 * math.pi / 2) == -math.pi / 2
