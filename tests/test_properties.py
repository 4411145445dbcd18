"""Property tests (hypothesis): the engagement is invariant under rigid motions of the whole
world, and the vector env is N single envs, step for step."""

import math

import numpy as np
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

import gs_marl
from gs_marl import suites
from gs_marl.envs.gymnasium_env import GreedyShooterEnv
from gs_marl.envs.vector import GreedyShooterVectorEnv
from gs_marl.policies import GreedyShooter

TWO_PI = 2 * math.pi
EPS = 1e-7  # a firing test this close to its boundary may go either way under rounding
angles = st.floats(0.0, TWO_PI, exclude_max=True, allow_nan=False)
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _robust(state, cfg):
    """True if no firing test of ``state`` lies within EPS of its boundary (test oracle)."""
    for a, b in ((0, 3), (3, 0)):
        dx, dy = state[b] - state[a], state[b + 1] - state[a + 1]
        d = math.hypot(dx, dy)
        off = abs(math.remainder(state[a + 2] - math.atan2(dy, dx), TWO_PI))
        surely_not = d > cfg.targeting_range + EPS or off > cfg.targeting_half_angle + EPS
        surely = d < cfg.targeting_range - EPS and off < cfg.targeting_half_angle - EPS
        if not (surely_not or surely):
            return False
    return True


def _moved(pose, theta, tx, ty):
    x, y, h = pose
    c, s = math.cos(theta), math.sin(theta)
    return (c * x - s * y + tx, s * x + c * y + ty, (h + theta) % TWO_PI)


def _assert_obs_close(a, b):
    np.testing.assert_allclose(a[:2], b[:2], rtol=0, atol=1e-9)
    assert abs(math.remainder(a[2] - b[2], TWO_PI)) < 1e-9


@SETTINGS
@given(
    preset=st.sampled_from(["reference", "paper"]),
    red_heading=angles,
    distance=st.floats(0.3, 2.0),
    bearing=angles,
    blue_heading=angles,
    theta=angles,
    tx=st.floats(-5, 5),
    ty=st.floats(-5, 5),
    actions=st.lists(st.integers(0, 9), min_size=1, max_size=30),
)
def test_rigid_motion_changes_no_observation_and_no_outcome(
    preset, red_heading, distance, bearing, blue_heading, theta, tx, ty, actions
):
    cfg = gs_marl.make_config(preset)
    red = (0.3, -0.2, red_heading)
    blue = (red[0] + distance * math.cos(bearing), red[1] + distance * math.sin(bearing), blue_heading)
    start = np.array([*blue, *red])
    assume(_robust(start, cfg))
    a, b = GreedyShooterEnv(preset=cfg), GreedyShooterEnv(preset=cfg)
    try:
        obs_a, _ = a.reset(options={"blue": blue, "red": red})
    except ValueError:  # a firing start, rejected; the moved one must be rejected too
        obs_a = None
    try:
        obs_b, _ = b.reset(options={"blue": _moved(blue, theta, tx, ty), "red": _moved(red, theta, tx, ty)})
    except ValueError:
        obs_b = None
    assert (obs_a is None) == (obs_b is None)
    if obs_a is None:
        event("firing start")
        return
    _assert_obs_close(obs_a, obs_b)
    for k in range(cfg.max_steps):  # whole episodes: the drawn actions, repeated
        action = actions[k % len(actions)]
        obs_a, ra, ta, ua, info_a = a.step(action)
        obs_b, rb, tb, ub, info_b = b.step(action)
        if info_a["outcome"] != info_b["outcome"]:
            # only a measure-zero boundary case may differ
            assert not _robust(a.state(), cfg) or not _robust(b.state(), cfg)
            event("boundary case")
            return
        _assert_obs_close(obs_a, obs_b)
        assert (ra, ta, ua, info_a) == (rb, tb, ub, info_b)
        if ta or ua:
            break
    event(f"outcome {info_a['outcome']}")


def _compare_vector_with_singles(n, start_seed, action_seed, preset, explicit_red, steps=100):
    cfg = gs_marl.make_config(preset)
    starts = suites.training_starts(np.random.default_rng(start_seed), n, cfg)
    red = GreedyShooter("red", config=cfg) if explicit_red else None
    vec = GreedyShooterVectorEnv(n, preset=cfg, red_policy=red)
    vobs, vinfo = vec.reset(seed=0, options={"blue": starts[:, :3], "red": starts[:, 3:]})
    singles = [GreedyShooterEnv(preset=cfg, red_policy=red) for _ in range(n)]
    live = np.ones(n, bool)
    for i, env in enumerate(singles):
        obs, info = env.reset(options={"blue": starts[i, :3], "red": starts[i, 3:]})
        np.testing.assert_array_equal(vobs[i], obs)
        assert info == {"outcome": int(vinfo["outcome"][i]), "step": int(vinfo["step"][i])}
    rng = np.random.default_rng(action_seed)
    for _ in range(steps):
        actions = rng.integers(0, 10, n)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        for i in np.flatnonzero(live):
            obs, rew, term, trunc, info = singles[i].step(int(actions[i]))
            np.testing.assert_array_equal(vobs[i], obs)
            np.testing.assert_array_equal(vec.world_state()[i], singles[i].state())
            assert (float(vrew[i]), bool(vterm[i]), bool(vtrunc[i])) == (rew, term, trunc)
            assert info == {"outcome": int(vinfo["outcome"][i]), "step": int(vinfo["step"][i])}
            live[i] = not (term or trunc)
        if not live.any():
            break
    return live


@SETTINGS
@given(
    n=st.integers(1, 6),
    start_seed=st.integers(0, 2**32 - 1),
    action_seed=st.integers(0, 2**32 - 1),
    preset=st.sampled_from(["reference", "paper"]),
    explicit_red=st.booleans(),
)
def test_vector_env_equals_single_envs(n, start_seed, action_seed, preset, explicit_red):
    _compare_vector_with_singles(n, start_seed, action_seed, preset, explicit_red)


def test_vector_env_equals_single_envs_on_the_parallel_path():
    """Above the kernel's threading threshold (256 games) the batch runs on all cores."""
    n = gs_marl.kernel.PARALLEL_THRESHOLD + 44
    _compare_vector_with_singles(n, 1, 2, "reference", explicit_red=False, steps=30)
