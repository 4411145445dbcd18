"""The DQN trained on the ``paper`` preset as a policy: ``make_policy()`` loads ``weights.pt``
beside this file.

``act(obs[N, 3])`` returns blue's greedy action ``argmax_a Q(obs, a)`` for every row, as
int64. ``model.py`` here is a copy of ``baselines/dqn/model.py`` (tests/test_dqn.py keeps the
two identical), so that this submission's content hash (``files`` in submission.toml: this
file, ``model.py`` and ``weights.pt``) covers all the code it runs.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
WEIGHTS = HERE / "weights.pt"


def import_model(path: Path = HERE / "model.py"):
    """``model.py`` beside this file, imported by path under a name of its own."""
    name = "_gs_marl_dqn_model_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def make_policy(weights: str | Path = WEIGHTS):
    """The greedy policy (``model.GreedyPolicy``) of the Q-network stored in ``weights``."""
    import torch

    torch.set_num_threads(1)
    model = import_model()
    return model.GreedyPolicy(model.load_q_network(weights))
