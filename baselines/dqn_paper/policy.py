"""The DQN trained on the ``paper`` preset as a policy: ``make_policy()`` loads ``weights.pt``
beside this file.

``act(obs[N, 3])`` returns blue's greedy action ``argmax_a Q(obs, a)`` for every row, as
int64. ``model.py`` here is a copy of ``baselines/dqn/model.py`` (tests/test_dqn.py keeps the
two identical), so that this submission's content hash (``files`` in submission.toml: this
file, ``model.py`` and ``weights.pt``) covers all the code it runs.
"""

from __future__ import annotations

from pathlib import Path

from gs_marl import import_file
from gs_marl.integrations import require

HERE = Path(__file__).resolve().parent
WEIGHTS = HERE / "weights.pt"


def make_policy(weights: str | Path = WEIGHTS):
    """The greedy policy (``model.GreedyPolicy``) of the Q-network stored in ``weights``."""
    torch = require("torch", "a learned baseline")
    torch.set_num_threads(1)
    model = import_file(HERE / "model.py")
    return model.GreedyPolicy(model.load_q_network(weights))
