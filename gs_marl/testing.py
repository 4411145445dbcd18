"""Compliance checks for users: will my policy be accepted, does my configuration's env pass?

``check_policy(spec)`` runs exactly the validation ``gs-marl submit`` runs (the sandbox: load,
play each track in two contained processes, check every action, the determinism and the
time and memory limits) and returns the :class:`~gs_marl.sandbox.Verdict`;
``assert_policy_valid(spec)`` raises on anything but VALID. ``check_env(config)`` runs the env
API battery (PettingZoo's ``parallel_api_test`` and ``api_test``, Gymnasium's ``check_env``,
and a native vector env round) on any configuration.

The pytest plugin (registered through the ``pytest11`` entry point as ``gs_marl``) makes
``pytest --gs-policy SPEC`` run these acceptance checks as collected tests (load, then per
track: play, actions, determinism; :mod:`gs_marl.pytest_plugin`), and offers the fixtures
``gs_policy_spec`` (the SPEC; the test is skipped without the option), ``gs_policy`` (the
loaded policy) and ``gs_policy_valid``, so a submission's own tests can say::

    from gs_marl.testing import assert_policy_valid

    def test_accepted(gs_policy_spec):
        assert_policy_valid(gs_policy_spec, tracks=["canonical"])
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import api_test, parallel_api_test

from gs_marl import sandbox
from gs_marl.config import EngagementConfig, make_config
from gs_marl.envs.parallel import env as aec_env
from gs_marl.envs.parallel import parallel_env
from gs_marl.registration import GYMNASIUM_ID
from gs_marl.sandbox import SandboxResult, Verdict
from gs_marl.scoring.tracks import board_tracks, get_track


def check_policy(spec: str, tracks: Sequence[str] | None = None, limits=None, sandboxed: bool = True):
    """The submit validation of ``spec``: a Verdict (``.ok``, ``.status``, ``.message``,
    ``.track``, ``.case``, ``.step``, ``.check``, ``.protection``). ``tracks`` defaults to
    every track submit scores."""

    chosen = [get_track(t) for t in (tracks if tracks is not None else list(board_tracks()))]
    limits = limits or sandbox.Limits()
    if sandboxed:
        return sandbox.run(str(spec), chosen, limits, want_rows=False).verdict
    return sandbox.check_and_score(str(spec), chosen, limits, want_rows=False).verdict


def load_task(sub, payload, limits, report):
    """A :func:`~gs_marl.sandbox.run_contained` task: nothing beyond the load."""

    meta = sub.metadata()
    if sub.side != "blue":
        return SandboxResult(
            Verdict("INVALID", f"side {sub.side!r}: every track scores a blue policy", check="actions"),
            submission=meta,
        )
    return SandboxResult(
        Verdict("VALID", f"loaded {meta['name']} ({meta['kind']}, content {meta['content_hash']})"),
        submission=meta,
    )


def load_in_sandbox(spec: str, limits=None):
    """The verdict of loading ``spec`` in a contained child (no play)."""

    return sandbox.run_contained(
        str(spec), "gs_marl.testing:load_task", None, limits or sandbox.Limits()
    ).verdict


def assert_policy_valid(spec: str, tracks: Sequence[str] | None = None, limits=None) -> None:
    """Raise AssertionError with the verdict unless ``spec`` would be accepted."""
    verdict = check_policy(spec, tracks, limits)
    if not verdict.ok:
        raise AssertionError(f"{spec} would be rejected: {verdict}")


def _config(config: Any, overrides: dict) -> EngagementConfig:
    if isinstance(config, dict):
        return make_config("reference", **{**config, **overrides})
    return make_config(config, **overrides)


def check_env(
    config: str | EngagementConfig | dict = "reference", num_cycles: int = 200, **overrides: Any
) -> list[str]:
    """Run the env API battery on a configuration; return the names of the checks passed.

    ``config`` is a preset name, an :class:`EngagementConfig` or a dict of fields (over the
    reference preset); ``overrides`` are more fields. Raises the failing check's error.
    """
    cfg = _config(config, overrides)
    passed = []
    parallel_api_test(parallel_env(preset=cfg), num_cycles=num_cycles)
    passed.append("pettingzoo.parallel_api_test")
    api_test(aec_env(preset=cfg), num_cycles=num_cycles)
    passed.append("pettingzoo.api_test")
    env = gym.make(GYMNASIUM_ID, preset=cfg)
    try:
        gym_check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
    passed.append("gymnasium.check_env")
    venv = gym.make_vec(GYMNASIUM_ID, num_envs=8, vectorization_mode="vector_entry_point", preset=cfg)
    try:
        obs, _ = venv.reset(seed=0)
        assert venv.observation_space.contains(obs), "vector env: reset observation out of space"
        venv.action_space.seed(0)
        for _ in range(min(num_cycles, cfg.max_steps + 2)):
            obs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
            assert obs.shape == (8, 3) and rew.shape == (8,), "vector env: wrong batch shapes"
            assert np.all(np.isfinite(obs)), "vector env: non-finite observation"
            assert venv.observation_space.contains(obs), "vector env: observation out of space"
    finally:
        venv.close()
    passed.append("vector env round")
    return passed
