"""The shipped PPO model as a policy: ``make_policy()`` loads ``weights.pt`` beside this file.

``act(obs[N, 3])`` returns blue's most probable action under the actor, ``argmax`` of its
logits, for every row, as int64: deterministic, batched, paper-form observations in (see
gs_marl.policies.base).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))
import ppo  # noqa: E402  (the file beside this one)

WEIGHTS = HERE / "weights.pt"


def make_policy(weights: str | Path = WEIGHTS) -> ppo.ArgmaxPolicy:
    """The argmax policy of the actor stored in ``weights``."""
    import torch

    torch.set_num_threads(1)
    return ppo.ArgmaxPolicy(ppo.load_model(weights))
