"""Named, versioned variants of the engagement, each registered under its own env id.

A :class:`Variant` is a preset plus field overrides with a name, a version, a one-line
purpose and a description; :meth:`Variant.config` is its frozen, validated
:class:`~gs_marl.config.EngagementConfig`. Importing :mod:`gs_marl` registers every variant
of the family with Gymnasium (``gym.make(id)``, ``gym.make_vec(id, ...,
vectorization_mode="vector_entry_point")``) and PettingZoo (``pettingzoo.make("parallel",
id)``, ``pettingzoo.make("aec", id)``, where the installed PettingZoo has a registry).

The id scheme: ``gs_marl/GreedyShooter[-Preset][-Token...]-v<version>``. ``Preset`` is the
base preset capitalised and is left out for ``reference``; each field whose value differs
from the base preset adds one token, field name then value, in the order of
:data:`ID_TOKENS`: ``RedSpeed0.12``, ``Horizon40``, ``RedTurn22.5deg`` (angles in degrees,
six significant digits), ``TiesDraw`` (words capitalised). So the reference is
``gs_marl/GreedyShooter-v0`` and the fields that differ are readable from every id
(:func:`parse_id` reads them back).

Versioning: a change to a variant's dynamics or scoring registers it again with the version
bumped and ``supersedes=`` naming the old id. The old id then either keeps working with its
old configuration (``keep_superseded=True``) or, by default, is retired: making it raises
:class:`RetiredVariantError`, which names the new id.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass, field
from typing import Any, Protocol

from gs_marl.config import PRESETS, EngagementConfig, make_config

NAMESPACE = "gs_marl"
ENV_NAME = "GreedyShooter"

#: field -> (id token, how its value is written): the order of the tokens in an id.
ID_TOKENS: dict[str, tuple[str, str]] = {
    "blue_speeds": ("BlueSpeeds", "pair"),
    "blue_turn_step": ("BlueTurn", "angle"),
    "red_actions": ("RedActions", "word"),
    "red_speed": ("RedSpeed", "number"),
    "red_turn_limit": ("RedTurn", "angle"),
    "red_turn_count": ("RedTurns", "number"),
    "targeting_range": ("Range", "number"),
    "targeting_half_angle": ("HalfAngle", "angle"),
    "max_steps": ("Horizon", "number"),
    "ties": ("Ties", "word"),
    "reward_scheme": ("Reward", "word"),
    "obs_noise_position": ("NoisePosition", "number"),
    "obs_noise_heading": ("NoiseHeading", "angle"),
    "start_std": ("StartStd", "number"),
    "max_start_separation": ("MaxSeparation", "number"),
}

_NAME = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")


class RetiredVariantError(ValueError):
    """A retired variant id was asked for; the message names the id that replaces it."""


# --------------------------------------------------------------------------- ids
def differing_fields(config: EngagementConfig, base: str | EngagementConfig = "reference") -> dict[str, Any]:
    """The fields of ``config`` whose values differ from ``base`` (the name aside)."""
    base_cfg = make_config(base) if isinstance(base, str) else base
    out = {}
    for f in dataclasses.fields(config):
        if f.name == "name":
            continue
        value = getattr(config, f.name)
        if value != getattr(base_cfg, f.name):
            out[f.name] = value
    return out


def _format_value(field_name: str, kind: str, value: Any) -> str:
    if kind == "angle":
        return f"{math.degrees(value):.6g}deg"
    if kind == "pair":
        return "_".join(f"{v:.6g}" for v in value)
    if kind == "word":
        return "".join(part.capitalize() for part in str(value).split("_"))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value:.6g}"
    raise ValueError(f"{field_name}: cannot write {value!r} into an id")


def env_name(preset: str, config: EngagementConfig, version: int) -> str:
    """The id without its namespace: ``GreedyShooter[-Preset][-Token...]-v<version>``."""
    parts = [ENV_NAME]
    if preset != "reference":
        parts.append(preset.capitalize())
    diff = differing_fields(config, preset)
    missing = sorted(set(diff) - set(ID_TOKENS))
    if missing:
        raise ValueError(f"field {missing[0]!r} has no id token: add it to ID_TOKENS")
    for name, (token, kind) in ID_TOKENS.items():
        if name in diff:
            parts.append(token + _format_value(name, kind, diff[name]))
    return "-".join(parts) + f"-v{version}"


def parse_id(env_id: str) -> tuple[str, dict[str, Any], int]:
    """An id read back: ``(preset, {field: value}, version)``.

    Numbers and angles come back to the six significant digits the id carries; words come
    back in snake case (``ZeroSum`` -> ``"zero_sum"``).
    """
    m = re.fullmatch(rf"(?:[\w.-]+/)?{ENV_NAME}((?:-[\w.]+)*?)-v(\d+)", env_id)
    if not m:
        raise ValueError(f"not a {ENV_NAME} id: {env_id!r}")
    tokens = [t for t in m.group(1).split("-") if t]
    preset = "reference"
    if tokens and tokens[0].lower() in PRESETS and tokens[0].lower() != "reference":
        preset = tokens.pop(0).lower()
    fields: dict[str, Any] = {}
    by_length = sorted(ID_TOKENS.items(), key=lambda item: -len(item[1][0]))
    for token in tokens:
        for name, (prefix, kind) in by_length:
            text = token[len(prefix) :]
            if (
                token.startswith(prefix)
                and text
                and (text[0].isupper() if kind == "word" else text[0] in "0123456789-.")
            ):
                fields[name] = _parse_value(kind, text)
                break
        else:
            raise ValueError(f"{env_id!r}: unknown id token {token!r}")
    return preset, fields, int(m.group(2))


def _parse_value(kind: str, text: str) -> Any:
    if kind == "angle":
        return math.radians(float(text.removesuffix("deg")))
    if kind == "pair":
        return tuple(float(v) for v in text.split("_"))
    if kind == "word":
        return re.sub(r"(?<!^)(?=[A-Z])", "_", text).lower()
    value = float(text)
    return int(value) if value == int(value) and "." not in text else value


# --------------------------------------------------------------------------- variants
@dataclass(frozen=True)
class Variant:
    """One member of the family: a preset with field overrides, named and versioned.

    ``purpose`` is one line (the ``gs-marl variants`` table shows it); ``description`` says
    what the variant changes and why a researcher would use it.
    """

    name: str
    version: int
    purpose: str
    preset: str = "reference"
    overrides: dict[str, Any] = field(default_factory=dict, hash=False)
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ValueError(f"variant name must be lower-case words joined by '-', got {self.name!r}")
        if isinstance(self.version, bool) or not isinstance(self.version, int) or self.version < 0:
            raise ValueError(
                f"variant {self.name}: version must be a non-negative integer, got {self.version!r}"
            )
        if not isinstance(self.purpose, str) or not self.purpose.strip() or "\n" in self.purpose:
            raise ValueError(f"variant {self.name}: purpose must be one non-empty line")
        if self.preset not in PRESETS:
            raise ValueError(
                f"variant {self.name}: preset must be one of {sorted(PRESETS)}, got {self.preset!r}"
            )
        if "name" in self.overrides:
            raise ValueError(
                f"variant {self.name}: the config's name is the variant's name; do not override it"
            )
        object.__setattr__(self, "overrides", dict(self.overrides))

    def config(self) -> EngagementConfig:
        """The frozen, validated configuration, named after the variant."""
        return dataclasses.replace(make_config(self.preset, **self.overrides), name=self.name)

    @property
    def env_name(self) -> str:
        return env_name(self.preset, self.config(), self.version)

    @property
    def id(self) -> str:
        """The id in the default namespace (``gs_marl/...``)."""
        return f"{NAMESPACE}/{self.env_name}"

    def differs(self) -> dict[str, Any]:
        """The fields whose values differ from ``reference``."""
        return differing_fields(self.config(), "reference")


def retired_env(*, retired_id: str, replacement: str, **_: Any):
    """The entry point of a retired id: always raises :class:`RetiredVariantError`."""
    raise RetiredVariantError(
        f"{retired_id} is retired: use {replacement}, which replaces it (its change is in CHANGELOG.md)"
    )


class VariantRegistry:
    """Variants by id and by name; registers each with Gymnasium and PettingZoo.

    ``namespace`` is the ids' namespace; ``register_envs=False`` keeps the env registries
    untouched (a registry for tests).
    """

    def __init__(self, namespace: str = NAMESPACE, register_envs: bool = True) -> None:
        self.namespace = namespace
        self.register_envs = register_envs
        self._by_id: dict[str, Variant] = {}
        self._current: dict[str, str] = {}  # name -> id of its newest version
        self._retired: dict[str, str] = {}  # retired id -> the id that replaces it
        self._superseded: dict[str, str] = {}  # kept-working old id -> the id that replaces it

    def id_of(self, variant: Variant) -> str:
        return f"{self.namespace}/{variant.env_name}"

    def register(
        self, variant: Variant, *, supersedes: str | None = None, keep_superseded: bool = False
    ) -> str:
        """Register ``variant``; returns its id.

        A variant whose id or name is already registered is a ValueError, unless
        ``supersedes`` names (by id or name) the registered variant it replaces, with a
        higher version. The old id is then retired (making it raises
        :class:`RetiredVariantError` naming the new id), or, with ``keep_superseded=True``,
        keeps making its old configuration.
        """
        variant.config()  # validates the overrides
        env_id = self.id_of(variant)
        if env_id in self._by_id or env_id in self._retired:
            raise ValueError(f"variant id {env_id} is already registered")
        old_id = None
        if supersedes is not None:
            old_id = self._current.get(supersedes, supersedes)
            if old_id not in self._by_id or old_id in self._superseded:
                raise ValueError(
                    f"supersedes={supersedes!r}: not a current variant "
                    f"(current: {', '.join(self._current.values())})"
                )
            old = self._by_id[old_id]
            if variant.version <= old.version:
                raise ValueError(
                    f"variant {variant.name} v{variant.version} supersedes {old_id}: "
                    f"its version must be above {old.version}"
                )
            if variant.name != old.name and variant.name in self._current:
                raise ValueError(
                    f"a variant named {variant.name!r} is already registered ({self._current[variant.name]})"
                )
        elif variant.name in self._current:
            raise ValueError(
                f"a variant named {variant.name!r} is already registered "
                f"({self._current[variant.name]}); to change it, bump its version "
                "and pass supersedes= with the old id"
            )
        if old_id is not None:
            old = self._by_id[old_id]
            del self._current[old.name]
            if keep_superseded:
                self._superseded[old_id] = env_id
            else:
                del self._by_id[old_id]
                self._retired[old_id] = env_id
                if self.register_envs:
                    _register_retired(old_id, env_id)
        self._by_id[env_id] = variant
        self._current[variant.name] = env_id
        if self.register_envs:
            _register_envs(env_id, variant.config())
        return env_id

    def get(self, key: str) -> Variant:
        """The variant with this id or name; a ValueError lists the known ones."""
        if key in self._retired:
            retired_env(retired_id=key, replacement=self._retired[key])
        if key in self._by_id:
            return self._by_id[key]
        if key in self._current:
            return self._by_id[self._current[key]]
        known = ", ".join(f"{name} ({env_id})" for name, env_id in self._current.items())
        near = difflib.get_close_matches(key, [*self._current, *self._by_id], n=1, cutoff=0.6)
        hint = f"did you mean {near[0]}? " if near else ""
        raise ValueError(f"unknown variant {key!r} ({hint}known: {known})")

    def list(self, include_superseded: bool = False) -> list[Variant]:
        """The current variants in registration order (and kept old versions if asked)."""
        return [v for i, v in self._by_id.items() if include_superseded or i not in self._superseded]

    def ids(self) -> list[str]:
        return [self._current[v.name] for v in self.list()]

    def retired(self) -> dict[str, str]:
        """Retired id -> the id that replaces it."""
        return dict(self._retired)

    def superseded(self) -> dict[str, str]:
        """Old id kept working -> the id that replaces it."""
        return dict(self._superseded)


def red_env_id(env_id: str) -> str:
    """The red env's id beside a blue env id: ``gs_marl/GreedyShooter-Paper-v0`` ->
    ``gs_marl/GreedyShooterRed-Paper-v0``."""
    namespace, sep, name = env_id.rpartition("/")
    if not name.startswith("GreedyShooter-"):
        raise ValueError(f"not a GreedyShooter id: {env_id!r}")
    return f"{namespace}{sep}GreedyShooterRed-{name[len('GreedyShooter-') :]}"


class EnvRegistrar(Protocol):
    """What registers a variant's ids with Gymnasium and PettingZoo: :mod:`gs_marl.registration`
    (this module is data only and imports no env)."""

    def register(self, env_id: str, config: EngagementConfig) -> None: ...

    def retire(self, env_id: str, replacement: str) -> None: ...


_registrars: list[EnvRegistrar] = []


def add_registrar(registrar: EnvRegistrar) -> None:
    """Register every variant of the family (and every retired id) with ``registrar`` now,
    and every variant registered from here on (by a registry with ``register_envs=True``)."""
    if registrar in _registrars:
        return
    _registrars.append(registrar)
    for env_id, variant in REGISTRY._by_id.items():
        registrar.register(env_id, variant.config())
    for old_id, env_id in REGISTRY._retired.items():
        registrar.retire(old_id, env_id)


def _register_envs(env_id: str, config: EngagementConfig) -> None:
    for registrar in _registrars:
        registrar.register(env_id, config)


def _register_retired(env_id: str, replacement: str) -> None:
    for registrar in _registrars:
        registrar.retire(env_id, replacement)


# --------------------------------------------------------------------------- the family
REGISTRY = VariantRegistry()


def register_variant(
    variant: Variant, *, supersedes: str | None = None, keep_superseded: bool = False
) -> str:
    """Register a variant in the family (see :meth:`VariantRegistry.register`)."""
    return REGISTRY.register(variant, supersedes=supersedes, keep_superseded=keep_superseded)


def get_variant(id_or_name: str) -> Variant:
    """A variant of the family by id or name; unknown names list the known ones."""
    return REGISTRY.get(id_or_name)


def list_variants() -> list[Variant]:
    """The family's current variants, ``reference`` first."""
    return REGISTRY.list()


FAMILY: tuple[Variant, ...] = (
    Variant(
        "reference",
        0,
        "the companion code's rules, where the published 80/80 came from",
        description=(
            'The reference preset unchanged (docs/rules.md, "Presets"): the headline '
            "board track and the baselines are scored on it."
        ),
    ),
    Variant(
        "paper",
        0,
        "the paper's Table 1: coarser blue turns, a more agile red, a wider sector",
        preset="paper",
        description=(
            "The paper preset: blue_turn_step pi/12, red_turn_limit pi/6 and "
            "targeting_half_angle pi/12. Use it to compare with the paper's figures."
        ),
    ),
    Variant(
        "fast-red",
        0,
        "red at 0.12 m/step, faster than blue's top speed of 0.1",
        overrides={"red_speed": 0.12},
        description=(
            "Red outruns blue: blue can no longer gain a tail position by speed and "
            "must win on turns (red's turn limit is unchanged). A test of whether a "
            "policy exploits speed or geometry."
        ),
    ),
    Variant(
        "agile-red",
        0,
        "red turns up to pi/8 a step instead of pi/12",
        overrides={"red_turn_limit": math.pi / 8},
        description=(
            "Red out-turns blue's sharpest turn (2 * pi/24): a blue policy that wins by "
            "out-turning the greedy shooter has to find another way in."
        ),
    ),
    Variant(
        "wide-sector",
        0,
        "targeting half-angle pi/12 (twice the reference's pi/24)",
        overrides={"targeting_half_angle": math.pi / 12},
        description=(
            "A wider firing sector for both sides: firing states are easier to reach, "
            "games are shorter and aim matters less than position."
        ),
    ),
    Variant(
        "long-range",
        0,
        "targeting range 0.35 m instead of 0.25 m",
        overrides={"targeting_range": 0.35},
        description=(
            "Both sides fire from further away (still below the canonical suite's "
            "smallest separation of 0.5 m, so no canonical start becomes a firing "
            "start): rewards early pointing over closing in."
        ),
    ),
    Variant(
        "short-horizon",
        0,
        "40 steps to win instead of 100",
        overrides={"max_steps": 40},
        description=(
            "Games that are not won within 40 steps are draws: a test of how fast a "
            "policy converts, where the reference's 100 steps forgive slow play."
        ),
    ),
    Variant(
        "symmetric",
        0,
        "both sides fly blue's ten actions and a mutual shot is a tie: self-play",
        overrides={"red_actions": "blue", "red_speed": 0.1, "red_turn_limit": math.pi / 12, "ties": "draw"},
        description=(
            "Equals on both sides: red flies blue's action set (its speed max(blue_speeds) "
            "= 0.1 and its turn limit 2 * blue_turn_step = pi/12 are those of the set) and "
            "a step where both can fire ends the game as a tie (Outcome.TIE, 0 to both) "
            "instead of red's win. The engagement for self-play, where one network can "
            "play either side."
        ),
    ),
    Variant(
        "red-discrete",
        0,
        "red chooses one of 9 evenly spaced turns: a value-based learner can play red",
        overrides={"red_actions": "discrete", "red_turn_count": 9},
        description=(
            "Red's continuous turn in [-R, R] becomes an index into 9 evenly spaced turns "
            "(linspace(-R, R, 9)), so DQN-style learners, which need a discrete action "
            "set, can be trained as red."
        ),
    ),
    Variant(
        "noisy",
        0,
        "Gaussian noise on both sides' observations (0.02 m, 1 degree)",
        overrides={"obs_noise_position": 0.02, "obs_noise_heading": math.radians(1.0)},
        description=(
            "Each side observes the other's relative pose with Gaussian noise of standard "
            "deviation 0.02 m on each coordinate and 1 degree on the heading: a test of "
            "robustness for policies trained on exact observations."
        ),
    ),
)

for _variant in FAMILY:
    register_variant(_variant)


# --------------------------------------------------------------------------- the command
def describe(variant: Variant, registry: VariantRegistry = REGISTRY) -> dict[str, Any]:
    """One variant as plain data (the ``gs-marl variants --json`` object)."""
    config = variant.config()
    return {
        "id": registry.id_of(variant),
        "name": variant.name,
        "version": variant.version,
        "purpose": variant.purpose,
        "preset": variant.preset,
        "overrides": _plain(variant.overrides),
        "differs_from_reference": _plain(variant.differs()),
        "config": _plain(config.to_dict()),
        "config_hash": config.config_hash(),
    }


def format_value(value: Any) -> str:
    """A field's value for people: multiples of pi as ``pi/8``, others as ``repr``."""
    if isinstance(value, float) and value != 0:
        ratio = math.pi / value
        if abs(ratio - round(ratio)) < 1e-9 and round(ratio) != 1:
            return f"pi/{round(ratio)}"
    if isinstance(value, tuple):
        return "(" + ", ".join(format_value(v) for v in value) + ")"
    return repr(value)


def table(variants: list[Variant] | None = None, registry: VariantRegistry = REGISTRY) -> str:
    """The family as a plain-text table: name, id, the fields that differ from reference, purpose."""
    variants = list_variants() if variants is None else variants
    rows = [("name", "id", "differs from reference", "purpose")]
    for v in variants:
        diff = ", ".join(f"{k}={format_value(x)}" for k, x in v.differs().items()) or "-"
        rows.append((v.name, registry.id_of(v), diff, v.purpose))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join("  ".join(f"{c:<{w}}" for c, w in zip(r, widths)) + f"  {r[3]}" for r in rows)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value
