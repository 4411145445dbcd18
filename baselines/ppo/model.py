"""PPO's network at inference: features, the actor-critic, the argmax policy, checkpoints.

What a trained PPO model needs to act, apart from its trainer (``ppo.py``): ``policy.py``
imports this file alone, so editing the trainer does not change the submission's content hash.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from torch.distributions import Categorical

FEATURE_SIZES = {"raw": 3, "cartesian": 4, "polar": 9}


def features(obs: torch.Tensor, kind: str) -> torch.Tensor:
    """Transforms of the paper-form observation (x, y, th) only: no clock, no extra state.

    'polar' adds what the firing test reads: the range, red's aim error at blue (the bearing
    of blue in red's frame) and blue's aim error at red, each angle as cos and sin.
    """
    x, y, th = obs[:, 0], obs[:, 1], obs[:, 2]
    if kind == "raw":
        return obs
    cart = [x, y, torch.cos(th), torch.sin(th)]
    if kind == "cartesian":
        return torch.stack(cart, 1)
    if kind != "polar":
        raise ValueError(f"features must be one of {sorted(FEATURE_SIZES)}, got {kind!r}")
    r = torch.sqrt(x * x + y * y)
    red_aim = torch.atan2(y, x)
    blue_aim = th - torch.atan2(-y, -x)
    polar = [r, torch.cos(red_aim), torch.sin(red_aim), torch.cos(blue_aim), torch.sin(blue_aim)]
    return torch.stack(cart + polar, 1)


def layer_init(layer: nn.Linear, std: float = math.sqrt(2), bias: float = 0.0) -> nn.Linear:
    """Orthogonal weights and constant bias, as in CleanRL."""
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


def mlp(width_in: int, hidden, width_out: int, out_std: float) -> nn.Sequential:
    layers, width = [], width_in
    for h in hidden:
        layers += [layer_init(nn.Linear(width, h)), nn.Tanh()]
        width = h
    layers.append(layer_init(nn.Linear(width, width_out), std=out_std))
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Observation (N, 3) -> action logits (N, 10) and value (N,), two MLPs on :func:`features`."""

    def __init__(self, kind: str = "polar", hidden=(128, 128), n_actions: int = 10):
        super().__init__()
        self.kind, self.hidden = kind, tuple(hidden)
        width = FEATURE_SIZES[kind]
        self.actor = mlp(width, self.hidden, n_actions, out_std=0.01)
        self.critic = mlp(width, self.hidden, 1, out_std=1.0)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(features(obs, self.kind)).squeeze(1)

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(features(obs, self.kind))

    def act_and_value(self, obs: torch.Tensor, action: torch.Tensor | None = None):
        """Sample (or score the given) actions: ``(action, log_prob, entropy, value)``."""
        z = features(obs, self.kind)
        dist = Categorical(logits=self.actor(z))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.critic(z).squeeze(1)

    def spec(self) -> dict:
        return {"kind": self.kind, "hidden": list(self.hidden)}


class ArgmaxPolicy:
    """The common policy protocol over the actor: ``act(obs[N, 3]) -> argmax logits`` (int64)."""

    side = "blue"

    def __init__(self, model: ActorCritic):
        self.model = model.eval()

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, 3))
        return self.model.logits(o).argmax(1).numpy().astype(np.int64)

    def reset(self) -> None:
        pass


def save_checkpoint(path, model: ActorCritic, **extra) -> None:
    """``{"spec", "state_dict", **extra}`` (``extra``: the run's args, its evaluation row)."""
    torch.save({"spec": model.spec(), "state_dict": model.state_dict(), **extra}, path)


def load_model(path: str | Path) -> ActorCritic:
    """The actor-critic of a checkpoint written by :func:`save_checkpoint`."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    model = ActorCritic(**ckpt["spec"])
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()
