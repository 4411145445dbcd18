"""The board's files: ``results.csv`` (the source of truth, one row per episode), read and merged
in a fixed row order, and the files beside it (the planner's ``optimal_capture.csv`` and
``variant_capture.csv``, the notes of bare submissions).
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from gs_marl.io import BOARD_LOCK, atomic_write, typed_columns
from gs_marl.scoring import evaluate
from gs_marl.scoring.evaluate import ROW_COLUMNS
from gs_marl.scoring.tracks import (
    CUSTOM,
    Track,
    board_tracks,
    get_track,
    variant_ids_by_hash,
)

RESULTS = "results.csv"
README = "README.md"
OPTIMAL = "optimal_capture.csv"
VARIANT_CAPTURE = "variant_capture.csv"
#: ``kind`` of a variant_capture.csv row the planner's model covers (the others are "n/a"
#: with the reason in ``note``, or "not found": no win within the search's budget)
PLANNED_KINDS = ("certified", "upper bound")
FIGURES = "figures"
LOCK = BOARD_LOCK
SUBMISSIONS = "submissions.json"
FLOAT_FORMAT = "%.10g"  #: final states for reading; the hashes carry exactness
_INT_COLUMNS = ("case", "steps")
_FLOAT_COLUMNS = evaluate.FINAL_COLUMNS


# --------------------------------------------------------------------------- the CSV
def read_results(board_dir: str | Path) -> pd.DataFrame:
    """All rows of ``results.csv`` (an empty frame with the columns if there is none)."""
    path = Path(board_dir) / RESULTS
    if not path.is_file():
        return pd.DataFrame({c: pd.Series(dtype=_dtype(c)) for c in ROW_COLUMNS})
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    return typed_columns(with_variant_columns(frame), path, ROW_COLUMNS, _INT_COLUMNS, _FLOAT_COLUMNS)


def with_variant_columns(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows written before the ``variant`` and ``trained_variant`` columns existed, with
    them: ``variant`` from ``config_hash`` (the registered variant with that hash, else
    "custom"), ``trained_variant`` empty (unknown until the submission is scored again)."""
    if "variant" not in frame.columns and "config_hash" in frame.columns:
        ids = variant_ids_by_hash()
        frame = frame.assign(variant=[ids.get(h, CUSTOM) for h in frame["config_hash"]])
    if "trained_variant" not in frame.columns:
        frame = frame.assign(trained_variant="")
    if "protection" not in frame.columns:  # rows scored before the sandbox stamped it
        frame = frame.assign(protection="")
    for col in ("red_hash", "blue", "blue_hash", "red_actions"):  # rows from before red submissions
        if col not in frame.columns:
            frame = frame.assign(**{col: ""})
    return frame


def merge(existing: pd.DataFrame, new: pd.DataFrame, replace: Iterable[str] = ()) -> pd.DataFrame:
    """``existing`` with every (submission, track) present in ``new`` replaced by ``new``'s
    rows, and every row of an entry named in ``replace`` dropped first (all its tracks)."""
    new = new.loc[:, list(ROW_COLUMNS)]
    existing = existing[~existing["submission"].isin(set(replace))]
    keys = set(zip(new["submission"], new["track"]))
    keep = [(s, t) not in keys for s, t in zip(existing["submission"], existing["track"])]
    frames = [f for f in (existing.loc[keep], new) if len(f)]
    out = pd.concat(frames, ignore_index=True) if frames else new.iloc[:0]
    return _ordered(out)


def _ordered(frame: pd.DataFrame) -> pd.DataFrame:
    order = {name: i for i, name in enumerate(board_tracks())}
    key = frame["track"].map(lambda t: order.get(t, len(order)))
    return (
        frame.assign(track_order=key)
        .sort_values(["track_order", "track", "submission", "blue", "case"], kind="mergesort")
        .drop(columns="track_order")
        .reset_index(drop=True)
    )


def results_text(frame: pd.DataFrame) -> str:
    buf = io.StringIO()
    frame.loc[:, list(ROW_COLUMNS)].to_csv(buf, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    return buf.getvalue()


# --------------------------------------------------------------------------- summaries
def read_optimal(board_dir: str | Path) -> pd.DataFrame | None:
    path = Path(board_dir) / OPTIMAL
    if not path.is_file():
        return None
    frame = pd.read_csv(
        path,
        dtype={"preset": str, "actions": str},
        keep_default_na=False,
        na_values={"found_steps": [""], "lower_bound": [""]},
    )
    need = ("preset", "case", "found_steps")
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    frame = frame.loc[
        :, [c for c in frame.columns if c in ("preset", "case", "found_steps", "lower_bound", "certified")]
    ]
    frame["case"] = frame["case"].astype(np.int64)
    frame["found_steps"] = pd.to_numeric(frame["found_steps"], errors="coerce")
    return frame


def read_submission_notes(board_dir: str | Path) -> dict[str, dict]:
    """``submissions.json`` beside the board: name -> description and authors, as
    ``gs-marl submit`` read them (from the manifest, or --name/--authors for a bare file)."""
    path = Path(board_dir) / SUBMISSIONS
    if not path.is_file():
        return {}
    return json.loads(path.read_text())


def write_submission_notes(board_dir: str | Path, notes: dict[str, dict], remove: Iterable[str] = ()) -> None:
    """Merge ``notes`` (name -> submission metadata) into ``submissions.json``, dropping the
    names in ``remove``; the caller holds the board's lock."""
    merged = read_submission_notes(board_dir)
    for name, meta in notes.items():
        merged[name] = {
            "description": str(meta.get("description") or ""),
            "authors": [str(a) for a in meta.get("authors") or []],
        }
    for name in remove:
        merged.pop(name, None)
    path = Path(board_dir) / SUBMISSIONS
    if not merged:  # the file exists only while an entry needs it (no stray "{}")
        path.unlink(missing_ok=True)
        return
    text = json.dumps(dict(sorted(merged.items())), indent=1) + "\n"
    if not path.is_file() or path.read_text() != text:
        atomic_write(path, text)


def read_variant_capture(board_dir: str | Path) -> pd.DataFrame | None:
    """``variant_capture.csv`` (the planner on each variant's held-out sample), or None.

    Columns ``variant`` (id), ``name``, ``case``, ``found_steps`` (empty where no win is
    known), ``lower_bound``, ``kind`` ("certified", "upper bound", "not found" or "n/a"),
    ``note`` (why n/a) and ``actions``."""
    path = Path(board_dir) / VARIANT_CAPTURE
    if not path.is_file():
        return None
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    missing = [c for c in ("variant", "case", "found_steps", "kind") if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    frame["case"] = frame["case"].astype(np.int64)
    frame["found_steps"] = pd.to_numeric(frame["found_steps"], errors="coerce")
    for col in ("name", "note"):
        if col not in frame.columns:
            frame[col] = ""
    return frame


def track_order(name: str):
    order = {n: i for i, n in enumerate(board_tracks())}
    return (order.get(name, len(order)), name)


def _dtype(col: str):
    if col in _INT_COLUMNS:
        return np.int64
    if col in _FLOAT_COLUMNS:
        return np.float64
    return object


def track_for(name: str) -> Track | None:
    try:
        return get_track(name)
    except ValueError:
        return None
