"""Bridges to the RL libraries researchers use, each behind its optional extra.

- :mod:`gs_marl.integrations.sb3`: Stable-Baselines3 (``pip install "gs-marl[sb3]"``): a
  ``VecEnv`` of N games stepped in one kernel call, either side the learner; an SB3 model as a
  gs-marl policy; a trained model written as a ready submission directory.

RLlib and TorchRL need no adapter: they take the PettingZoo ``parallel_env`` as it is
(``examples/rllib_selfplay.py``, ``examples/torchrl_ippo.py``, docs/integrations.md).
Importing this package imports none of the libraries; :func:`require` names the extra to
install when one is missing.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: module -> the extra of gs-marl that installs it
EXTRAS = {
    "torch": "torch",
    "stable_baselines3": "sb3",
    "ray": "rllib",
    "torchrl": "torchrl",
    "tensordict": "torchrl",
}


def require(module: str, purpose: str = "") -> ModuleType:
    """Import ``module``, or raise ImportError naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        extra = EXTRAS.get(top)
        install = f'pip install "gs-marl[{extra}]"' if extra else f"pip install {top}"
        what = f" ({purpose})" if purpose else ""
        raise ImportError(f"{module} is not installed{what}: {install}") from exc
