"""gs-marl: the 2-D greedy-shooter UAV engagement as PettingZoo and Gymnasium environments.

The rules (Anderson & Senapathy, arXiv:1911.01419) are specified in docs/rules.md and
implemented once, in :mod:`gs_marl.kernel`, a batched numba step that every env, evaluation
and trainer goes through. Importing the package registers the environments with Gymnasium and
PettingZoo under ``GYMNASIUM_ID`` / ``PETTINGZOO_ID`` (``"gs_marl/GreedyShooter-v0"``).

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

from gs_marl.config import PRESETS, EngagementConfig, make_config
from gs_marl.kernel import Outcome

__version__ = "0.1.0"

__all__ = ["PRESETS", "EngagementConfig", "Outcome", "make_config", "__version__"]

# The environments, registered with Gymnasium and PettingZoo on import.
from gs_marl.envs.parallel import env, parallel_env, raw_env  # noqa: E402

GYMNASIUM_ID = "gs_marl/GreedyShooter-v0"
PETTINGZOO_ID = "gs_marl/GreedyShooter-v0"


def _register() -> None:
    import gymnasium
    import pettingzoo

    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(
            id=GYMNASIUM_ID,
            entry_point="gs_marl.envs.gymnasium_env:GreedyShooterEnv",
            vector_entry_point="gs_marl.envs.vector:GreedyShooterVectorEnv",
        )
    if PETTINGZOO_ID not in pettingzoo.parallel_registry:
        pettingzoo.register("parallel", PETTINGZOO_ID, entry_point="gs_marl.envs.parallel:parallel_env")
    if PETTINGZOO_ID not in pettingzoo.aec_registry:
        pettingzoo.register("aec", PETTINGZOO_ID, entry_point="gs_marl.envs.parallel:env")


_register()
__all__ += ["GYMNASIUM_ID", "PETTINGZOO_ID", "env", "parallel_env", "raw_env"]

# The named variants (gs_marl.variants), each registered under its own versioned id.
from gs_marl.variants import get_variant, list_variants, register_variant  # noqa: E402

__all__ += ["get_variant", "list_variants", "register_variant"]

# Loading a policy from a submission spec (a directory, a file or package.module:attr).
from gs_marl.scoring.loading import import_file, load_policy  # noqa: E402

__all__ += ["import_file", "load_policy"]
