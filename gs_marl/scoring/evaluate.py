"""Batched scoring: a track's suite played as one batch, results as tidy rows.

One row per episode (case) with the columns :data:`ROW_COLUMNS`; every summary is derived
from the rows with ``groupby`` (:func:`summarize`). Each row is stamped with the package
version, the suite's hash, the configuration's hash and the submission's content hash, and
carries blue's actions, so the episode can be replayed from the row alone
(:func:`replay_row`) and checked against its ``trajectory_hash``. ``variant`` is the id of
the registered variant whose configuration the track played (``"custom"`` for none;
:func:`gs_marl.scoring.tracks.variant_id`), ``trained_variant`` the id of the variant the
submission says it was trained for (its manifest's ``variant``; ``reference`` by default).

Who flew what: ``side`` is the side the submission flew. ``red`` names red: the track's
scripted opponent (``greedy``, ``lead-pursuit``), a red submission's spec (``--red SPEC``),
or, on a red submission's rows, the red's own name; ``red_hash`` is the content hash of a red
that is a submission ("" for a scripted red). On a red submission's rows ``blue`` and
``blue_hash`` name the blue submission it played ("" on a blue submission's rows).
``red_actions`` holds red's actions when red is not scripted (a scripted red's follow from
blue's actions), so every row replays without running a submission's code.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np
import pandas as pd

from gs_marl import kernel, suites
from gs_marl.kernel import Outcome
from gs_marl.rollout import Rollout, play
from gs_marl.scoring.tracks import Track, variant_id
from gs_marl.variants import get_variant
from gs_marl.version import __version__

OUTCOME_NAMES = {
    int(Outcome.BLUE_WIN): "blue_win",
    int(Outcome.RED_WIN): "red_win",
    int(Outcome.DRAW): "draw",
    int(Outcome.TIE): "tie",
}
FINAL_COLUMNS = tuple(f"final_{f}" for f in kernel.STATE_FIELDS)
ROW_COLUMNS = (
    "submission",
    "track",
    "case",
    "outcome",
    "steps",
    *FINAL_COLUMNS,
    "blue_actions",
    "trajectory_hash",
    "side",
    "red",
    "preset",
    "variant",
    "trained_variant",
    "spec",
    "link",
    "package_version",
    "suite_hash",
    "config_hash",
    "submission_hash",
    "protection",
    "red_hash",
    "blue",
    "blue_hash",
    "red_actions",
)
#: Two-sided 95% normal quantile for the Wilson interval.
Z95 = 1.959963984540054


def play_track(
    policy: Any, track: Track, suite: pd.DataFrame | None = None, red: Any = None
) -> tuple[pd.DataFrame, Rollout]:
    """Play every case of the track's suite in one batch (recorded), ``policy`` flying blue
    against ``red`` (None: the track's red, :meth:`Track.red_policy`); observation noise, if
    the configuration has any, is seeded with the track's ``noise_seed``."""
    suite = track.load_suite() if suite is None else suite
    rollout = play(
        suites.to_states(suite),
        policy,
        track.config(),
        red=track.red_policy() if red is None else red,
        record=True,
        rng=track.noise_seed,
    )
    return suite, rollout


def trajectory_hashes(rollout: Rollout) -> list[str]:
    """Per game: hash of its states (start to end) and blue's and red's actions."""
    out = []
    for i in range(rollout.outcome.shape[0]):
        n = int(rollout.steps[i])
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(rollout.states[: n + 1, i]).tobytes())
        h.update(np.ascontiguousarray(rollout.blue_actions[:n, i], dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(rollout.red_actions[:n, i], dtype=np.float64).tobytes())
        out.append(h.hexdigest()[:16])
    return out


def rows(
    suite: pd.DataFrame,
    rollout: Rollout,
    track: Track,
    submission: dict[str, Any],
    hashes: list[str] | None = None,
    red: dict[str, Any] | None = None,
    blue: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """Tidy per-case rows. ``submission`` is :meth:`Submission.metadata`; ``red`` the
    metadata of a red submission the track's red spec loaded, ``blue`` that of the blue
    opponent when the submission flies red."""
    hashes = trajectory_hashes(rollout) if hashes is None else hashes
    n = len(suite)
    frame = pd.DataFrame(
        {
            "submission": submission["name"],
            "track": track.name,
            "case": suite["case"].to_numpy(np.int64),
            "outcome": [OUTCOME_NAMES[int(o)] for o in rollout.outcome],
            "steps": rollout.steps.astype(np.int64),
        }
    )
    for j, col in enumerate(FINAL_COLUMNS):
        frame[col] = rollout.final_state[:, j]
    frame["blue_actions"] = [
        encode_actions(rollout.blue_actions[: int(rollout.steps[i]), i]) for i in range(n)
    ]
    frame["trajectory_hash"] = hashes
    frame["side"] = submission.get("side", "blue")
    frame["red"] = track.red or submission["name"]
    frame["preset"] = track.preset
    frame["variant"] = variant_id(track.config())
    frame["trained_variant"] = submission.get("variant") or reference_variant_id()
    frame["spec"] = submission.get("spec", "")
    frame["link"] = submission.get("link", "")
    frame["package_version"] = __version__
    frame["suite_hash"] = suites.suite_hash(suite)
    frame["config_hash"] = track.config().config_hash()
    frame["submission_hash"] = submission.get("content_hash", "")
    # what contained the run that produced the row: the sandbox fills it in (``isolated
    # (Landlock ABI N)`` or ``detected only``); empty for a play in the caller's process
    frame["protection"] = submission.get("protection", "")
    red_hash = (red or {}).get("content_hash", "")
    if not track.red:
        red_hash = submission.get("content_hash", "")
    frame["red_hash"] = red_hash
    frame["blue"] = (blue or {}).get("name", "")
    frame["blue_hash"] = (blue or {}).get("content_hash", "")
    frame["red_actions"] = (
        ""
        if track.red_is_scripted
        else [encode_red_actions(rollout.red_actions[: int(rollout.steps[i]), i]) for i in range(n)]
    )
    return frame.loc[:, list(ROW_COLUMNS)]


def reference_variant_id() -> str:
    """The id of the ``reference`` variant: what a submission was trained for unless it says."""

    return get_variant("reference").id


def encode_actions(actions) -> str:
    """Blue's actions (each 0..9) as a string of digits, one per step: ``"7772..."``."""
    return "".join(map(str, np.asarray(actions, dtype=np.int64).tolist()))


def encode_red_actions(actions) -> str:
    """Red's actions, space-separated: integers for a discrete form, else each turn's
    shortest exact decimal (``repr``), so decoding gives the same float64 bits."""
    a = np.asarray(actions)
    if a.dtype.kind in "iu":
        return " ".join(map(str, a.astype(np.int64).tolist()))
    return " ".join(map(repr, a.astype(np.float64).tolist()))


def decode_red_actions(text, config) -> np.ndarray:
    """:func:`encode_red_actions` read back in the form of ``config.red_actions``."""
    words = ("" if _is_missing(text) else str(text)).split()
    if config.red_action_count is not None:
        return np.array([int(w) for w in words], dtype=np.int64)
    return np.array([float(w) for w in words], dtype=np.float64)


def decode_actions(text) -> np.ndarray:
    text = "" if _is_missing(text) else str(text)
    return np.array([int(c) for c in text if not c.isspace()], dtype=np.int64)


def evaluate(policy: Any, track: Track, submission: dict[str, Any] | None = None) -> pd.DataFrame:
    """Score a policy on a track in this process (no sandbox): the tidy rows."""
    meta = {"name": "policy", "spec": "", "side": "blue", "content_hash": "", "link": ""}
    meta.update(submission or {})
    suite, rollout = play_track(policy, track)
    return rows(suite, rollout, track, meta)


def wilson_interval(wins, n, z: float = Z95) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval for a binomial proportion (vectorised)."""
    wins = np.asarray(wins, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = wins / n
        denom = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / denom
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return np.clip(centre - half, 0, 1), np.clip(centre + half, 0, 1)


def summarize(results: pd.DataFrame) -> pd.DataFrame:
    """One row per (submission, track): wins/losses/draws/ties of n, steps to win, win rate + CI."""
    r = results.assign(
        win=results["outcome"].eq("blue_win"),
        loss=results["outcome"].eq("red_win"),
        draw=results["outcome"].eq("draw"),
        tie=results["outcome"].eq("tie"),
        win_steps=results["steps"].where(results["outcome"].eq("blue_win")),
    )
    g = r.groupby(["track", "submission"], sort=False)
    out = g.agg(
        n=("case", "size"),
        wins=("win", "sum"),
        losses=("loss", "sum"),
        draws=("draw", "sum"),
        ties=("tie", "sum"),
        mean_steps_to_win=("win_steps", "mean"),
        max_steps_to_win=("win_steps", "max"),
    ).reset_index()
    for col in ("n", "wins", "losses", "draws", "ties"):
        out[col] = out[col].astype(np.int64)
    out["win_rate"] = out["wins"] / out["n"]
    low, high = wilson_interval(out["wins"], out["n"])
    out["win_rate_low"] = low
    out["win_rate_high"] = high
    return out


def rank(summary: pd.DataFrame) -> pd.DataFrame:
    """Within each track: most wins first, then fewest mean steps to win, then name."""
    key = summary.assign(_steps=summary["mean_steps_to_win"].fillna(math.inf))
    key = key.sort_values(
        ["track", "wins", "_steps", "submission"], ascending=[True, False, True, True], kind="mergesort"
    )
    key["rank"] = key.groupby("track").cumcount() + 1
    return key.drop(columns="_steps").reset_index(drop=True)


def replay_row(row: pd.Series | dict, track: Track, suite: pd.DataFrame | None = None) -> Rollout:
    """Re-play one result row from its recorded actions against the track's red (recorded).

    A scripted red's play follows from blue's actions; a red submission's (a ``--red SPEC``
    or a red submission's own rows) is replayed from the row's ``red_actions``, so no
    submission code runs. Under observation noise a scripted red's one-game replay differs
    from the scored game's: the noise is drawn for the whole batch each step.
    """
    suite = track.load_suite() if suite is None else suite
    start = suites.to_states(suite[suite["case"] == int(row["case"])])
    if start.shape[0] != 1:
        raise ValueError(f"track {track.name!r} has no case {row['case']}")
    actions = decode_actions(row["blue_actions"])
    config = track.config()
    recorded = row.get("red_actions", "")
    if track.red_is_scripted and (_is_missing(recorded) or not str(recorded).strip()):
        red = track.red_policy()
    else:  # a submission's red: its recorded actions (its code does not run here)
        red = RecordedActions.red_from_rows([recorded], config)
    return play(start, RecordedActions([actions], "blue"), config, red=red, record=True, rng=track.noise_seed)


def replay_problem(rows: pd.DataFrame, track: Track, suite: pd.DataFrame | None = None) -> str:
    """Re-play a track's rows of one submission as the batch they were scored in (every case
    of the suite, in order) from their recorded actions, no submission code running: ``""``
    if every row's outcome, steps and trajectory hash come back, else what does not
    (``"case 7 does not replay"``, or that the rows do not list the track's cases)."""
    suite = track.load_suite() if suite is None else suite
    if list(rows["case"]) != list(suite["case"]):
        return "its rows do not list the track's cases"
    red = None
    if not track.red_is_scripted:
        red = RecordedActions.red_from_rows(list(rows["red_actions"]), track.config())
    blue = RecordedActions.blue_from_rows(list(rows["blue_actions"]))
    _, rollout = play_track(blue, track, suite, red=red)
    hashes = trajectory_hashes(rollout)
    recorded = rows["trajectory_hash"].tolist()
    outcomes = rows["outcome"].tolist()
    steps = rows["steps"].astype(np.int64).tolist()
    for k, digest in enumerate(hashes):
        if (
            digest != recorded[k]
            or OUTCOME_NAMES[int(rollout.outcome[k])] != outcomes[k]
            or int(rollout.steps[k]) != steps[k]
        ):
            return f"case {int(suite['case'].iloc[k])} does not replay"
    return ""


class RecordedActions:
    """One side replaying recorded actions, every game of a batch: ``per_game[i]`` is game
    i's sequence. Past a game's end (it is over, its actions are ignored) each step returns a
    valid filler: blue's action 2, red's 0."""

    def __init__(self, per_game, side: str, dtype=np.int64) -> None:
        self.side = side
        longest = max((len(a) for a in per_game), default=0)
        self.actions = np.full((longest + 1, len(per_game)), 2 if side == "blue" else 0, dtype)
        for i, a in enumerate(per_game):
            self.actions[: len(a), i] = a
        self.t = 0

    @classmethod
    def blue_from_rows(cls, encoded) -> RecordedActions:
        """From one :func:`encode_actions` string per game."""
        return cls([decode_actions(e) for e in encoded], "blue")

    @classmethod
    def red_from_rows(cls, encoded, config) -> RecordedActions:
        """From one :func:`encode_red_actions` string per game."""
        dtype = np.int64 if config.red_action_count is not None else np.float64
        return cls([decode_red_actions(e, config) for e in encoded], "red", dtype)

    def reset(self) -> None:
        self.t = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        row = self.actions[min(self.t, self.actions.shape[0] - 1)]
        self.t += 1
        return row.copy()


def _is_missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))
