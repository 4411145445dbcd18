"""The leaderboard's tracks: a suite of starts, a configuration and the red opponent.

| track | preset | suite | red |
|---|---|---|---|
| ``canonical`` (the headline) | reference | the 80 canonical cases | greedy shooter |
| ``paper`` | paper | the 80 canonical cases | greedy shooter |
| ``fair-1000`` | reference | ``suites.fair(1000, FAIR_SEED)`` | greedy shooter |
| ``lead-pursuit`` | reference | the 80 canonical cases | lead-pursuit red |

``lead-pursuit`` changes only the opponent: a policy that learned the game rather than the
greedy shooter's habits should keep most of its canonical wins. A track's red is a scripted
opponent of :data:`OPPONENTS` or any red submission spec (a directory whose manifest says
``side = "red"``, ``FILE.py[:attr]``, ``package.module:attr``): the sandbox loads it in the
child beside blue, with blue's checks, and its content hash stamps the rows.

A red submission is scored on the board against the field of blue submissions:
:func:`red_field_track` is the canonical suite with a blue submission (its spec) flying
blue and the submission flying red (``red = ""``); the board records those rows under
:data:`RED_FIELD`. A custom suite (CSV, see
:func:`gs_marl.suites.load_csv`) becomes a track with :func:`csv_track`, and any track is
played under another configuration (a variant of :mod:`gs_marl.variants`, a preset, field
overrides) with :func:`with_config`: ``canonical@fast-red`` is the canonical track under the
``fast-red`` variant.

The ``held-out`` family (:func:`held_out_tracks`) has one track per registered variant,
``held-out@NAME``: ``suites.fair(HELD_OUT_SIZE, HELD_OUT_SEED)`` drawn under the variant's own
rules and played under them (observation noise seeded with ``HELD_OUT_SEED``). Every
submission plays all of them; the board reads its win rate on the variant it was trained for
(its manifest's ``variant``) against its mean over the others, the generalisation gap.
:func:`board_tracks` is every track ``gs-marl submit`` scores by default.

A track is plain data (names and a path) so that it can be sent to the sandbox process and
rebuilt there; :meth:`Track.build` makes the suite, the configuration and red.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from gs_marl import suites
from gs_marl.config import EngagementConfig, make_config
from gs_marl.policies.pursuit import SCRIPTED_REDS, scripted_red
from gs_marl.submissions.loading import load_policy, spec_problem
from gs_marl.variants import REGISTRY, Variant, get_variant, list_variants

FAIR_SEED = 2019
FAIR_SIZE = 1000
#: The held-out family: a track per registered variant, ``held-out@NAME``.
HELD_OUT = "held-out"
HELD_OUT_SIZE = 200
#: The held-out suites' draw and their observation noise (the noisy variant's) share it.
HELD_OUT_SEED = 2020
#: Red opponents by name: "greedy" is the spec's greedy shooter (``rollout.play``'s default).
OPPONENTS = SCRIPTED_REDS
#: The board's track name for a red submission's games against the blue submissions.
RED_FIELD = "red-field"


@dataclass(frozen=True)
class Track:
    name: str
    preset: str
    suite: str  #: "canonical", "fair:N:SEED" or "csv:PATH"
    red: str = "greedy"
    description: str = ""
    #: (field, value) pairs over ``preset`` (a variant's overrides and any others)
    overrides: tuple = ()
    #: the configuration's name when it is not the preset's (a variant's, ``fast-red+max_steps``)
    config_name: str = ""
    #: the seed of the observation noise (``rollout.play``'s ``rng``); None is
    #: ``rollout.DEFAULT_NOISE_SEED``. Only a noisy configuration draws from it.
    noise_seed: int | None = None
    #: the blue opponent's spec when the submission flies red (``red`` is then ""); ""
    #: when the submission flies blue
    blue: str = ""

    def config(self) -> EngagementConfig:
        config = make_config(self.preset, **dict(self.overrides))
        return dataclasses.replace(config, name=self.config_name) if self.config_name else config

    def load_suite(self) -> pd.DataFrame:
        kind, _, rest = self.suite.partition(":")
        if kind == "canonical":
            return suites.canonical()
        if kind == "fair":
            n, seed = (int(v) for v in rest.split(":"))
            return suites.fair(n, seed, config=self.config())
        if kind == "csv":
            return suites.load_csv(rest, config=self.config())
        raise ValueError(f"track {self.name!r}: unknown suite {self.suite!r}")

    def red_policy(self) -> Any:
        """Red for this track; None is the greedy shooter (``rollout.play``'s default). A red
        submission spec is loaded in this process: the sandbox loads it in its child instead
        (:func:`gs_marl.sandbox.play_tracks`)."""
        if self.red == "greedy":
            return None
        if self.red in SCRIPTED_REDS:
            return scripted_red(self.red, self.config())
        if not self.red:
            raise ValueError(f"track {self.name!r}: the submission flies red here (no red of its own)")

        return load_policy(self.red, side="red")

    @property
    def red_is_scripted(self) -> bool:
        """True when red is a scripted opponent (its play follows from blue's actions)."""
        return self.red in OPPONENTS

    @property
    def is_canonical_suite(self) -> bool:
        """True when case numbers are the spec's canonical case numbers."""
        return self.suite == "canonical"


TRACKS: dict[str, Track] = {
    t.name: t
    for t in (
        Track(
            "canonical",
            "reference",
            "canonical",
            description=("reference preset, the 80 canonical cases, greedy-shooter red (the headline)"),
        ),
        Track(
            "paper",
            "paper",
            "canonical",
            description=("paper preset (Table 1), the 80 canonical cases, greedy-shooter red"),
        ),
        Track(
            "fair-1000",
            "reference",
            f"fair:{FAIR_SIZE}:{FAIR_SEED}",
            description=(f"reference preset, suites.fair({FAIR_SIZE}, seed={FAIR_SEED}), greedy-shooter red"),
        ),
        Track(
            "lead-pursuit",
            "reference",
            "canonical",
            red="lead-pursuit",
            description=("reference preset, the 80 canonical cases, lead-pursuit red (LeadPursuitRed)"),
        ),
    )
}
HEADLINE = "canonical"


def get_track(name: str) -> Track:
    """A board track by name: one of :data:`TRACKS` or ``held-out@VARIANT`` (a variant's
    name or id)."""
    if name in TRACKS:
        return TRACKS[name]
    family, sep, variant = name.partition("@")
    if family == HELD_OUT and sep:
        return held_out_track(variant)
    raise ValueError(f"unknown track {name!r} (tracks: {', '.join(TRACKS)}, {HELD_OUT}@VARIANT)")


def held_out_track(variant) -> Track:
    """The ``held-out`` track of one variant (a :class:`~gs_marl.variants.Variant`, its name
    or its id): the variant's fair suite under its rules, greedy-shooter red."""

    v = variant if isinstance(variant, Variant) else get_variant(variant)
    return Track(
        f"{HELD_OUT}@{v.name}",
        v.preset,
        f"fair:{HELD_OUT_SIZE}:{HELD_OUT_SEED}",
        overrides=tuple(v.overrides.items()),
        config_name=v.name,
        noise_seed=HELD_OUT_SEED,
        description=(
            f"variant {v.name} ({v.id}), suites.fair({HELD_OUT_SIZE}, "
            f"seed={HELD_OUT_SEED}) under its rules, greedy-shooter red"
        ),
    )


def held_out_tracks() -> dict[str, Track]:
    """``held-out@NAME`` for every registered variant, in registration order."""

    tracks = (held_out_track(v) for v in list_variants())
    return {t.name: t for t in tracks}


def is_held_out(name: str) -> bool:
    """True for a ``held-out@VARIANT`` track's name (not one replayed under another
    configuration or red: ``held-out@fast-red@noisy``)."""
    family, sep, rest = str(name).partition("@")
    return family == HELD_OUT and bool(sep) and "@" not in rest and "/" not in rest


def board_tracks(configured: bool = False) -> dict[str, Track]:
    """The tracks ``gs-marl submit`` scores by default: :data:`TRACKS` and the held-out
    family. ``configured``: the submission is played under ``--variant``/``--preset``/
    ``--set``, which replace a track's configuration and so would make every held-out track
    the same games; then :data:`TRACKS` only."""
    return dict(TRACKS) if configured else {**TRACKS, **held_out_tracks()}


def variant_id(config: EngagementConfig) -> str:
    """The id of the registered variant whose configuration this is (by ``config_hash``,
    the name aside), else ``"custom"``."""
    return variant_ids_by_hash().get(config.config_hash(), CUSTOM)


#: ``variant_id`` of a configuration that is no registered variant's.
CUSTOM = "custom"


def variant_ids_by_hash() -> dict[str, str]:
    """config_hash -> id of every registered variant (kept old versions too; the first
    registered wins a shared hash)."""

    out: dict[str, str] = {}
    for v in REGISTRY.list(include_superseded=True):
        out.setdefault(v.config().config_hash(), REGISTRY.id_of(v))
    return out


def check_red(red: str) -> str:
    """``red`` if it names a red opponent: one of :data:`OPPONENTS` or a submission spec
    (an existing directory or ``.py`` file, or ``package.module:attr``); else a ValueError.
    Nothing is imported here: a spec that does not load fails in the sandbox."""

    if red in OPPONENTS:
        return red
    problem = spec_problem(red)
    if problem:
        raise ValueError(
            f"unknown red opponent {red!r}: not one of {', '.join(OPPONENTS)} and not a "
            f"submission spec ({problem})"
        )
    return red


def red_field_track(blue_name: str, blue_spec: str) -> Track:
    """The canonical suite (reference preset) with the blue submission ``blue_spec`` flying
    blue against the submission flying red: one of a red submission's board matchups."""
    return Track(
        f"{RED_FIELD}/blue={blue_name}",
        "reference",
        "canonical",
        red="",
        blue=blue_spec,
        description=f"reference preset, the 80 canonical cases, blue submission {blue_name} against the red",
    )


def csv_track(path: str | Path, preset: str = "reference", red: str = "greedy") -> Track:
    """A track from a suite CSV: named ``csv:<file stem>``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"suite file not found: {path}")
    make_config(preset)  # validates the preset name early
    check_red(red)
    return Track(
        f"csv:{path.stem}",
        preset,
        f"csv:{path.resolve()}",
        red=red,
        description=f"{preset} preset, suite {path}, {red} red",
    )


def with_config(
    track: Track,
    variant: str | None = None,
    preset: str | None = None,
    overrides: dict[str, Any] | None = None,
    red: str | None = None,
) -> Track:
    """``track`` played under a variant or a preset, with field overrides and another red.

    The result is named ``TRACK@CONFIG`` (``canonical@fast-red``,
    ``canonical@reference+red_speed=0.12``; a different red adds ``/red=NAME``) and its
    configuration is validated here. ``variant`` and ``preset`` both replace the track's
    configuration: give at most one.
    """
    if variant and preset:
        raise ValueError("a variant and a preset both give the configuration: give one")
    if red is not None:
        check_red(red)
    if not (variant or preset or overrides or (red and red != track.red)):
        return track
    extra = dict(sorted((overrides or {}).items()))
    if variant:
        v = get_variant(variant)
        base_preset, base, label = v.preset, dict(v.overrides), v.name
    elif preset:
        make_config(preset)  # validates the preset's name
        base_preset, base, label = preset, {}, preset
    else:
        base_preset, base, label = track.preset, dict(track.overrides), track.config_name or track.preset
    config_name = label + ("+" + ",".join(extra) if extra else "")
    if extra:
        label += "+" + ",".join(f"{k}={x!r}" for k, x in extra.items())
    changes = {
        "preset": base_preset,
        "overrides": tuple({**base, **extra}.items()),
        "config_name": config_name if (variant or extra or track.config_name) else "",
    }
    new_red = red or track.red
    name = f"{track.name}@{label}" if (variant or preset or extra) else track.name
    if new_red != track.red:
        name += f"/red={new_red}"
    derived = dataclasses.replace(track, name=name, red=new_red, **changes)
    config = derived.config()  # validates the overrides
    return dataclasses.replace(
        derived,
        description=(
            f"the suite of track {track.name} under {label} (config {config.config_hash()}), {new_red} red"
        ),
    )
