"""gs-marl: the 2-D greedy-shooter UAV engagement as PettingZoo and Gymnasium environments.

Rules: ``shared/spec/engagement.md`` (Anderson & Senapathy, arXiv:1911.01419), implemented
once, in :mod:`gs_marl.kernel`.
"""

from gs_marl.config import PRESETS, EngagementConfig, make_config
from gs_marl.kernel import Outcome

__version__ = "0.1.0"

__all__ = ["PRESETS", "EngagementConfig", "Outcome", "make_config", "__version__"]
