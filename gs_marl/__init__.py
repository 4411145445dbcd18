"""gs-marl: the 2-D greedy-shooter UAV engagement as PettingZoo and Gymnasium environments.

The rules (Anderson & Senapathy, arXiv:1911.01419) are specified in docs/rules.md and
implemented once, in :mod:`gs_marl.kernel`, a batched numba step that every env, evaluation
and trainer goes through. Importing the package registers the environments with Gymnasium and
PettingZoo under ``GYMNASIUM_ID`` / ``PETTINGZOO_ID`` (``"gs_marl/GreedyShooter-v0"``): at
once where the library is imported already, else as soon as it is (:mod:`gs_marl.registration`),
so that ``import gs_marl`` itself loads neither library, nor numpy, numba or pandas.

Modules:

- :mod:`gs_marl.config`: ``EngagementConfig`` (every parameter), ``PRESETS``, ``make_config``
- :mod:`gs_marl.kernel`: the rules, batched (``step``, ``step_actions_inplace``, ``observe``,
  ``can_fire``, ``pursuit_turn``, ..., and the ``Outcome`` codes)
- :mod:`gs_marl.suites`: starts: the canonical 80 cases, fair random draws, the training
  distribution, CSV in and out
- :mod:`gs_marl.envs`: the PettingZoo ParallelEnv / AEC env, the Gymnasium env, the vector env
- :mod:`gs_marl.policies`: the batched policy protocol and scripted policies (the greedy
  shooter, classical pursuit laws, random)
- :mod:`gs_marl.rollout`: batched play of N starts by two policies
- :mod:`gs_marl.render`: frames and PNGs of engagements
- :mod:`gs_marl.scoring`: submissions, the leaderboard's tracks, evaluation and the board
- :mod:`gs_marl.testing`: compliance checks for policies and envs (and a pytest plugin)
- :mod:`gs_marl.training`: ``gs-marl train NAME``; :mod:`gs_marl.cli`: the ``gs-marl`` command

Public names here: ``PRESETS``, ``EngagementConfig``, ``make_config``, ``Outcome``,
``parallel_env``, ``env``, ``raw_env``, ``GYMNASIUM_ID``, ``PETTINGZOO_ID``, ``load_policy``
and ``__version__``.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

from gs_marl.config import PRESETS, EngagementConfig, make_config
from gs_marl.registration import GYMNASIUM_ID, PETTINGZOO_ID
from gs_marl.variants import get_variant, list_variants, register_variant
from gs_marl.version import __version__

#: Public names that load their module on first use, so that ``import gs_marl`` (which
#: registers the environments) imports neither numba nor pandas.
_ON_FIRST_USE = {
    "Outcome": "gs_marl.kernel",
    "env": "gs_marl.envs.parallel",
    "parallel_env": "gs_marl.envs.parallel",
    "raw_env": "gs_marl.envs.parallel",
    "import_file": "gs_marl.submissions.loading",
    "load_policy": "gs_marl.submissions.loading",
}

__all__ = [
    "GYMNASIUM_ID",
    "PETTINGZOO_ID",
    "PRESETS",
    "EngagementConfig",
    "__version__",
    "get_variant",
    "list_variants",
    "make_config",
    "register_variant",
    *_ON_FIRST_USE,
]


def __getattr__(name: str):
    if name in _ON_FIRST_USE:
        value = getattr(importlib.import_module(_ON_FIRST_USE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gs_marl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_ON_FIRST_USE})


#: Modules that moved in 0.1.0's restructuring (CHANGELOG.md): the old path still imports the
#: new module, with a DeprecationWarning, for one release.
MOVED_MODULES = {
    "gs_marl.submission": "gs_marl.submissions.writing",
    "gs_marl.scoring.loading": "gs_marl.submissions.loading",
    "gs_marl.scoring.sandbox": "gs_marl.sandbox",
    "gs_marl.scoring.isolation": "gs_marl.sandbox.isolation",
    "gs_marl.scoring.board": "gs_marl.board",
    "gs_marl.scoring.commands": "gs_marl.cli",
    "gs_marl.exploit.board": "gs_marl.board.exploitability",
    "gs_marl.sweep.command": "gs_marl.cli.sweep",
    "gs_marl.selfplay": "gs_marl.cli.selfplay",
}


class _MovedModule(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        new = MOVED_MODULES[spec.name]
        warnings.warn(f"{spec.name} moved to {new}", DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module) -> None:
        pass


if not any(isinstance(f, _MovedModule) for f in sys.meta_path):
    sys.meta_path.append(_MovedModule())
