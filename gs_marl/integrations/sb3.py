"""Stable-Baselines3 on the engagement: a ``VecEnv`` of N games, one kernel call a step.

SB3 takes only its own ``VecEnv`` (a Gymnasium ``VectorEnv`` such as ``gym.make_vec(...,
vectorization_mode="vector_entry_point")`` is refused as "not a Gymnasium environment"), and
``make_vec_env`` steps N single envs one by one. :class:`GreedyShooterSB3VecEnv` is the native
vector env's step (:class:`gs_marl.envs.vector.GreedyShooterVectorEnv`, or
:class:`gs_marl.envs.red.GreedyShooterRedVectorEnv` with ``side="red"``) in SB3's form: one call
of :func:`gs_marl.kernel.step_actions_inplace` for all N games, and SB3's same-step autoreset
(a game that ends returns its next game's first observation, the last one in
``info["terminal_observation"]``, and ``info["TimeLimit.truncated"]`` on a draw)::

    from stable_baselines3 import PPO
    from gs_marl.integrations.sb3 import GreedyShooterSB3VecEnv, write_sb3_submission

    env = GreedyShooterSB3VecEnv(num_envs=64, preset="reference", seed=0)
    model = PPO("MlpPolicy", env, seed=0).learn(200_000)
    write_sb3_submission("runs/sb3_ppo", model, name="sb3-ppo")  # then: gs-marl submit runs/sb3_ppo

Needs the ``sb3`` extra (``pip install "gs-marl[sb3]"``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from gs_marl import kernel, suites
from gs_marl.actions import check_blue_actions, check_red_actions
from gs_marl.config import EngagementConfig
from gs_marl.envs.parallel import observation_space, red_action_space, resolve_config, reward_table
from gs_marl.envs.red import make_blue
from gs_marl.integrations import require
from gs_marl.kernel import Outcome
from gs_marl.policies.base import as_policy, check_side, reset_policy
from gs_marl.policies.scripted import GreedyShooter
from gs_marl.submissions.writing import write_submission

vec_env = require("stable_baselines3.common.vec_env", "gs_marl.integrations.sb3")

_NONE, _DRAW = int(Outcome.NONE), int(Outcome.DRAW)


class GreedyShooterSB3VecEnv(vec_env.VecEnv):
    """``num_envs`` engagements as an SB3 ``VecEnv``, the learner flying ``side``.

    ``side="blue"``: blue learns (``Discrete(10)``) against ``opponent``, a red policy (None:
    the greedy shooter, computed inside the kernel call). ``side="red"``: red learns, in red's
    action form (``Box(-R, R, (1,))``, or ``Discrete(K)`` under ``red_actions="discrete"``),
    against ``opponent``, a blue policy or submission spec (None: ``BrakeAndTurn``, as
    :func:`gs_marl.envs.red.make_blue`). Observations, rewards, starts (the training
    distribution, drawn from a generator seeded by ``seed`` or :meth:`seed`) and outcomes are
    the native vector env's. The opponent is asked once per step for all N games and reset on
    :meth:`reset` only. ``info`` of game i: ``outcome`` and ``step`` (of the game that just
    ended, on its last step).
    """

    def __init__(
        self,
        num_envs: int = 8,
        preset: str | EngagementConfig = "reference",
        side: str = "blue",
        opponent: Any = None,
        seed: int | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.side = check_side(side)
        self.config = resolve_config(preset, None, overrides)
        n = int(num_envs)
        if side == "blue":
            action_space = spaces.Discrete(10)
            self.opponent = None if opponent is None else as_policy(opponent, "red")
            if self.opponent is None and self.config.observation_noise:
                # under noise red acts on its noisy observation, outside the kernel
                self.opponent = GreedyShooter("red", config=self.config)
        else:
            action_space = red_action_space(self.config)
            self.opponent = make_blue(opponent, self.config)
        self.render_mode = None
        super().__init__(n, observation_space(self.config), action_space)
        learner = 0 if side == "blue" else 1
        table = reward_table(self.config)
        self.reward_by_outcome = np.array([table[o][learner] for o in range(len(Outcome))])
        self.rng = np.random.default_rng(seed)
        self.state = np.zeros((n, 6))
        self.t = np.zeros(n, np.int64)
        self.outcome = np.zeros(n, np.int8)
        self.blue_obs = np.zeros((n, 3))
        self.red_obs = np.zeros((n, 3))
        self.actions: np.ndarray | None = None
        self.started = False

    # ------------------------------------------------------------------ SB3's VecEnv API
    def seed(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)
        return [seed] * self.num_envs

    def reset(self) -> np.ndarray:
        self.state[:] = suites.training_starts(self.rng, self.num_envs, self.config)
        self.t[:] = 0
        self.outcome[:] = _NONE
        self.blue_obs[:], self.red_obs[:] = kernel.observe(self.state)
        reset_policy(self.opponent)
        self.started = True
        return self.observe()

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions)

    def step_wait(self):
        if not self.started:
            raise RuntimeError("step() called before reset(): call reset() first")
        n, cfg = self.num_envs, self.config
        blue_seen, red_seen = self.seen
        if self.side == "blue":
            blue = check_blue_actions(self.actions.reshape(-1), n)
            red = None if self.opponent is None else check_red_actions(self.opponent.act(red_seen), n, cfg)
        else:
            red = check_red_actions(self.red_form(self.actions), n, cfg)
            blue = check_blue_actions(self.opponent.act(blue_seen), n)
        kernel.step_actions_inplace(
            self.state, self.t, self.outcome, blue, cfg, red, self.blue_obs, self.red_obs
        )
        rewards = self.reward_by_outcome[self.outcome].astype(np.float32)
        dones = self.outcome != _NONE
        infos = [{"outcome": int(o), "step": int(s)} for o, s in zip(self.outcome, self.t)]
        ended = np.flatnonzero(dones)
        if ended.size:
            last = self.learner_obs(*kernel.observe(self.state[ended]))
            for j, i in enumerate(ended):
                infos[i]["terminal_observation"] = last[j]
                infos[i]["TimeLimit.truncated"] = bool(self.outcome[i] == _DRAW)
            starts = suites.training_starts(self.rng, ended.size, cfg)
            self.state[ended] = starts
            self.t[ended] = 0
            self.outcome[ended] = _NONE
            self.blue_obs[ended], self.red_obs[ended] = kernel.observe(starts)
        return self.observe(), rewards, dones, infos

    def close(self) -> None:
        self.started = False

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * self.count(indices)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * self.count(indices)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.count(indices)

    def count(self, indices) -> int:
        """How many games SB3's ``indices`` (None: all, an int, or a sequence) name."""
        if indices is None:
            return self.num_envs
        return 1 if isinstance(indices, (int, np.integer)) else len(indices)

    # ------------------------------------------------------------------ the engagement
    def observe(self) -> np.ndarray:
        """The learner's observations (N, 3); under noise, drawn now, with the opponent's."""
        if self.config.observation_noise:
            self.seen = kernel.noisy_observations(self.blue_obs, self.red_obs, self.config, self.rng)
        else:
            self.seen = (self.blue_obs.copy(), self.red_obs.copy())
        return self.learner_obs(*self.seen)

    def learner_obs(self, blue_obs: np.ndarray, red_obs: np.ndarray) -> np.ndarray:
        return (blue_obs if self.side == "blue" else red_obs).copy()

    def red_form(self, actions: np.ndarray) -> np.ndarray:
        """SB3's red actions, (N,) or (N, 1), as (N,): indices under a discrete form, turns
        otherwise (checked by :func:`gs_marl.rollout.check_red_actions`, nothing cast)."""
        return actions.reshape(-1)

    def world_state(self) -> np.ndarray:
        """The (N, 6) world states ``(xb, yb, hb, xr, yr, hr)``."""
        return self.state.copy()


class SB3Policy:
    """An SB3 model as a gs-marl policy of ``side``: ``act(obs[N, 3])`` is the model's
    deterministic action for every row, in the side's action form (blue: int64 indices; red:
    float64 turns, or int64 indices under a discrete red form)."""

    def __init__(self, model: Any, side: str = "blue") -> None:
        self.model = model
        self.side = check_side(side)

    def act(self, obs: np.ndarray) -> np.ndarray:
        actions, _ = self.model.predict(np.asarray(obs, np.float64), deterministic=True)
        actions = np.asarray(actions).reshape(len(obs), -1)[:, 0]
        if actions.dtype.kind in "iu":
            return actions.astype(np.int64)
        return actions.astype(np.float64)


def load_sb3_policy(path: str | Path, algorithm: str, side: str = "blue") -> SB3Policy:
    """The policy of an SB3 model saved at ``path`` (``model.save``) by ``algorithm``
    (``"PPO"``, ``"DQN"``, ... : a class of ``stable_baselines3``), on the CPU, one thread."""
    sb3 = require("stable_baselines3", "an SB3 submission")
    torch = require("torch", "an SB3 submission")
    torch.set_num_threads(1)
    model = getattr(sb3, algorithm).load(str(path), device="cpu")
    return SB3Policy(model, side)


#: policy.py of an SB3 submission: the saved model beside it, loaded by its algorithm's class.
POLICY_TEMPLATE = '''"""An SB3 {algorithm} model as a gs-marl policy: make_policy() loads weights.zip beside this file."""

from pathlib import Path

HERE = Path(__file__).resolve().parent


def make_policy():
    from gs_marl.integrations.sb3 import load_sb3_policy

    return load_sb3_policy(HERE / "weights.zip", algorithm="{algorithm}", side="{side}")
'''


def side_of(model: Any, side: str | None = None) -> str:
    """The side an SB3 ``model`` plays: its env's ``side`` (a :class:`GreedyShooterSB3VecEnv`
    it was trained on), else its action space's form (``Discrete(10)``: blue's ten actions;
    ``Box``, or ``Discrete(K)`` for another K: a red form). A ``side`` given as well must agree
    (a ValueError says why not), except that a red can fly blue's ``Discrete(10)`` (the
    ``symmetric`` variant) when no env says otherwise."""
    env = model.get_env() if callable(getattr(model, "get_env", None)) else None
    env_side = None
    if env is not None:
        try:
            env_side = env.get_attr("side")[0]
        except AttributeError:
            env_side = None
    if env_side in ("blue", "red"):
        found, why = env_side, f"it was trained on a GreedyShooterSB3VecEnv with side={env_side!r}"
    else:
        space = model.action_space
        blue_form = isinstance(space, spaces.Discrete) and int(space.n) == 10
        found = "blue" if blue_form else "red"
        why = f"its action space is {space}, " + (
            "blue's ten actions" if blue_form else "a red action form (blue flies Discrete(10))"
        )
        if side is not None and check_side(side) == "red" and blue_form:
            return "red"
    if side is not None and check_side(side) != found:
        raise ValueError(f"side={side!r} contradicts the model: {why}; leave side out to take the model's")
    return found


def write_sb3_submission(
    directory: str | Path,
    model: Any,
    *,
    name: str,
    side: str | None = None,
    description: str = "",
    preset: str = "reference",
    variant: str | None = None,
    authors=("gs-marl user",),
    overwrite: bool = False,
) -> Path:
    """``directory`` as a ready submission of the trained SB3 ``model`` (its ``weights.zip``
    and a ``policy.py`` that loads it), checked as :func:`gs_marl.submissions.writing.write_submission`
    checks (and, like it, written whole or not at all); ``gs-marl submit DIR`` takes it as it
    is. The side is the model's (:func:`side_of`); a ``side`` that contradicts it is a
    ValueError."""

    side = side_of(model, side)
    algorithm = type(model).__name__
    with tempfile.TemporaryDirectory() as tmp:
        weights = Path(tmp) / "weights.zip"
        model.save(str(weights))
        return write_submission(
            directory,
            name=name,
            side=side,
            policy_source=POLICY_TEMPLATE.format(algorithm=algorithm, side=side),
            weights=weights,
            description=description or f"Stable-Baselines3 {algorithm}, {side}",
            preset=preset,
            variant=variant,
            authors=authors,
            overwrite=overwrite,
        )
