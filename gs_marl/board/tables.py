"""The board's tables, derived from the rows with ``groupby``: the blue board (with the planner's
gap where it applies), the red table, the held-out table, and the plain-text tables of ``gs-marl
board --print``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from gs_marl import suites
from gs_marl.board.store import PLANNED_KINDS, track_for, track_order
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import (
    TRACKS,
    board_tracks,
    is_held_out,
)
from gs_marl.submissions.loading import MANIFEST, hash_directory
from gs_marl.variants import get_variant


def board_table(results: pd.DataFrame, optimal: pd.DataFrame | None = None) -> pd.DataFrame:
    """Ranked summary rows (one per submission and track), with gap columns if possible."""
    results = blue_rows(results)
    if results.empty:
        return pd.DataFrame()
    table = evaluate.summarize(results)
    first = results.groupby(["track", "submission"], sort=False).first()
    for col in (
        "spec",
        "link",
        "submission_hash",
        "suite_hash",
        "config_hash",
        "red",
        "preset",
        "package_version",
    ):
        table[col] = [first.loc[(t, s), col] for t, s in zip(table["track"], table["submission"])]
    if optimal is not None:
        table = _with_gaps(table, results, optimal)
    return evaluate.rank(table)


def blue_rows(results: pd.DataFrame) -> pd.DataFrame:
    """The rows of blue submissions (every board track but the red field)."""
    if "side" not in results.columns:
        return results
    return results[results["side"] != "red"]


def red_rows(results: pd.DataFrame) -> pd.DataFrame:
    """The rows of red submissions: their games against the blue field."""
    if "side" not in results.columns:
        return results.iloc[:0]
    return results[results["side"] == "red"]


def blue_field(results: pd.DataFrame) -> pd.DataFrame:
    """The blue submissions a red is scored against: one row per blue with rows on the
    ``canonical`` track (``submission``, ``spec``, ``submission_hash``), by name."""
    blues = blue_rows(results)
    blues = blues[blues["track"] == "canonical"]
    first = blues.drop_duplicates("submission").sort_values("submission", kind="mergesort")
    return first.loc[:, ["submission", "spec", "submission_hash"]].reset_index(drop=True)


def red_table(results: pd.DataFrame) -> pd.DataFrame:
    """One row per red submission: blues faced, cases won of all its games, wins per blue
    (``{blue: (wins, n)}``), mean steps of its wins, its content hash, and ``field_changed``:
    True when the blue field on the board (names and content hashes) is no longer the one
    it was scored against (re-submit the red to refresh)."""
    reds = red_rows(results)
    if reds.empty:
        return pd.DataFrame()
    field = blue_field(results)
    now = set(zip(field["submission"], field["submission_hash"]))
    out = []
    for name, g in reds.groupby("submission", sort=True):
        won = g["outcome"].eq("red_win")
        per_blue = {
            str(b): (int(gb["outcome"].eq("red_win").sum()), len(gb))
            for b, gb in g.groupby("blue", sort=True)
        }
        faced = set(zip(g["blue"], g["blue_hash"]))
        out.append(
            {
                "submission": name,
                "blues": len(per_blue),
                "wins": int(won.sum()),
                "n": len(g),
                "per_blue": per_blue,
                "mean_steps_of_wins": float(g.loc[won, "steps"].mean()) if won.any() else math.nan,
                "submission_hash": str(g["submission_hash"].iloc[0]),
                "spec": str(g["spec"].iloc[0]),
                "link": str(g["link"].iloc[0]),
                "field_changed": faced != now,
            }
        )
    table = pd.DataFrame(out)
    return table.sort_values(["wins", "submission"], ascending=[False, True], kind="mergesort").reset_index(
        drop=True
    )


def _with_gaps(table: pd.DataFrame, results: pd.DataFrame, optimal: pd.DataFrame) -> pd.DataFrame:
    gap_tracks = [
        name
        for name in table["track"].unique()
        if name in TRACKS and TRACKS[name].is_canonical_suite and TRACKS[name].red == "greedy"
    ]
    won = results[results["track"].isin(gap_tracks) & results["outcome"].eq("blue_win")]
    won = won.merge(optimal[["preset", "case", "found_steps"]].dropna(), on=["preset", "case"], how="inner")
    won = won.assign(gap=won["steps"] - won["found_steps"], optimal=won["steps"] <= won["found_steps"])
    g = won.groupby(["track", "submission"]).agg(gap_mean=("gap", "mean"), optimal_wins=("optimal", "sum"))
    table = table.merge(g.reset_index(), on=["track", "submission"], how="left")
    applies = table["track"].isin(gap_tracks)
    table.loc[applies, "optimal_wins"] = table.loc[applies, "optimal_wins"].fillna(0)
    return table


def stale_rows(table: pd.DataFrame) -> pd.Series:
    """True where a board row was scored on another suite or configuration than the
    track's current definition (re-submit to refresh it)."""

    current = {}
    for name in table["track"].unique():
        track = TRACKS.get(name) or (track_for(name) if is_held_out(name) else None)
        if track is not None:
            current[name] = (suites.suite_hash(track.load_suite()), track.config().config_hash())
    return pd.Series(
        [
            t in current and (sh, ch) != current[t]
            for t, sh, ch in zip(table["track"], table["suite_hash"], table["config_hash"])
        ],
        index=table.index,
    )


def changed_rows(table: pd.DataFrame, board_dir: Path) -> pd.Series:
    """True where the row's submission directory (beside the board) no longer has the
    content hash it was scored with. Hashes files only; no submission code runs."""

    current: dict[str, str | None] = {}
    for spec in table["spec"].unique():
        spec = str(spec)
        directory = board_dir.parent / spec
        ok = spec and not spec.startswith("/") and (directory / MANIFEST).is_file()
        current[spec] = hash_directory(directory) if ok else None
    return pd.Series(
        [
            current[str(sp)] is not None and current[str(sp)] != h
            for sp, h in zip(table["spec"], table["submission_hash"])
        ],
        index=table.index,
    )


def track_names(table: pd.DataFrame) -> list[str]:
    names = list(table["track"].unique())
    order = {n: i for i, n in enumerate(board_tracks())}
    return sorted(names, key=lambda n: (order.get(n, len(order)), n))


def number_text(value, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)) or pd.isna(value):
        return "-"
    return f"{float(value):.{digits}f}"


def text_table(frame: pd.DataFrame) -> str:
    """``frame`` as plain text for a terminal: each column as wide as its header or its widest
    cell, numbers right-aligned and text left-aligned under a header aligned the same way, so
    every header stands over its column, however long the column's cells."""
    cells = {c: [str(v) for v in frame[c]] for c in frame.columns}

    def numeric(col: str) -> bool:
        return all(_NUMBER.fullmatch(v) for v in cells[col])

    widths = {c: max([len(str(c)), *map(len, cells[c])]) for c in frame.columns}
    lines = []
    for row in [list(frame.columns), *zip(*cells.values())] if len(frame) else [list(frame.columns)]:
        parts = [
            f"{str(v):>{widths[c]}}" if numeric(c) else f"{str(v):<{widths[c]}}"
            for c, v in zip(frame.columns, row)
        ]
        lines.append("  ".join(parts).rstrip())
    return "\n".join(lines)


#: a cell that reads as a number (right-aligned): 12, -3.5, 80/80, 99.5*, +0.4, 3.98 (300), -
_NUMBER = re.compile(r"[-+]?[\d.]+(/\d+)?\*?( \(\d+\))?|-|n/a")


def terminal_tables(
    table: pd.DataFrame, results: pd.DataFrame | None = None, capture: pd.DataFrame | None = None
) -> str:
    """The board as plain text, one block per track (and the held-out table, given the
    rows and, for its planner columns, :func:`read_variant_capture`), each column under the
    README's header for it."""
    reds = red_table(results) if results is not None else pd.DataFrame()
    if table.empty and reds.empty:
        return "no results yet"
    out = []
    for name in track_names(table) if not table.empty else []:
        if is_held_out(name):
            continue
        rows = table[table["track"] == name]
        view = pd.DataFrame(
            {
                "rank": rows["rank"].astype(int),
                "submission": rows["submission"],
                "wins": [f"{int(w)}/{int(n)}" for w, n in zip(rows["wins"], rows["n"])],
                "losses": rows["losses"].astype(int),
                "draws": rows["draws"].astype(int),
                "win rate [95% CI]": [
                    f"{p:.1%} [{lo:.1%}, {hi:.1%}]"
                    for p, lo, hi in zip(rows["win_rate"], rows["win_rate_low"], rows["win_rate_high"])
                ],
                "mean steps to win": [number_text(v, 1) for v in rows["mean_steps_to_win"]],
                "max steps to win": [number_text(v, 0) for v in rows["max_steps_to_win"]],
            }
        )
        if "gap_mean" in rows.columns and rows["gap_mean"].notna().any():
            view["mean gap to optimal"] = [number_text(v, 2) for v in rows["gap_mean"]]
            view["optimal-time wins"] = [number_text(v, 0) for v in rows["optimal_wins"]]
        out.append(f"== {name} ==\n" + text_table(view))
    held = held_out_table(results, capture) if results is not None else pd.DataFrame()
    if not held.empty:
        out.append(f"== {HELD_OUT_TITLE} ==\n" + text_table(held_out_view(held)))
        planner_rows = planner_summary(capture)
        if not planner_rows.empty:
            out.append("== the planner on each variant's held-out sample ==\n" + text_table(planner_rows))
    if not reds.empty:
        view = pd.DataFrame(
            {
                "rank": range(1, len(reds) + 1),
                "red": reds["submission"],
                "blues faced": reds["blues"],
                "cases won": [f"{w}/{n}" for w, n in zip(reds["wins"], reds["n"])],
                "mean steps of wins": [number_text(v, 1) for v in reds["mean_steps_of_wins"]],
                "wins per blue": [
                    ", ".join(f"{b} {w}/{n}" for b, (w, n) in p.items()) for p in reds["per_blue"]
                ],
            }
        )
        out.append("== red submissions (against the blue field, canonical cases) ==\n" + text_table(view))
    return "\n\n".join(out)


# --------------------------------------------------------------------------- held-out
HELD_OUT_TITLE = "held-out variants"


def held_out_table(results: pd.DataFrame, capture: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per submission with held-out rows: ``trained_variant``, the win rate on each
    variant (columns ``win:NAME``), ``held_out_mean`` (over the variants other than the
    trained one), ``trained_win_rate``, ``gap`` (trained minus held-out mean) and, with the
    planner's capture table, ``planner_gap`` (mean steps to win minus ``found_steps`` over the
    held-out variants' won sample cases the planner won) with ``planner_cases`` (how many).
    Ranked by held-out mean, then name."""
    held = results[results["track"].map(is_held_out)] if len(results) else results
    if held.empty:
        return pd.DataFrame()
    names = _variant_names(held)
    won = held["outcome"].eq("blue_win")
    rates = held.assign(win=won).groupby(["submission", "variant"])["win"].mean().unstack()
    trained = held.groupby("submission")["trained_variant"].first()
    out = []
    for sub in sorted(rates.index):
        row = {"submission": sub, "trained_variant": trained[sub]}
        for vid, name in names.items():
            row[f"win:{name}"] = rates.loc[sub].get(vid, np.nan)
        others = [rates.loc[sub].get(v, np.nan) for v in names if v != trained[sub]]
        others = [r for r in others if not pd.isna(r)]
        row["held_out_mean"] = float(np.mean(others)) if others else np.nan
        row["held_out_variants"] = len(others)
        row["trained_win_rate"] = rates.loc[sub].get(trained[sub], np.nan)
        row["gap"] = row["trained_win_rate"] - row["held_out_mean"]
        out.append(row)
    table = pd.DataFrame(out)
    if capture is not None:
        planned = capture[capture["kind"].isin(PLANNED_KINDS) & capture["found_steps"].notna()]
        w = held[won & held["variant"].ne(held["trained_variant"])]
        w = w.merge(planned[["variant", "case", "found_steps"]], on=["variant", "case"], how="inner")
        w = w.assign(d=w["steps"] - w["found_steps"])
        g = w.groupby("submission")["d"].agg(["mean", "size"])
        table["planner_gap"] = table["submission"].map(g["mean"])
        table["planner_cases"] = table["submission"].map(g["size"]).fillna(0).astype(np.int64)
    key = table.assign(_m=table["held_out_mean"].fillna(-1))
    key = key.sort_values(["_m", "submission"], ascending=[False, True], kind="mergesort")
    return key.drop(columns="_m").reset_index(drop=True)


def _variant_names(held: pd.DataFrame) -> dict[str, str]:
    """variant id -> name of the held-out tracks present, in track order."""
    out = {}
    for name in sorted(held["track"].unique(), key=track_order):
        vid = held.loc[held["track"] == name, "variant"].iloc[0]
        out.setdefault(vid, name.partition("@")[2])
    return out


def held_out_view(table: pd.DataFrame) -> pd.DataFrame:
    """The held-out table as display strings (the trained variant's cell marked ``*``)."""
    names = {c.partition(":")[2]: c for c in table.columns if c.startswith("win:")}
    ids = {}
    for vid in table["trained_variant"].unique():
        ids[vid] = _name_of(vid)
    view = {
        "rank": list(range(1, len(table) + 1)),
        "submission": list(table["submission"]),
        "trained for": [ids[v] or "?" for v in table["trained_variant"]],
    }
    for name, col in names.items():
        view[name] = [
            _pct(r) + ("*" if ids[t] == name else "") for r, t in zip(table[col], table["trained_variant"])
        ]
    view["held-out mean"] = [_pct(v) for v in table["held_out_mean"]]
    view["trained"] = [_pct(v) for v in table["trained_win_rate"]]
    view["gap"] = [_signed(v) for v in table["gap"]]
    if "planner_gap" in table.columns:
        view["steps over planner (upper bound)"] = [
            f"{number_text(g, 2)} ({n})" if n else "-"
            for g, n in zip(table["planner_gap"], table["planner_cases"])
        ]
    return pd.DataFrame(view)


def _name_of(vid: str) -> str:

    if not vid:
        return ""
    try:
        return get_variant(vid).name
    except ValueError:
        return vid.rsplit("/", 1)[-1]


def _pct(value) -> str:
    return "-" if pd.isna(value) else f"{100 * float(value):.1f}"


def _signed(value) -> str:
    return "-" if pd.isna(value) else f"{100 * float(value):+.1f}"


def planner_summary(capture: pd.DataFrame | None) -> pd.DataFrame:
    """Per variant of ``variant_capture.csv``: the sample's size, the planner's wins there
    (the best known win rate), the mean and max found steps and the kind of the numbers
    (or n/a with the reason)."""
    if capture is None or capture.empty:
        return pd.DataFrame()
    out = []
    for vid, g in capture.groupby("variant", sort=False):
        name = g["name"].iloc[0] or _name_of(vid)
        kinds = g["kind"].value_counts()
        if kinds.get("n/a", 0) == len(g):
            out.append(
                {
                    "variant": name,
                    "sample": len(g),
                    "planner wins": "n/a",
                    "mean found steps": "n/a",
                    "max": "n/a",
                    "kind": "n/a: " + g["note"].iloc[0],
                }
            )
            continue
        found = g["found_steps"].dropna()
        certified = int(kinds.get("certified", 0))
        kind = (
            "certified"
            if certified == len(found)
            else "upper bound" + (f" ({certified} of {len(found)} certified)" if certified else "")
        )
        out.append(
            {
                "variant": name,
                "sample": len(g),
                "planner wins": f"{len(found)}/{len(g)} ({100 * len(found) / len(g):.1f}%)",
                "mean found steps": number_text(found.mean(), 2),
                "max": number_text(found.max(), 0),
                "kind": kind,
            }
        )
    return pd.DataFrame(out)
