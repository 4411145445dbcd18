"""Wrappers over the ParallelEnv.

:class:`SingleAgentParallelEnv` plays one side with a fixed policy and leaves a one-agent
ParallelEnv for the other: how a MARL library trains blue against the scripted shooter::

    from gs_marl import parallel_env
    from gs_marl.envs.wrappers import SingleAgentParallelEnv
    from gs_marl.policies import GreedyShooter

    base = parallel_env(preset="paper")
    env = SingleAgentParallelEnv(base, opponent=GreedyShooter("red", config=base.config))
    env.possible_agents   # ['blue_0']
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from gs_marl.envs.parallel import BLUE, RED, GreedyShooterParallelEnv
from gs_marl.policies.base import as_policy, check_side, reset_policy

_AGENT_OF_SIDE = {"blue": BLUE, "red": RED}


class SingleAgentParallelEnv(ParallelEnv):
    """A one-agent ParallelEnv: ``opponent`` plays ``opponent_side``, you play the other.

    ``opponent`` is any policy of the :mod:`gs_marl.policies` protocol; it is ``reset()`` on
    every ``reset`` and asked ``act(obs[1, 3])`` each step with its own paper-form
    observation. ``opponent_side`` defaults to ``opponent.side`` ("blue" or "red"). Spaces,
    rewards, infos, ``state()`` and rendering are the wrapped env's, for the remaining agent.
    Your action is checked before the opponent is asked, so a bad one changes nothing.
    """

    def __init__(
        self, env: GreedyShooterParallelEnv, opponent: Any, opponent_side: str | None = None
    ) -> None:
        if opponent_side is None:
            side = getattr(opponent, "side", None)
            if side is None:
                raise ValueError("opponent has no side attribute: give opponent_side='blue' or 'red'")
            opponent_side = side
        self.opponent_side = check_side(opponent_side)
        self.opponent = as_policy(opponent, self.opponent_side)
        self.env = env
        self.opponent_agent = _AGENT_OF_SIDE[self.opponent_side]
        self.agent = RED if self.opponent_agent == BLUE else BLUE
        self.possible_agents = [self.agent]
        self.agents: list[str] = []
        self.metadata = dict(env.metadata, name=f"{env.metadata['name']}_vs_{self.opponent_side}_policy")
        self.render_mode = env.render_mode
        self.observation_spaces = {self.agent: env.observation_space(self.agent)}
        self.action_spaces = {self.agent: env.action_space(self.agent)}
        self.state_space = env.state_space
        self._opponent_obs: np.ndarray | None = None

    @property
    def config(self):
        return self.env.config

    @property
    def unwrapped(self) -> ParallelEnv:
        return self.env.unwrapped

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        reset_policy(self.opponent)
        self._opponent_obs = obs[self.opponent_agent]
        self.agents = [self.agent]
        return {self.agent: obs[self.agent]}, {self.agent: infos[self.agent]}

    def step(self, actions: dict):
        if not isinstance(actions, dict) or self.agent not in actions:
            got = sorted(map(str, actions)) if isinstance(actions, dict) else repr(actions)
            raise ValueError(f"actions must be a dict with an entry for {self.agent!r}, got {got}")
        if len(actions) != 1:
            raise ValueError(
                f"actions has entries for agents other than {self.agent!r}: "
                f"{sorted(map(str, actions))} (the opponent is played by the wrapper)"
            )
        red_turns = self.env.config.red_action_count is None
        placeholder = 0.0 if self.opponent_agent == RED and red_turns else 0
        both = {self.agent: actions[self.agent], self.opponent_agent: placeholder}
        self.env.check_actions(both)  # raises on a bad action before the opponent acts
        move = np.asarray(self.opponent.act(self._opponent_obs[None, :])).reshape(-1)
        if move.size != 1:
            raise ValueError(f"opponent returned {move.size} actions for one game: {move!r}")
        both[self.opponent_agent] = move if self.opponent_agent == RED else move[0]
        obs, rewards, terms, truncs, infos = self.env.step(both)
        self._opponent_obs = obs[self.opponent_agent]
        a = self.agent
        if terms[a] or truncs[a]:
            self.agents = []
        return {a: obs[a]}, {a: rewards[a]}, {a: terms[a]}, {a: truncs[a]}, {a: infos[a]}

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self, mode: str | None = None):
        return self.env.render(mode)

    def close(self) -> None:
        self.env.close()
