"""Every Gymnasium and PettingZoo registration of the package, in one place.

Importing :mod:`gs_marl` imports this module, which registers ``gs_marl/GreedyShooter-v0``
(:data:`GYMNASIUM_ID`, :data:`PETTINGZOO_ID`) and, through
:func:`gs_marl.variants.add_registrar`, every variant of the family: its blue env (scalar and
vector entry points), its red env (``GreedyShooterRed-...``) and its PettingZoo parallel and
AEC envs. A retired id's entry point raises :class:`~gs_marl.variants.RetiredVariantError`.
Entry points are strings, so registering imports no env module.
"""

from __future__ import annotations

import gymnasium
import pettingzoo

from gs_marl import variants
from gs_marl.config import EngagementConfig

GYMNASIUM_ID = "gs_marl/GreedyShooter-v0"
PETTINGZOO_ID = "gs_marl/GreedyShooter-v0"

BLUE_ENTRY = "gs_marl.envs.gymnasium_env:GreedyShooterEnv"
BLUE_VECTOR_ENTRY = "gs_marl.envs.vector:GreedyShooterVectorEnv"
RED_ENTRY = "gs_marl.envs.red:GreedyShooterRedEnv"
RED_VECTOR_ENTRY = "gs_marl.envs.red:GreedyShooterRedVectorEnv"
PETTINGZOO_ENTRIES = {"parallel": "gs_marl.envs.parallel:parallel_env", "aec": "gs_marl.envs.parallel:env"}
RETIRED_ENTRY = "gs_marl.variants:retired_env"


def pettingzoo_registries() -> dict[str, dict] | None:
    """PettingZoo's registries, or None before PettingZoo 1.27 (which has none)."""
    if not hasattr(pettingzoo, "register") or not hasattr(pettingzoo, "parallel_registry"):
        return None
    return {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}


def register(env_id: str, config: EngagementConfig) -> None:
    """A variant's ids: blue (scalar and vector), red, and PettingZoo's parallel and AEC."""
    if env_id not in gymnasium.registry:
        gymnasium.register(
            id=env_id, entry_point=BLUE_ENTRY, vector_entry_point=BLUE_VECTOR_ENTRY, kwargs={"preset": config}
        )
    red_id = variants.red_env_id(env_id)  # the same variant flown from red's side
    if red_id not in gymnasium.registry:
        gymnasium.register(
            id=red_id, entry_point=RED_ENTRY, vector_entry_point=RED_VECTOR_ENTRY, kwargs={"preset": config}
        )
    registries = pettingzoo_registries()
    if registries is None:
        return
    for kind, entry in PETTINGZOO_ENTRIES.items():
        if env_id not in registries[kind]:
            pettingzoo.register(kind, env_id, entry_point=entry, kwargs={"preset": config})


def retire(env_id: str, replacement: str) -> None:
    """A retired id (and its red id): making it raises, naming ``replacement``."""
    kwargs = {"retired_id": env_id, "replacement": replacement}
    gymnasium.registry.pop(env_id, None)
    gymnasium.register(id=env_id, entry_point=RETIRED_ENTRY, kwargs=kwargs)
    red_kwargs = {"retired_id": variants.red_env_id(env_id), "replacement": variants.red_env_id(replacement)}
    gymnasium.registry.pop(red_kwargs["retired_id"], None)
    gymnasium.register(id=red_kwargs["retired_id"], entry_point=RETIRED_ENTRY, kwargs=red_kwargs)
    registries = pettingzoo_registries()
    if registries is None:
        return
    for kind in ("parallel", "aec"):
        registries[kind].pop(env_id, None)
        pettingzoo.register(kind, env_id, entry_point=RETIRED_ENTRY, kwargs=kwargs)


class _Registrar:
    register = staticmethod(register)
    retire = staticmethod(retire)


def register_all() -> None:
    """The base ids, then every variant of the family (idempotent)."""
    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(id=GYMNASIUM_ID, entry_point=BLUE_ENTRY, vector_entry_point=BLUE_VECTOR_ENTRY)
    if PETTINGZOO_ID not in pettingzoo.parallel_registry:
        pettingzoo.register("parallel", PETTINGZOO_ID, entry_point=PETTINGZOO_ENTRIES["parallel"])
    if PETTINGZOO_ID not in pettingzoo.aec_registry:
        pettingzoo.register("aec", PETTINGZOO_ID, entry_point=PETTINGZOO_ENTRIES["aec"])
    variants.add_registrar(_Registrar)


register_all()
