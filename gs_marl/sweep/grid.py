"""A sweep's grid: entries x seeds x variants x tracks, expanded into cells with stable ids.

An entry is what plays blue, in one of three kinds:

- ``train``: a baseline's trainer (``baselines/NAME/train.py``, found like ``gs-marl train``
  finds it) run with ``args`` plus ``--seed SEED``; the checkpoint it selects is played;
- ``submission``: a submission spec (a directory, a file or a module), scored like
  ``gs-marl submit`` scores it (in the sandbox unless ``sandbox = false``);
- ``factory``: ``FILE.py:FUNCTION`` or ``module:function`` called as ``FUNCTION(seed=SEED)``,
  returning a policy (a scripted law with a seeded parameter, a model loaded per seed).

A cell is one entry, one seed, one variant (a registered variant's name or id, or ``""`` for
the track's own configuration) and one track: a board track (``canonical``,
``lead-pursuit``, ``fair-1000``, ``held-out@NAME``, ...) or ``fair-N``, ``N`` starts drawn per
seed (``suites.fair(N, SEED)`` under the variant's rules). Its id hashes what defines it:
the entry (kind, target, options and the content hash of its files), the seed, the variant,
the track and the package version. So a grid grown by more seeds or variants shares the ids
of the cells it already had, and a change to a baseline's files gives its cells new ids.

The grid is given on the command line or in a TOML file (``examples/sweep.toml``)::

    seeds = [0, 1, 2]             # or "0-4"
    variants = ["reference", "fast-red"]
    tracks = ["canonical"]
    retries = 2

    [[entry]]
    name = "dqn"
    train = "dqn"
    args = ["--steps", "2048", "--set", "hidden=16"]

    [[entry]]
    name = "pure_pursuit"
    submission = "baselines/pure_pursuit"
"""

from __future__ import annotations

import hashlib
import json
import re
import shlex
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - 3.10
    import tomli as tomllib

from gs_marl.scoring.tracks import Track, get_track, with_config
from gs_marl.submissions.loading import hash_directory, split_spec
from gs_marl.training import baselines_dir
from gs_marl.variants import get_variant
from gs_marl.version import __version__

KINDS = ("train", "submission", "factory")
#: A track drawn per seed: ``fair-N`` is ``suites.fair(N, SEED)``.
SEEDED_TRACK = re.compile(r"^fair-(\d+)$")
#: What a cell's id never depends on: caches and editor/VCS litter.
IGNORED_PARTS = {"__pycache__", ".git", ".ipynb_checkpoints", ".pytest_cache"}


class GridError(ValueError):
    """The grid cannot be read or expanded (a bad key, entry, seed list or track)."""


@dataclass(frozen=True)
class Entry:
    name: str
    kind: str  #: one of :data:`KINDS`
    target: str  #: the baseline's name, the submission spec or the factory
    args: tuple[str, ...] = ()  #: the trainer's options (``train`` only)
    sandbox: bool = True  #: ``submission`` only: score in the sandbox
    baselines_dir: str = ""  #: ``train`` only: where the baselines live ("" is the default)

    def definition(self, root: Path) -> dict[str, Any]:
        """What defines the entry's results: its fields and the hash of its files."""
        out = asdict(self)
        out["args"] = list(self.args)
        out.pop("name")  # a label: renaming an entry does not change what it computes
        out.pop("baselines_dir")  # the files' hash below says what was there
        if self.kind != "submission":
            out.pop("sandbox")
        out["content_hash"] = entry_content_hash(self, root)
        return out


@dataclass(frozen=True)
class Cell:
    entry: Entry
    seed: int
    variant: str
    track: str
    id: str = field(default="", compare=False)
    #: ``train`` entries: the id of the training run the cell plays (one per entry and seed,
    #: shared by that seed's variants and tracks)
    train_id: str = field(default="", compare=False)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["entry"]["args"] = list(self.entry.args)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Cell:
        entry = dict(data["entry"])
        entry["args"] = tuple(entry.get("args") or ())
        return cls(
            Entry(**entry),
            int(data["seed"]),
            str(data["variant"]),
            str(data["track"]),
            data["id"],
            data.get("train_id", ""),
        )


@dataclass(frozen=True)
class Grid:
    entries: tuple[Entry, ...]
    seeds: tuple[int, ...] = (0,)
    variants: tuple[str, ...] = ("",)
    tracks: tuple[str, ...] = ("canonical",)
    retries: int = 2

    def cells(self, root: str | Path = ".") -> list[Cell]:
        """Every cell, entry-major then seed, variant and track; ids computed here."""
        root = Path(root)
        definitions = {e: e.definition(root) for e in self.entries}
        out = []
        for entry in self.entries:
            for seed in self.seeds:
                train_id = training_id(definitions[entry], seed) if entry.kind == "train" else ""
                for variant in self.variants:
                    for track in self.tracks:
                        ident = cell_id(definitions[entry], seed, variant, track)
                        out.append(Cell(entry, seed, variant, track, ident, train_id))
        ids = [c.id for c in out]
        if len(set(ids)) != len(ids):
            raise GridError("two cells of the grid are the same (an entry, seed, variant or track repeated)")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "seeds": list(self.seeds),
            "variants": list(self.variants),
            "tracks": list(self.tracks),
            "retries": self.retries,
            "entry": [entry_to_dict(e) for e in self.entries],
        }


def cell_id(entry_definition: dict[str, Any], seed: int, variant: str, track: str) -> str:
    text = json.dumps(
        {
            "entry": entry_definition,
            "seed": int(seed),
            "variant": variant,
            "track": track,
            "package_version": __version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def training_id(entry_definition: dict[str, Any], seed: int) -> str:
    text = json.dumps(
        {"entry": entry_definition, "seed": int(seed), "package_version": __version__}, sort_keys=True
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def entry_content_hash(entry: Entry, root: Path) -> str:
    """Hash of the files the entry runs: the baseline's folder (``train``), the submission's
    directory or file (``submission``), the factory's file; "" for a module spec (its
    package version is in the id)."""

    if entry.kind == "train":
        folder = baselines_dir(entry.baselines_dir or None) / entry.target
        if not folder.is_absolute():
            folder = root / folder
        if not (folder / "train.py").is_file():
            raise GridError(f"entry {entry.name!r}: no trainer {folder / 'train.py'}")
        return hash_tree(folder)
    path = Path(entry.target)
    if not path.is_absolute():
        path = root / path
    if entry.kind == "submission" and path.is_dir():
        return hash_directory(path)
    file_part, _ = split_spec(str(path))
    if file_part.endswith(".py"):
        if not Path(file_part).is_file():
            raise GridError(f"entry {entry.name!r}: no such file {file_part}")
        return hash_tree(Path(file_part))
    return ""


def hash_tree(path: Path) -> str:
    """Content hash of a file, or of every file under a folder (relative paths and bytes)."""
    path = Path(path)
    files = (
        [path]
        if path.is_file()
        else sorted(
            p
            for p in path.rglob("*")
            if p.is_file()
            and not (set(p.relative_to(path).parts) & IGNORED_PARTS)
            and p.suffix not in (".pyc", ".pyo")
        )
    )
    h = hashlib.sha256()
    for p in files:
        label = p.name if path.is_file() else p.relative_to(path).as_posix()
        data = p.read_bytes()
        h.update(f"{label}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------- reading
def parse_seeds(value: Any) -> tuple[int, ...]:
    """``[0, 1, 2]``, ``"0-4"``, ``"0,2,5"`` or ``"0-2,7"`` as a tuple of ints (in order)."""
    if isinstance(value, int):
        return (value,)
    if isinstance(value, (list, tuple)):
        items = [str(v) for v in value]
    else:
        items = [s for s in str(value).replace(" ", "").split(",") if s]
    out: list[int] = []
    for item in items:
        low, sep, high = item.partition("-")
        try:
            if sep and low:
                out.extend(range(int(low), int(high) + 1))
            else:
                out.append(int(item))
        except ValueError:
            raise GridError(f"bad seed {item!r}: expected N, A-B or a list of them") from None
    if not out:
        raise GridError(f"no seeds in {value!r}")
    negative = [s for s in out if s < 0]
    if negative:
        raise GridError(f"bad seed {negative[0]} in {value!r}: seeds are non-negative integers")
    if len(set(out)) != len(out):
        raise GridError(f"a seed is repeated in {value!r}")
    return tuple(out)


def parse_list(value: Any) -> tuple[str, ...]:
    if isinstance(value, (list, tuple)):
        return tuple(str(v).strip() for v in value)
    return tuple(s.strip() for s in str(value).split(","))


def entry_from_dict(data: dict[str, Any]) -> Entry:
    kinds = [k for k in KINDS if k in data]
    if len(kinds) != 1:
        raise GridError(f"entry {data!r}: give exactly one of {', '.join(KINDS)}")
    kind = kinds[0]
    known = {"name", "args", "sandbox", "baselines_dir", *KINDS}
    unknown = sorted(set(data) - known)
    if unknown:
        raise GridError(f"entry {data!r}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    args = data.get("args", ())
    if isinstance(args, str):
        args = shlex.split(args)
    if args and kind != "train":
        raise GridError(f"entry {data!r}: args are a trainer's options (a train entry)")
    target = str(data[kind])
    name = str(data.get("name") or Path(target.partition(":")[0].rstrip("/")).stem)
    return Entry(
        name=name,
        kind=kind,
        target=target,
        args=tuple(str(a) for a in args),
        sandbox=bool(data.get("sandbox", True)),
        baselines_dir=str(data.get("baselines_dir") or ""),
    )


def entry_to_dict(entry: Entry) -> dict[str, Any]:
    """The entry as a grid file writes it (:func:`entry_from_dict` reads it back)."""
    out: dict[str, Any] = {"name": entry.name, entry.kind: entry.target}
    if entry.args:
        out["args"] = list(entry.args)
    if entry.kind == "submission" and not entry.sandbox:
        out["sandbox"] = False
    if entry.baselines_dir:
        out["baselines_dir"] = entry.baselines_dir
    return out


def grid_from_dict(data: dict[str, Any]) -> Grid:
    known = {"entry", "seeds", "variants", "tracks", "retries"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise GridError(f"unknown grid key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    entries = tuple(entry_from_dict(e) for e in data.get("entry") or ())
    if not entries:
        raise GridError("the grid has no entry")
    names = [e.name for e in entries]
    if len(set(names)) != len(names):
        raise GridError(f"two entries are named the same: {names}")
    variants = parse_list(data.get("variants", ("",))) or ("",)
    tracks = parse_list(data.get("tracks", ("canonical",)))
    for track in tracks:
        check_track(track)
    for variant in variants:
        check_variant(variant)
    retries = int(data.get("retries", 2))
    if retries < 0:
        raise GridError("retries must be 0 or more")
    return Grid(entries, parse_seeds(data.get("seeds", (0,))), variants, tracks, retries)


def read_grid(path: str | Path) -> Grid:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise GridError(f"cannot read {path}: {exc}") from None
    if path.suffix == ".json":
        return grid_from_dict(json.loads(text))
    try:
        return grid_from_dict(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"{path}: {exc}") from None


def check_track(name: str) -> None:
    if SEEDED_TRACK.match(name):
        return

    try:
        get_track(name)
    except ValueError as exc:
        raise GridError(f"{exc}, or fair-N (N starts drawn per seed)") from None


def check_variant(name: str) -> None:
    if not name:
        return

    try:
        get_variant(name)
    except ValueError as exc:
        raise GridError(str(exc)) from None


def build_track(name: str, seed: int, variant: str):
    """The :class:`~gs_marl.scoring.tracks.Track` a cell plays: the board track (or the seeded
    ``fair-N``) under ``variant`` (the track's own configuration for "")."""

    match = SEEDED_TRACK.match(name)
    if match:
        n = int(match.group(1))
        track = Track(
            name,
            "reference",
            f"fair:{n}:{int(seed)}",
            description=f"reference preset, suites.fair({n}, seed=SEED), greedy-shooter red",
        )
    else:
        track = get_track(name)
    return with_config(track, variant=variant or None)
