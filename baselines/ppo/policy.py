"""The shipped PPO model as a policy: ``make_policy()`` loads ``weights.pt`` beside this file.

``act(obs[N, 3])`` returns blue's most probable action under the actor, ``argmax`` of its
logits, for every row, as int64: deterministic, batched, paper-form observations in (see
gs_marl.policies.base). Only ``model.py`` is imported (the network), never the trainer: the
submission's content hash (``files`` in submission.toml) covers this file, ``model.py`` and
``weights.pt``.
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
    name = "_gs_marl_ppo_model_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def make_policy(weights: str | Path = WEIGHTS):
    """The argmax policy (``model.ArgmaxPolicy``) of the actor stored in ``weights``."""
    import torch

    torch.set_num_threads(1)
    model = import_model()
    return model.ArgmaxPolicy(model.load_model(weights))
