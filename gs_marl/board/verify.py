"""Whether an entry's stored rows still stand, read without running any submission's code.

A row is *current* when its stamps are the ones scoring it again would write: the package
version, the hash of the track's suite, the hash of the track's configuration, the
submission's content hash (of its directory's files, :func:`~gs_marl.submissions.loading.
hash_directory`), its recorded spec and side, and, for a red, the blue field it played
(every blue's name and content hash). A current row is then *verified*: the rows of each
(submission, track) are re-played from their recorded actions through the kernel
(:func:`gs_marl.scoring.evaluate.replay_problem`; under observation noise as the one batch
they were scored in, otherwise in batches of :data:`REPLAY_BATCH`), and every outcome, step
count and trajectory hash must come back. ``gs-marl submit --only-changed``
(the main job, ``make leaderboard``) scores only what is not current or does not verify.

What the stamps cannot see: a change to ``gs_marl``'s own code that changes what a policy
does (a scripted law in :mod:`gs_marl.policies` that a baseline imports) without a new
package version. The replay sees any change to the rules; ``make leaderboard-full``
re-scores everything.

:func:`mixed_entries` is the board's own consistency check: an entry whose rows carry more
than one content hash (two policies under one name) is an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pandas as pd

from gs_marl import kernel, suites
from gs_marl.board.tables import blue_field
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import RED_FIELD, Track, red_field_track
from gs_marl.submissions.loading import hash_directory, read_manifest
from gs_marl.version import __version__


@dataclass(frozen=True)
class Identity:
    """A submission directory as the board records it: read from its manifest and its files."""

    name: str
    side: str
    content_hash: str
    spec: str  #: the ``spec`` column its rows carry


def identity(directory: str | Path, spec: str) -> Identity:
    """The :class:`Identity` of a submission directory (``spec``: how its rows record it).
    Raises :class:`~gs_marl.submissions.loading.SubmissionError` for a bad manifest."""
    manifest = read_manifest(directory)
    return Identity(manifest["name"], manifest["side"], hash_directory(directory), spec)


@lru_cache(maxsize=64)
def _suite(track: Track) -> pd.DataFrame:
    """The track's suite, loaded once per command (every entry is checked on it)."""
    return track.load_suite()


@lru_cache(maxsize=64)
def _track_stamps(track: Track) -> tuple[str, str, tuple[int, ...]]:
    suite = _suite(track)
    return suites.suite_hash(suite), track.config().config_hash(), tuple(int(c) for c in suite["case"])


def _stamp_problem(rows: pd.DataFrame, ident: Identity, track: Track) -> str:
    """ "" when ``rows`` (one submission, one track) carry the stamps scoring would write."""
    if rows.empty:
        return "no rows"
    suite_hash, config_hash, cases = _track_stamps(track)
    expected = {
        "package_version": __version__,
        "suite_hash": suite_hash,
        "config_hash": config_hash,
        "submission_hash": ident.content_hash,
        "spec": ident.spec,
        "side": ident.side,
    }
    for column, value in expected.items():
        found = sorted(set(rows[column].astype(str)))
        if found != [value]:
            return f"{column} {', '.join(found)} (now {value})"
    if sorted(rows["case"].astype(int)) != sorted(cases):
        return f"{len(rows)} rows for the {len(cases)} cases"
    return ""


def _in_suite_order(rows: pd.DataFrame, track: Track) -> pd.DataFrame:
    order = {case: i for i, case in enumerate(_track_stamps(track)[2])}
    return rows.iloc[rows["case"].astype(int).map(order).argsort(kind="stable")]


#: Games replayed per batch where they are independent: below the kernel's threshold for its
#: parallel loops, whose first compilation costs a fresh clone about 10 s (results are the same).
REPLAY_BATCH = kernel.PARALLEL_THRESHOLD - 1


def _replay(rows: pd.DataFrame, track: Track) -> str:
    """:func:`gs_marl.scoring.evaluate.replay_problem` of one submission's rows on a track (in
    the suite's order): under observation noise the whole batch, as it was scored (the noise
    is drawn for the batch); otherwise in batches of :data:`REPLAY_BATCH` games, which are
    independent of each other."""
    rows = _in_suite_order(rows, track)
    suite = _suite(track)
    if track.config().observation_noise or len(rows) <= REPLAY_BATCH or len(rows) != len(suite):
        return evaluate.replay_problem(rows, track, suite)
    for start in range(0, len(rows), REPLAY_BATCH):
        part = slice(start, start + REPLAY_BATCH)
        problem = evaluate.replay_problem(rows.iloc[part], track, suite.iloc[part])
        if problem:
            return problem
    return ""


def _rows_problem(rows: pd.DataFrame, ident: Identity, track: Track) -> str:
    """ "" if one submission's rows on a track carry current stamps and replay, else why not
    (the stamps first: a stale row is not replayed)."""
    return _stamp_problem(rows, ident, track) or _replay(rows, track)


def blue_problems(results: pd.DataFrame, ident: Identity, tracks: list[Track]) -> dict[str, str]:
    """Per track: "" if the blue's stored rows there are current and verify, else why not."""
    mine = results[results["submission"] == ident.name]
    out = {}
    for track in tracks:
        out[track.name] = _rows_problem(mine[mine["track"] == track.name], ident, track)
    return out


def red_problem(results: pd.DataFrame, ident: Identity, field: list[str]) -> str:
    """ "" if a red's stored rows are current against the blue field ``field`` (the names of
    the blues it would play) and verify, else why not."""
    mine = results[(results["submission"] == ident.name) & (results["track"] == RED_FIELD)]
    hashes = dict(zip(*[blue_field(results)[c] for c in ("submission", "submission_hash")]))
    played = dict(zip(mine["blue"], mine["blue_hash"]))
    if set(played) != set(field):
        return f"it played {len(played)} blue(s), the field has {len(field)}"
    for blue in sorted(field):
        rows = mine[mine["blue"] == blue]
        track = red_field_track(blue, "")
        if set(rows["blue_hash"]) != {hashes.get(blue)}:
            return f"blue {blue} has new content {hashes.get(blue)}"
        problem = _rows_problem(rows, ident, track)
        if problem:
            return f"against {blue}: {problem}"
    return ""


def mixed_entries(results: pd.DataFrame) -> dict[str, list[str]]:
    """Every entry whose rows carry more than one content hash: ``{name: [hashes]}``."""
    counts = results.groupby("submission")["submission_hash"].unique()
    return {name: sorted(h) for name, h in counts.items() if len(h) > 1}
