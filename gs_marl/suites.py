"""Suites of starting positions: the canonical 80 cases, fair random draws, CSV in and out.

A suite is a pandas DataFrame with one row per case and the columns :data:`COLUMNS`
(``case`` numbered from 1; poses in metres and radians, world frame).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pandas as pd

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config

COLUMNS = ("case", "blue_x", "blue_y", "blue_heading", "red_x", "red_y", "red_heading")
POSE_COLUMNS = COLUMNS[1:]

CANONICAL_RED_HEADINGS = (0.0, math.pi)
CANONICAL_BLUE_HEADINGS = tuple(k * math.pi / 4 for k in range(8))
CANONICAL_DISTANCES = (0.5, 0.6, 0.7, 0.8, 0.9)


def canonical(distances=CANONICAL_DISTANCES) -> pd.DataFrame:
    """docs/rules.md, "The canonical 80-initialization suite", as a suite.

    Red at the origin, blue at (d, 0); red heading outermost, then blue heading, then d.
    Case 1 is red heading 0, blue heading 0, d = 0.5; case 80 is red heading pi, blue heading
    7*pi/4, d = 0.9. Other ``distances`` give the suite's form at those d instead (16 cases
    per distance, numbered in the same order); some of those may start in a firing state.
    """
    rows = []
    for red_heading in CANONICAL_RED_HEADINGS:
        for blue_heading in CANONICAL_BLUE_HEADINGS:
            for d in distances:
                rows.append((len(rows) + 1, d, 0.0, blue_heading, 0.0, 0.0, red_heading))
    return _frame(rows)


def fair(
    n: int,
    seed: int,
    config: EngagementConfig | None = None,
    min_separation: float = 0.5,
    max_separation: float = 0.9,
) -> pd.DataFrame:
    """``n`` starts with red at the origin, separation uniform in [0.5, 0.9] m, blue's
    bearing and both headings uniform in [0, 2*pi); a draw where either side can already
    fire (under ``config``, the reference preset by default) is redrawn.

    ``config`` is a variant's rules (``gs_marl.get_variant(name).config()``): the suite is
    fair under them. Under any configuration in which no draw can fire (every range below
    0.5 m, the registered variants among them) the suite is the reference's, case for case.
    """
    n = _count("n", n)
    cfg = config or make_config("reference")
    rng = np.random.default_rng(seed)
    out = np.empty((0, 6))
    while out.shape[0] < n:
        m = 2 * (n - out.shape[0]) + 16
        d = rng.uniform(min_separation, max_separation, m)
        bearing = rng.uniform(0, 2 * math.pi, m)
        cand = np.column_stack(
            [
                d * np.cos(bearing),
                d * np.sin(bearing),
                rng.uniform(0, 2 * math.pi, m),
                np.zeros(m),
                np.zeros(m),
                rng.uniform(0, 2 * math.pi, m),
            ]
        )
        bf, rf = kernel.can_fire(cand, cfg)
        out = np.concatenate([out, cand[~(bf | rf)]])
    out = out[:n]
    return _frame([(i + 1, *row) for i, row in enumerate(out.tolist())])


def training_starts(rng: np.random.Generator, n: int, config: EngagementConfig) -> np.ndarray:
    """The paper's training distribution (docs/rules.md, "Training starts"), as (n, 6) states.

    Red at the origin with a uniform heading; blue at N(0, start_std^2) in x and y with a
    uniform heading; a start where either side can fire, or beyond
    ``max_start_separation``, is redrawn.
    """
    out = np.empty((n, 6))
    filled = 0
    while filled < n:
        m = n - filled
        cand = np.column_stack(
            [
                rng.normal(0.0, config.start_std, m),
                rng.normal(0.0, config.start_std, m),
                rng.uniform(0, 2 * math.pi, m),
                np.zeros(m),
                np.zeros(m),
                rng.uniform(0, 2 * math.pi, m),
            ]
        )
        bf, rf = kernel.can_fire(cand, config)
        far = np.hypot(cand[:, 0], cand[:, 1]) > config.max_start_separation
        keep = cand[~(bf | rf | far)]
        out[filled : filled + keep.shape[0]] = keep
        filled += keep.shape[0]
    return out


def to_states(suite: pd.DataFrame) -> np.ndarray:
    """The suite's starts as (N, 6) world states ``(xb, yb, hb, xr, yr, hr)``."""
    return suite.loc[:, list(POSE_COLUMNS)].to_numpy(dtype=np.float64, copy=True)


def validate(
    suite: pd.DataFrame, config: EngagementConfig | None = None, source: str = "suite"
) -> pd.DataFrame:
    """Check a suite's columns, values and starts; return it with normalised dtypes."""
    missing = [c for c in COLUMNS if c not in suite.columns]
    if missing:
        raise ValueError(f"{source}: missing column {missing[0]!r} (need {', '.join(COLUMNS)})")
    if len(suite) == 0:
        raise ValueError(f"{source}: no cases")
    out = suite.loc[:, list(COLUMNS)].copy()
    for col in COLUMNS:
        values = pd.to_numeric(out[col], errors="coerce")
        bad = values.isna() | ~np.isfinite(values.to_numpy(dtype=float))
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise ValueError(
                f"{source}: column {col!r}, row {row + 1}: not a finite number ({suite[col].iloc[row]!r})"
            )
        out[col] = values
    cases = out["case"].to_numpy()
    if not np.all(cases == np.round(cases)):
        raise ValueError(f"{source}: column 'case' must hold integers")
    out["case"] = out["case"].astype(np.int64)
    if out["case"].duplicated().any():
        dup = int(out["case"][out["case"].duplicated()].iloc[0])
        raise ValueError(f"{source}: column 'case' repeats case {dup}")
    for col in POSE_COLUMNS:
        out[col] = out[col].astype(np.float64)
    cfg = config or make_config("reference")
    bf, rf = kernel.can_fire(to_states(out), cfg)
    firing = np.flatnonzero(bf | rf)
    if firing.size:
        case = int(out["case"].iloc[firing[0]])
        raise ValueError(f"{source}: case {case} starts in a firing state")
    return out.reset_index(drop=True)


def save_csv(suite: pd.DataFrame, path: str | Path) -> Path:
    """Write a suite to CSV with full float64 precision (round-trips exactly)."""
    path = Path(path)
    validate(suite).to_csv(path, index=False, float_format="%.17g")
    return path


def load_csv(path: str | Path, config: EngagementConfig | None = None) -> pd.DataFrame:
    """Read and validate a suite written by :func:`save_csv` (or by hand)."""
    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"suite file not found: {path}") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV suite ({exc})") from None
    return validate(frame, config, source=str(path))


def suite_hash(suite: pd.DataFrame) -> str:
    """Content hash of a suite's cases (column order and float64 bits), for result stamps."""
    data = validate(suite)
    h = hashlib.sha256()
    h.update(",".join(COLUMNS).encode())
    h.update(data["case"].to_numpy(np.int64).tobytes())
    h.update(to_states(data).tobytes())
    return h.hexdigest()[:16]


def _frame(rows) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    frame["case"] = frame["case"].astype(np.int64)
    return frame


def _count(name: str, n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"{name} must be a positive integer, got {n!r}")
    return int(n)


#: The canonical suite's case numbers.
CANONICAL_CASES = range(1, 81)


def parse_cases(text: str) -> list[int]:
    """``"1-10,15,41-45"`` as the sorted case numbers, each within 1..80."""
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        first, sep, last = part.partition("-")
        try:
            lo = int(first)
            hi = int(last) if sep else lo
        except ValueError:
            raise ValueError(f"--cases: cannot read {part!r} (cases like 1-80 or 1,5,41-45)") from None
        if lo > hi or lo < CANONICAL_CASES[0] or hi > CANONICAL_CASES[-1]:
            raise ValueError(
                f"--cases: {part!r} is not a range within {CANONICAL_CASES[0]}..{CANONICAL_CASES[-1]}"
            )
        out.update(range(lo, hi + 1))
    if not out:
        raise ValueError("--cases: no case given")
    return sorted(out)
