"""The leaderboard: ``results.csv`` is the source of truth; README and figures derive from it.

Writing goes through :func:`update`: under a file lock, the new rows replace any earlier rows
of the same (submission, track), the CSV is rewritten atomically (temp file, then
``os.replace``) in a fixed row order, and the README and figures are regenerated. So two
submissions at once both land, a failed submission (which never reaches :func:`update`)
changes nothing, and submitting identical content again leaves the file byte-identical.
A submission re-submitted under the same name with new content replaces its old rows:
one name, one row per track on the board.

Optional optimality gap: if ``optimal_capture.csv`` (the planner's output, columns
``preset,case,found_steps,lower_bound,certified,actions``) sits beside ``results.csv``, every
board row of a track played on the canonical cases against the greedy shooter gains
``gap_mean`` (mean over won cases the planner solved of steps-to-win minus the planner's
``found_steps``) and ``optimal_wins`` (cases won in at most the planner's time).
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from pathlib import Path
from typing import Iterable

import numpy as np
import pandas as pd
from filelock import FileLock

from gs_marl.scoring import evaluate
from gs_marl.scoring.evaluate import ROW_COLUMNS
from gs_marl.scoring.tracks import TRACKS, Track, get_track

RESULTS = "results.csv"
README = "README.md"
OPTIMAL = "optimal_capture.csv"
FIGURES = "figures"
LOCK = ".results.lock"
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
    missing = [c for c in ROW_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    for col in _INT_COLUMNS:
        frame[col] = frame[col].astype(np.int64)
    for col in _FLOAT_COLUMNS:
        frame[col] = frame[col].astype(np.float64)
    return frame.loc[:, list(ROW_COLUMNS)]


def merge(existing: pd.DataFrame, new: pd.DataFrame) -> pd.DataFrame:
    """``existing`` with every (submission, track) present in ``new`` replaced by ``new``'s rows."""
    new = new.loc[:, list(ROW_COLUMNS)]
    keys = set(zip(new["submission"], new["track"]))
    keep = [(s, t) not in keys for s, t in zip(existing["submission"], existing["track"])]
    frames = [f for f in (existing.loc[keep], new) if len(f)]
    out = pd.concat(frames, ignore_index=True) if frames else new.iloc[:0]
    return _ordered(out)


def _ordered(frame: pd.DataFrame) -> pd.DataFrame:
    order = {name: i for i, name in enumerate(TRACKS)}
    key = frame["track"].map(lambda t: order.get(t, len(order)))
    return (frame.assign(_track_order=key)
            .sort_values(["_track_order", "track", "submission", "case"], kind="mergesort")
            .drop(columns="_track_order").reset_index(drop=True))


def results_text(frame: pd.DataFrame) -> str:
    buf = io.StringIO()
    frame.loc[:, list(ROW_COLUMNS)].to_csv(buf, index=False, float_format=FLOAT_FORMAT,
                                           lineterminator="\n")
    return buf.getvalue()


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temp file in the same directory and os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the board is for everyone
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def lock(board_dir: str | Path, timeout: float = 600) -> FileLock:
    Path(board_dir).mkdir(parents=True, exist_ok=True)
    return FileLock(str(Path(board_dir) / LOCK), timeout=timeout)


def update(board_dir: str | Path, new_rows: pd.DataFrame | Iterable[pd.DataFrame],
           figures: bool = True) -> pd.DataFrame:
    """Merge rows into the board under its lock, write atomically, regenerate the README."""
    if not isinstance(new_rows, pd.DataFrame):
        parts = [f for f in new_rows if f is not None and len(f)]
        if not parts:
            return read_results(board_dir)
        new_rows = pd.concat(parts, ignore_index=True)
    board_dir = Path(board_dir)
    with lock(board_dir):
        merged = merge(read_results(board_dir), new_rows)
        text = results_text(merged)
        path = board_dir / RESULTS
        if not path.is_file() or path.read_text() != text:
            atomic_write(path, text)
        generate(board_dir, merged, figures=figures)
    return merged


# --------------------------------------------------------------------------- summaries
def read_optimal(board_dir: str | Path) -> pd.DataFrame | None:
    path = Path(board_dir) / OPTIMAL
    if not path.is_file():
        return None
    frame = pd.read_csv(path, dtype={"preset": str, "actions": str}, keep_default_na=False,
                        na_values={"found_steps": [""], "lower_bound": [""]})
    need = ("preset", "case", "found_steps")
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    frame = frame.loc[:, [c for c in frame.columns if c in
                          ("preset", "case", "found_steps", "lower_bound", "certified")]]
    frame["case"] = frame["case"].astype(np.int64)
    frame["found_steps"] = pd.to_numeric(frame["found_steps"], errors="coerce")
    return frame


def board_table(results: pd.DataFrame, optimal: pd.DataFrame | None = None) -> pd.DataFrame:
    """Ranked summary rows (one per submission and track), with gap columns if possible."""
    if results.empty:
        return pd.DataFrame()
    table = evaluate.summarize(results)
    first = results.groupby(["track", "submission"], sort=False).first()
    for col in ("spec", "link", "submission_hash", "suite_hash", "config_hash", "red", "preset",
                "package_version"):
        table[col] = [first.loc[(t, s), col] for t, s in zip(table["track"], table["submission"])]
    if optimal is not None:
        table = _with_gaps(table, results, optimal)
    return evaluate.rank(table)


def _with_gaps(table: pd.DataFrame, results: pd.DataFrame, optimal: pd.DataFrame) -> pd.DataFrame:
    gap_tracks = [name for name in table["track"].unique()
                  if name in TRACKS and TRACKS[name].is_canonical_suite and TRACKS[name].red == "greedy"]
    won = results[results["track"].isin(gap_tracks) & results["outcome"].eq("blue_win")]
    won = won.merge(optimal[["preset", "case", "found_steps"]].dropna(), on=["preset", "case"],
                    how="inner")
    won = won.assign(gap=won["steps"] - won["found_steps"],
                     optimal=won["steps"] <= won["found_steps"])
    g = won.groupby(["track", "submission"]).agg(gap_mean=("gap", "mean"),
                                                  optimal_wins=("optimal", "sum"))
    table = table.merge(g.reset_index(), on=["track", "submission"], how="left")
    applies = table["track"].isin(gap_tracks)
    table.loc[applies, "optimal_wins"] = table.loc[applies, "optimal_wins"].fillna(0)
    return table


def stale_rows(table: pd.DataFrame) -> pd.Series:
    """True where a board row was scored on another suite or configuration than the
    track's current definition (re-submit to refresh it)."""
    from gs_marl import suites

    current = {}
    for name in table["track"].unique():
        if name in TRACKS:
            track = TRACKS[name]
            current[name] = (suites.suite_hash(track.load_suite()), track.config().config_hash())
    return pd.Series([t in current and (sh, ch) != current[t] for t, sh, ch in
                      zip(table["track"], table["suite_hash"], table["config_hash"])],
                     index=table.index)


def changed_rows(table: pd.DataFrame, board_dir: Path) -> pd.Series:
    """True where the row's submission directory (beside the board) no longer has the
    content hash it was scored with. Hashes files only; no submission code runs."""
    from gs_marl.scoring.loading import MANIFEST, hash_directory

    current: dict[str, str | None] = {}
    for spec in table["spec"].unique():
        spec = str(spec)
        directory = board_dir.parent / spec
        ok = spec and not spec.startswith("/") and (directory / MANIFEST).is_file()
        current[spec] = hash_directory(directory) if ok else None
    return pd.Series([current[str(sp)] is not None and current[str(sp)] != h
                      for sp, h in zip(table["spec"], table["submission_hash"])], index=table.index)


# --------------------------------------------------------------------------- README
def markdown_tables(table: pd.DataFrame, board_dir: Path, links: bool = True) -> str:
    if table.empty:
        return "_No results yet: `gs-marl submit SPEC`._\n"
    stale = stale_rows(table)
    changed = changed_rows(table, board_dir)
    has_gap = "gap_mean" in table.columns
    parts = []
    for name in _track_names(table):
        rows = table[table["track"] == name]
        track = TRACKS.get(name)
        parts.append(f"### `{name}`")
        if track is not None:
            parts.append(f"\n{track.description}.\n")
        else:
            parts.append("")
        gap = has_gap and rows["gap_mean"].notna().any() or (
            has_gap and track is not None and track.is_canonical_suite and track.red == "greedy")
        head = ["rank", "submission", "wins", "losses", "draws", "win rate [95% CI]",
                "mean steps to win", "max steps to win"]
        if gap:
            head += ["mean gap to optimal", "optimal-time wins"]
        head += ["content hash"]
        parts.append("| " + " | ".join(head) + " |")
        parts.append("|" + "|".join("---" if i == 1 else "---:" for i in range(len(head))) + "|")
        for idx, r in rows.iterrows():
            n = int(r["n"])
            name_cell = _link(r, board_dir) if links else str(r["submission"])
            if stale[idx]:
                name_cell += " (stale: re-submit)"
            elif changed[idx]:
                name_cell += " (changed since scored: re-submit)"
            cells = [str(int(r["rank"])), name_cell, f"{int(r['wins'])}/{n}",
                     str(int(r["losses"])), str(int(r["draws"])),
                     f"{r['win_rate']:.1%} [{r['win_rate_low']:.1%}, {r['win_rate_high']:.1%}]",
                     _num(r["mean_steps_to_win"], 1), _num(r["max_steps_to_win"], 0)]
            if gap:
                cells += [_num(r.get("gap_mean"), 2), _num(r.get("optimal_wins"), 0)]
            cells.append(f"`{r['submission_hash']}`")
            parts.append("| " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts) + "\n"


def _track_names(table: pd.DataFrame) -> list[str]:
    names = list(table["track"].unique())
    order = {n: i for i, n in enumerate(TRACKS)}
    return sorted(names, key=lambda n: (order.get(n, len(order)), n))


def _link(r, board_dir: Path) -> str:
    name = str(r["submission"])
    if r.get("link"):
        return f"[{name}]({r['link']})"
    spec = str(r.get("spec") or "")
    if spec and not spec.startswith("/") and (board_dir.parent / spec).exists():
        return f"[{name}]({Path(os.path.relpath(board_dir.parent / spec, board_dir)).as_posix()})"
    return name


def _num(value, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)) or pd.isna(value):
        return "-"
    return f"{float(value):.{digits}f}"


def generate(board_dir: str | Path, results: pd.DataFrame | None = None,
             figures: bool = True) -> Path:
    """Write ``README.md`` (and the figures) from the results; returns the README's path."""
    board_dir = Path(board_dir)
    results = read_results(board_dir) if results is None else results
    optimal = read_optimal(board_dir)
    table = board_table(results, optimal)
    figure_lines = []
    if figures and not results.empty:
        from gs_marl.scoring import figures as figs

        for rel, caption in figs.board_figures(results, board_dir / FIGURES, table):
            figure_lines.append(f"**{caption}**\n\n![{caption}]({FIGURES}/{rel})\n")
    lines = [
        "# gs-marl leaderboard",
        "",
        "<!-- generated by `gs-marl board` from results.csv: do not edit by hand -->",
        "",
        "Every submission plays blue against a scripted red on each track; all cases of a "
        "track are one batch in the kernel. Ranked by wins, then by mean steps to win. "
        "`results.csv` holds one row per episode (outcome, steps, final state, blue's "
        "actions, trajectory hash), each stamped with the package version and the hashes of "
        "the suite, the configuration and the submission. Submit with "
        "`gs-marl submit SPEC`; see `docs/leaderboard.md`.",
        "",
    ]
    if optimal is not None:
        lines += ["Optimality gap: steps to win minus the planner's `found_steps` from "
                  f"`{OPTIMAL}`, averaged over the won cases it solved; optimal-time wins "
                  "count the cases won in at most the planner's time.", ""]
    lines.append(markdown_tables(table, board_dir))
    lines.append(submissions_section(table, board_dir))
    if figure_lines:
        lines += ["## Figures", ""] + figure_lines
    path = board_dir / README
    text = "\n".join(lines).rstrip() + "\n"
    if not path.is_file() or path.read_text() != text:
        atomic_write(path, text)
    return path


def submissions_section(table: pd.DataFrame, board_dir: Path) -> str:
    """Name, description and authors of each submission, read from its manifest when the
    spec is a directory beside the board (TOML only: no submission code runs)."""
    if table.empty:
        return ""
    from gs_marl.scoring.loading import SubmissionError, read_manifest

    first = table.drop_duplicates("submission").sort_values("submission")
    out = ["## Submissions", "", "| submission | description | authors | spec |", "|---|---|---|---|"]
    for _, r in first.iterrows():
        spec = str(r.get("spec") or "")
        description, authors = "", ""
        directory = board_dir.parent / spec
        if spec and not spec.startswith("/") and directory.is_dir():
            try:
                meta = read_manifest(directory)
                description = meta["description"].replace("|", "/")
                authors = ", ".join(meta["authors"])
            except SubmissionError:
                pass
        out.append(f"| {_link(r, board_dir)} | {description} | {authors} | `{spec}` |")
    return "\n".join(out) + "\n"


def terminal_tables(table: pd.DataFrame) -> str:
    """The board as plain text, one block per track."""
    if table.empty:
        return "no results yet"
    out = []
    for name in _track_names(table):
        rows = table[table["track"] == name]
        view = pd.DataFrame({
            "rank": rows["rank"].astype(int),
            "submission": rows["submission"],
            "wins": [f"{int(w)}/{int(n)}" for w, n in zip(rows["wins"], rows["n"])],
            "losses": rows["losses"].astype(int), "draws": rows["draws"].astype(int),
            "win rate [95% CI]": [f"{p:.1%} [{lo:.1%}, {hi:.1%}]" for p, lo, hi in
                                  zip(rows["win_rate"], rows["win_rate_low"], rows["win_rate_high"])],
            "mean steps": [_num(v, 1) for v in rows["mean_steps_to_win"]],
            "max steps": [_num(v, 0) for v in rows["max_steps_to_win"]],
        })
        if "gap_mean" in rows.columns and rows["gap_mean"].notna().any():
            view["gap"] = [_num(v, 2) for v in rows["gap_mean"]]
            view["optimal"] = [_num(v, 0) for v in rows["optimal_wins"]]
        out.append(f"== {name} ==\n" + view.to_string(index=False))
    return "\n\n".join(out)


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
