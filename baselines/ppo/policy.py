"""The shipped PPO model as a policy: ``make_policy()`` loads ``weights.pt`` beside this file.

``act(obs[N, 3])`` returns blue's most probable action under the actor, ``argmax`` of its
logits, for every row, as int64: deterministic, batched, paper-form observations in (see
gs_marl.policies.base). Only ``model.py`` is imported (the network), never the trainer: the
submission's content hash (``files`` in submission.toml) covers this file, ``model.py`` and
``weights.pt``.
"""

from __future__ import annotations

from pathlib import Path

from gs_marl import import_file
from gs_marl.integrations import require

HERE = Path(__file__).resolve().parent
WEIGHTS = HERE / "weights.pt"


def make_policy(weights: str | Path = WEIGHTS):
    """The argmax policy (``model.ArgmaxPolicy``) of the actor stored in ``weights``."""
    torch = require("torch", "a learned baseline")
    torch.set_num_threads(1)
    model = import_file(HERE / "model.py")
    return model.ArgmaxPolicy(model.load_model(weights))
