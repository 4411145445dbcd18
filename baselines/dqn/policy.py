"""The shipped DQN as a policy: ``make_policy()`` loads ``weights.pt`` beside this file.

``act(obs[N, 3])`` returns blue's greedy action ``argmax_a Q(obs, a)`` for every row, as
int64: deterministic, batched, paper-form observations in (see gs_marl.policies.base).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))
import dqn  # noqa: E402  (the file beside this one)

WEIGHTS = HERE / "weights.pt"


def make_policy(weights: str | Path = WEIGHTS) -> dqn.GreedyPolicy:
    """The greedy policy of the Q-network stored in ``weights``."""
    import torch

    torch.set_num_threads(1)
    return dqn.GreedyPolicy(dqn.load_q_network(weights))
