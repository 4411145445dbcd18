"""gs-marl: the 2-D greedy-shooter UAV engagement as PettingZoo and Gymnasium environments.

Rules: ``shared/spec/engagement.md`` (Anderson & Senapathy, arXiv:1911.01419), implemented
once, in :mod:`gs_marl.kernel`.
"""

from gs_marl.config import PRESETS, EngagementConfig, make_config
from gs_marl.kernel import Outcome

__version__ = "0.1.0"

__all__ = ["PRESETS", "EngagementConfig", "Outcome", "make_config", "__version__"]

# --- environments and their registry ids (envs session) ---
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

# --- submissions (leaderboard session) ---
from gs_marl.scoring.loading import load_policy  # noqa: E402

__all__ += ["load_policy"]
