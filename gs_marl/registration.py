"""Every Gymnasium and PettingZoo registration of the package, in one place.

``gs_marl/GreedyShooter-v0`` (:data:`GYMNASIUM_ID`, :data:`PETTINGZOO_ID`) and, through
:func:`gs_marl.variants.add_registrar`, every variant of the family: its blue env (scalar and
vector entry points), its red env (``GreedyShooterRed-...``) and its PettingZoo parallel and
AEC envs. A retired id's entry point raises :class:`~gs_marl.variants.RetiredVariantError`.
Entry points are strings, so registering imports no env module.

Importing :mod:`gs_marl` imports this module, which puts the ids in each library's registry
by the time that library can be used: a library imported already gets them at once; one
imported later gets them as soon as its own import finishes (:class:`RegisterAfterImport`, a
finder on ``sys.meta_path`` that wraps the library's loader). So ``import gs_marl`` imports
neither Gymnasium nor PettingZoo: a sandboxed submission that plays through the kernel never
loads them. ``gym.make(GYMNASIUM_ID)`` works whichever of ``import gymnasium`` and ``import
gs_marl`` comes first.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
import threading
from types import ModuleType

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
    import pettingzoo

    if not hasattr(pettingzoo, "register") or not hasattr(pettingzoo, "parallel_registry"):
        return None
    return {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}


class GymnasiumRegistrar:
    """A variant's Gymnasium ids: blue (scalar and vector entry points) and red."""

    @staticmethod
    def register(env_id: str, config: EngagementConfig) -> None:
        import gymnasium

        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=BLUE_ENTRY,
                vector_entry_point=BLUE_VECTOR_ENTRY,
                kwargs={"preset": config},
            )
        red_id = variants.red_env_id(env_id)  # the same variant flown from red's side
        if red_id not in gymnasium.registry:
            gymnasium.register(
                id=red_id,
                entry_point=RED_ENTRY,
                vector_entry_point=RED_VECTOR_ENTRY,
                kwargs={"preset": config},
            )

    @staticmethod
    def retire(env_id: str, replacement: str) -> None:
        """A retired id (and its red id): making it raises, naming ``replacement``."""
        import gymnasium

        for old, new in (
            (env_id, replacement),
            (variants.red_env_id(env_id), variants.red_env_id(replacement)),
        ):
            gymnasium.registry.pop(old, None)
            gymnasium.register(
                id=old, entry_point=RETIRED_ENTRY, kwargs={"retired_id": old, "replacement": new}
            )


class PettingZooRegistrar:
    """A variant's PettingZoo ids, parallel and AEC (where PettingZoo has registries)."""

    @staticmethod
    def register(env_id: str, config: EngagementConfig) -> None:
        registries = pettingzoo_registries()
        if registries is None:
            return
        import pettingzoo

        for kind, entry in PETTINGZOO_ENTRIES.items():
            if env_id not in registries[kind]:
                pettingzoo.register(kind, env_id, entry_point=entry, kwargs={"preset": config})

    @staticmethod
    def retire(env_id: str, replacement: str) -> None:
        registries = pettingzoo_registries()
        if registries is None:
            return
        import pettingzoo

        kwargs = {"retired_id": env_id, "replacement": replacement}
        for kind in ("parallel", "aec"):
            registries[kind].pop(env_id, None)
            pettingzoo.register(kind, env_id, entry_point=RETIRED_ENTRY, kwargs=kwargs)


def register(env_id: str, config: EngagementConfig) -> None:
    """A variant's ids in every library imported so far (the others get them on import)."""
    for name, registrar in _REGISTRARS.items():
        if name in _registered:
            registrar.register(env_id, config)


def register_gymnasium() -> None:
    """The base id and every variant's, in Gymnasium's registry (idempotent)."""
    import gymnasium

    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(id=GYMNASIUM_ID, entry_point=BLUE_ENTRY, vector_entry_point=BLUE_VECTOR_ENTRY)
    variants.add_registrar(GymnasiumRegistrar)


def register_pettingzoo() -> None:
    """The base id and every variant's, in PettingZoo's registries (idempotent)."""
    import pettingzoo

    registries = pettingzoo_registries()
    for kind, entry in PETTINGZOO_ENTRIES.items():
        if registries is not None and PETTINGZOO_ID not in registries[kind]:
            pettingzoo.register(kind, PETTINGZOO_ID, entry_point=entry)
    variants.add_registrar(PettingZooRegistrar)


_REGISTRARS = {"gymnasium": GymnasiumRegistrar, "pettingzoo": PettingZooRegistrar}
_ON_IMPORT = {"gymnasium": register_gymnasium, "pettingzoo": register_pettingzoo}
_registered: set[str] = set()
_lock = threading.RLock()


def _registered_with(name: str) -> None:
    with _lock:
        if name not in _registered:
            _registered.add(name)
            _ON_IMPORT[name]()


class _ThenRegister(importlib.abc.Loader):
    """The library's own loader; once the module has run, the library gets the ids."""

    def __init__(self, loader, name: str) -> None:
        self._loader = loader
        self._name = name

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        _registered_with(self._name)

    def __getattr__(self, attr: str):  # is_package, get_resource_reader, get_source, ...
        return getattr(self._loader, attr)


class RegisterAfterImport(importlib.abc.MetaPathFinder):
    """Finds Gymnasium and PettingZoo as the next finders would, with a loader that registers
    the ids when the library's import finishes."""

    def __init__(self) -> None:
        self._finding: set[str] = set()

    def find_spec(self, name: str, path=None, target=None):
        if name not in _ON_IMPORT or name in self._finding or name in _registered:
            return None
        self._finding.add(name)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            self._finding.discard(name)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _ThenRegister(spec.loader, name)
        return spec


def register_all() -> None:
    """Every id in each library imported now, and a hook for the libraries imported later."""
    if not any(isinstance(f, RegisterAfterImport) for f in sys.meta_path):
        sys.meta_path.insert(0, RegisterAfterImport())
    for name in _ON_IMPORT:
        if name in sys.modules:
            _registered_with(name)


register_all()
