"""The DQN's network at inference: features, the Q-network, the greedy policy, checkpoints.

What a trained DQN needs to act, apart from its trainer (``dqn.py``): ``policy.py`` imports
this file alone, so editing the trainer does not change the submission's content hash.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

FEATURE_SIZES = {"raw": 3, "signed": 10}
#: float32 stand-in for the kernel's reversal tolerance (float32 resolves about 2.4e-7 rad at pi).
SIGNED_BEARING_TOLERANCE = 1e-6


def features(obs: torch.Tensor, kind: str) -> torch.Tensor:
    """Transforms of the paper-form observation (x, y, th) only: no clock, no extra state.

    'raw' is the observation itself (the paper's input). 'signed' is x, y, cos th, sin th, the
    range, cos and sin of red's aim error at blue (blue's bearing in red's frame) and of blue's
    aim error at red, and red's bearing itself over pi with the kernel's reversal tie-break.
    """
    if kind == "raw":
        return obs
    if kind != "signed":
        raise ValueError(f"features must be one of {sorted(FEATURE_SIZES)}, got {kind!r}")
    x, y, th = obs[:, 0], obs[:, 1], obs[:, 2]
    r = torch.sqrt(x * x + y * y)
    red_aim = torch.atan2(y, x)
    blue_aim = th - torch.atan2(-y, -x)
    # Red's bearing in [-pi, pi) as red's pursuit turn reads it: a bearing at +pi (blue dead
    # astern) counts as -pi, the tie-break that makes red turn clockwise there. cos and sin are
    # continuous across the tail; this is not, so the network can tell which side red turns to
    # on the line where the dynamics jump.
    signed = torch.where(red_aim > math.pi - SIGNED_BEARING_TOLERANCE, red_aim - 2 * math.pi, red_aim)
    return torch.stack(
        [
            x,
            y,
            torch.cos(th),
            torch.sin(th),
            r,
            torch.cos(red_aim),
            torch.sin(red_aim),
            torch.cos(blue_aim),
            torch.sin(blue_aim),
            signed / math.pi,
        ],
        1,
    )


class QNetwork(nn.Module):
    """Observation (N, 3) -> Q-values (N, 10) through an MLP on :func:`features`."""

    def __init__(self, kind: str = "signed", hidden=(128, 128, 128), n_actions: int = 10):
        super().__init__()
        if kind not in FEATURE_SIZES:
            raise ValueError(f"features must be one of {sorted(FEATURE_SIZES)}, got {kind!r}")
        self.kind, self.hidden = kind, tuple(hidden)
        layers, width = [], FEATURE_SIZES[kind]
        for h in self.hidden:
            layers += [nn.Linear(width, h), nn.ReLU(inplace=True)]  # in place: one tensor less per layer
            width = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(width, n_actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.from_features(features(obs, self.kind))

    def from_features(self, f: torch.Tensor) -> torch.Tensor:
        """Q-values from ``features(obs, self.kind)``, so that one computation of the features
        can serve two networks (the trainer's TD loss)."""
        return self.head(self.body(f))

    def spec(self) -> dict:
        return {"kind": self.kind, "hidden": list(self.hidden)}


class GreedyPolicy:
    """The common policy protocol over a Q-network: ``act(obs[N, 3]) -> argmax_a Q`` (int64)."""

    side = "blue"

    def __init__(self, q_network: QNetwork):
        self.q_network = q_network.eval()

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, 3))
        return self.q_network(o).argmax(1).numpy().astype(np.int64)

    def reset(self) -> None:
        pass


def save_checkpoint(path, q_network: QNetwork, **extra) -> None:
    """``{"spec", "state_dict", **extra}`` (``extra``: the run's args, its evaluation row)."""
    torch.save({"spec": q_network.spec(), "state_dict": q_network.state_dict(), **extra}, path)


def load_q_network(path: str | Path) -> QNetwork:
    """The Q-network of a checkpoint written by :func:`save_checkpoint`."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    spec = dict(ckpt["spec"])
    if spec.pop("dueling", False):  # older checkpoints name the head they did not have
        raise ValueError(f"{path}: a dueling network; this loader has the plain head only")
    net = QNetwork(**spec)
    net.load_state_dict(ckpt["state_dict"])
    return net.eval()
