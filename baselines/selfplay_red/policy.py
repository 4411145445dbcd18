"""A self-play snapshot as a policy: ``make_policy()`` loads ``weights.pt`` beside this file.

Written by ``gs-marl selfplay`` as the ``policy.py`` of every snapshot directory, beside a copy
of ``baselines/dqn/model.py`` (the network). The checkpoint names the side it plays and, for a
red that flies a continuous turn, the turn of each of its network's actions
(``linspace(-R, R, 9)``); ``act(obs[N, 3])`` is then that turn of ``argmax_a Q(obs, a)``
(float64), else the index itself (int64: blue's action, or red's under a discrete form).
Deterministic, batched, stateless.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gs_marl import import_file

HERE = Path(__file__).resolve().parent
WEIGHTS = HERE / "weights.pt"


class SnapshotPolicy:
    def __init__(self, q_network, side: str, turns=None):
        self.q_network, self.side = q_network.eval(), side
        self.turns = None if turns is None else np.asarray(turns, np.float64)

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, 3))
            index = self.q_network(o).argmax(1).numpy().astype(np.int64)
        return index if self.turns is None else self.turns[index]

    def reset(self) -> None:
        pass


def make_policy(weights: str | Path = WEIGHTS) -> SnapshotPolicy:
    import torch

    torch.set_num_threads(1)
    model = import_file(HERE / "model.py")
    ckpt = torch.load(weights, map_location="cpu", weights_only=True)
    net = model.QNetwork(**ckpt["spec"], n_actions=ckpt["n_actions"])
    net.load_state_dict(ckpt["state_dict"])
    return SnapshotPolicy(net, ckpt["side"], ckpt["turns"])
