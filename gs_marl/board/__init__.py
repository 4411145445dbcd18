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

The held-out table (:func:`held_out_table`): per submission its win rate on each
``held-out@VARIANT`` track, the mean over the variants other than the one it was trained for
(the rows' ``trained_variant``), and the generalisation gap (its trained variant's win rate
minus that mean). If ``variant_capture.csv`` (``baselines/planner/variant_capture.py``: the
planner on the first cases of each variant's held-out suite) sits beside ``results.csv``, the
table gains the mean steps to win minus the planner's ``found_steps`` over the held-out
variants' won sample cases, and a table of the planner's own results per variant.

Red submissions (manifest ``side = "red"``) are scored against the field of blue
submissions: every blue with rows on the ``canonical`` track, loaded from its recorded spec,
plays the canonical cases against the red. Their rows (``side`` red, track
:data:`~gs_marl.scoring.tracks.RED_FIELD`, ``blue`` naming the blue) stay out of the blue
tables; :func:`red_table` summarises them for the README's red table.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from gs_marl import suites
from gs_marl.board import exploitability
from gs_marl.io import BOARD_LOCK, atomic_write, lock
from gs_marl.scoring import evaluate
from gs_marl.scoring import figures as figs
from gs_marl.scoring.evaluate import ROW_COLUMNS
from gs_marl.scoring.tracks import (
    CUSTOM,
    HELD_OUT_SEED,
    HELD_OUT_SIZE,
    TRACKS,
    Track,
    board_tracks,
    get_track,
    is_held_out,
    variant_ids_by_hash,
)
from gs_marl.stats import adjacent_separation
from gs_marl.submissions.loading import MANIFEST, SubmissionError, hash_directory, read_manifest
from gs_marl.variants import get_variant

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
    frame = with_variant_columns(frame)
    missing = [c for c in ROW_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    for col in _INT_COLUMNS:
        frame[col] = frame[col].astype(np.int64)
    for col in _FLOAT_COLUMNS:
        frame[col] = frame[col].astype(np.float64)
    return frame.loc[:, list(ROW_COLUMNS)]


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


def merge(existing: pd.DataFrame, new: pd.DataFrame) -> pd.DataFrame:
    """``existing`` with every (submission, track) present in ``new`` replaced by ``new``'s rows."""
    new = new.loc[:, list(ROW_COLUMNS)]
    keys = set(zip(new["submission"], new["track"]))
    keep = [(s, t) not in keys for s, t in zip(existing["submission"], existing["track"])]
    frames = [f for f in (existing.loc[keep], new) if len(f)]
    out = pd.concat(frames, ignore_index=True) if frames else new.iloc[:0]
    return _ordered(out)


def _ordered(frame: pd.DataFrame) -> pd.DataFrame:
    order = {name: i for i, name in enumerate(board_tracks())}
    key = frame["track"].map(lambda t: order.get(t, len(order)))
    return (
        frame.assign(_track_order=key)
        .sort_values(["_track_order", "track", "submission", "blue", "case"], kind="mergesort")
        .drop(columns="_track_order")
        .reset_index(drop=True)
    )


def results_text(frame: pd.DataFrame) -> str:
    buf = io.StringIO()
    frame.loc[:, list(ROW_COLUMNS)].to_csv(buf, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    return buf.getvalue()


def update(
    board_dir: str | Path, new_rows: pd.DataFrame | Iterable[pd.DataFrame], figures: bool = True
) -> pd.DataFrame:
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


def red_markdown(results: pd.DataFrame, board_dir: Path) -> str:
    """The README's red table ("" without red submissions)."""
    table = red_table(results)
    if table.empty:
        return ""
    lines = [
        "## Red submissions",
        "",
        "Each red submission plays red on the canonical cases (reference preset) against every "
        "blue submission with rows on the `canonical` track, loaded from its recorded spec. "
        "Ranked by cases won.",
        "",
        "| rank | red | blues faced | cases won | wins per blue | mean steps of wins | content hash |",
        "|---:|---|---:|---:|---|---:|---:|",
    ]
    changed = changed_rows(table, board_dir)  # the red's own directory, by content hash
    for rank, r in enumerate(table.itertuples(index=False), start=1):
        name = _link(pd.Series(r._asdict()), board_dir)
        if changed.iloc[rank - 1]:
            name += " (changed since scored: re-submit)"
        elif r.field_changed:
            name += " (blue field changed since scored: re-submit)"
        per_blue = ", ".join(f"{b} {w}/{n}" for b, (w, n) in r.per_blue.items())
        lines.append(
            f"| {rank} | {name} | {r.blues} | {r.wins}/{r.n} | {per_blue} | "
            f"{_num(r.mean_steps_of_wins, 1)} | `{r.submission_hash}` |"
        )
    return "\n".join(lines) + "\n"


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


# --------------------------------------------------------------------------- README
def markdown_tables(
    table: pd.DataFrame, board_dir: Path, links: bool = True, results: pd.DataFrame | None = None
) -> str:
    """The track tables; given the ``results`` rows, each entry also says whether its wins
    are separated from the next-ranked entry's (exact McNemar on the paired cases)."""
    if table.empty:
        return "_No results yet: `gs-marl submit SPEC`._\n"

    separation = adjacent_separation(table, results) if results is not None else None
    stale = stale_rows(table)
    changed = changed_rows(table, board_dir)
    has_gap = "gap_mean" in table.columns
    parts = []
    for name in _track_names(table):
        if is_held_out(name):
            continue  # one table for the family: held_out_markdown
        rows = table[table["track"] == name]
        track = TRACKS.get(name)
        parts.append(f"### `{name}`")
        if track is not None:
            parts.append(f"\n{track.description}.\n")
        else:
            parts.append("")
        gap = (
            has_gap
            and rows["gap_mean"].notna().any()
            or (has_gap and track is not None and track.is_canonical_suite and track.red == "greedy")
        )
        head = [
            "rank",
            "submission",
            "wins",
            "losses",
            "draws",
            "win rate [95% CI]",
            "mean steps to win",
            "max steps to win",
        ]
        if gap:
            head += ["mean gap to optimal", "optimal-time wins"]
        if separation is not None:
            head += ["separated from next (McNemar p)"]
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
            cells = [
                str(int(r["rank"])),
                name_cell,
                f"{int(r['wins'])}/{n}",
                str(int(r["losses"])),
                str(int(r["draws"])),
                f"{r['win_rate']:.1%} [{r['win_rate_low']:.1%}, {r['win_rate_high']:.1%}]",
                _num(r["mean_steps_to_win"], 1),
                _num(r["max_steps_to_win"], 0),
            ]
            if gap:
                cells += [_num(r.get("gap_mean"), 2), _num(r.get("optimal_wins"), 0)]
            if separation is not None:
                test = separation[idx]
                cells.append("-" if test is None else f"{'yes' if test[1] else 'no'} (p={test[0]:.2g})")
            cells.append(f"`{r['submission_hash']}`")
            parts.append("| " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts) + "\n"


def _track_names(table: pd.DataFrame) -> list[str]:
    names = list(table["track"].unique())
    order = {n: i for i, n in enumerate(board_tracks())}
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


def generate(board_dir: str | Path, results: pd.DataFrame | None = None, figures: bool = True) -> Path:
    """Write ``README.md`` (and the figures) from the results; returns the README's path."""
    board_dir = Path(board_dir)
    results = read_results(board_dir) if results is None else results
    optimal = read_optimal(board_dir)
    table = board_table(results, optimal)
    figure_lines = []
    if figures and not results.empty:
        for rel, caption in figs.board_figures(results, board_dir / FIGURES, table):
            figure_lines.append(f"**{caption}**\n\n![{caption}]({FIGURES}/{rel})\n")
    lines = [
        "# gs-marl leaderboard",
        "",
        "<!-- generated by `gs-marl board` from results.csv: do not edit by hand -->",
        "",
        "Every blue submission plays against a scripted red on each track (red submissions "
        "play the blue field: the red table); all cases of a "
        "track are one batch in the kernel. Ranked by wins, then by mean steps to win. "
        "`results.csv` holds one row per episode (outcome, steps, final state, blue's "
        "actions, trajectory hash), each stamped with the package version and the hashes of "
        "the suite, the configuration and the submission. Submit with "
        "`gs-marl submit SPEC`; see `docs/leaderboard.md`.",
        "",
    ]
    if optimal is not None:
        lines += [
            "Optimality gap: steps to win minus the planner's `found_steps` from "
            f"`{OPTIMAL}`, averaged over the won cases it solved; optimal-time wins "
            "count the cases won in at most the planner's time.",
            "",
        ]
    lines.append(markdown_tables(table, board_dir, results=results))
    held = held_out_markdown(results, table, board_dir, read_variant_capture(board_dir))
    if held:
        lines.append(held)
    reds = red_markdown(results, board_dir)
    if reds:
        lines.append(reds)

    exploit_section = exploitability.markdown(board_dir)
    if exploit_section:
        lines.append(exploit_section)
    lines.append(submissions_section(_with_red_entries(table, results), board_dir))
    if figure_lines:
        lines += ["## Figures", ""] + figure_lines
    path = board_dir / README
    text = "\n".join(lines).rstrip() + "\n"
    if not path.is_file() or path.read_text() != text:
        atomic_write(path, text)
    return path


def _with_red_entries(table: pd.DataFrame, results: pd.DataFrame) -> pd.DataFrame:
    """The board table with a line per red submission (name, spec, link) for the
    submissions section."""
    reds = red_rows(results).drop_duplicates("submission")
    if reds.empty:
        return table
    extra = reds.loc[:, ["submission", "spec", "link"]]
    return extra if table.empty else pd.concat([table, extra], ignore_index=True)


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
    if merged or path.is_file():
        text = json.dumps(dict(sorted(merged.items())), indent=1) + "\n"
        if not path.is_file() or path.read_text() != text:
            atomic_write(path, text)


def submissions_section(table: pd.DataFrame, board_dir: Path) -> str:
    """Name, description and authors of each submission: as recorded at submission
    (:func:`read_submission_notes`), else read from its manifest when the spec is a
    directory beside the board (TOML only: no submission code runs)."""
    if table.empty:
        return ""

    notes = read_submission_notes(board_dir)
    first = table.drop_duplicates("submission").sort_values("submission")
    out = ["## Submissions", "", "| submission | description | authors | spec |", "|---|---|---|---|"]
    for _, r in first.iterrows():
        spec = str(r.get("spec") or "")
        note = notes.get(str(r["submission"]))
        description, authors = "", ""
        if note is not None:
            description = note["description"].replace("|", "/")
            authors = ", ".join(note["authors"])
        directory = board_dir.parent / spec
        if note is None and spec and not spec.startswith("/") and directory.is_dir():
            try:
                meta = read_manifest(directory)
                description = meta["description"].replace("|", "/")
                authors = ", ".join(meta["authors"])
            except SubmissionError:
                pass
        out.append(f"| {_link(r, board_dir)} | {description} | {authors} | `{spec}` |")
    return "\n".join(out) + "\n"


def terminal_tables(
    table: pd.DataFrame, results: pd.DataFrame | None = None, capture: pd.DataFrame | None = None
) -> str:
    """The board as plain text, one block per track (and the held-out table, given the
    rows and, for its planner columns, :func:`read_variant_capture`)."""
    reds = red_table(results) if results is not None else pd.DataFrame()
    if table.empty and reds.empty:
        return "no results yet"
    out = []
    for name in _track_names(table) if not table.empty else []:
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
                "mean steps": [_num(v, 1) for v in rows["mean_steps_to_win"]],
                "max steps": [_num(v, 0) for v in rows["max_steps_to_win"]],
            }
        )
        if "gap_mean" in rows.columns and rows["gap_mean"].notna().any():
            view["gap"] = [_num(v, 2) for v in rows["gap_mean"]]
            view["optimal"] = [_num(v, 0) for v in rows["optimal_wins"]]
        out.append(f"== {name} ==\n" + view.to_string(index=False))
    held = held_out_table(results, capture) if results is not None else pd.DataFrame()
    if not held.empty:
        out.append(f"== {HELD_OUT_TITLE} ==\n" + held_out_view(held, markdown=False).to_string(index=False))
        planner_rows = planner_summary(capture)
        if not planner_rows.empty:
            out.append(
                "== the planner on each variant's held-out sample ==\n" + planner_rows.to_string(index=False)
            )
    if not reds.empty:
        view = pd.DataFrame(
            {
                "red": reds["submission"],
                "blues": reds["blues"],
                "cases won": [f"{w}/{n}" for w, n in zip(reds["wins"], reds["n"])],
                "mean steps": [_num(v, 1) for v in reds["mean_steps_of_wins"]],
                "wins per blue": [
                    ", ".join(f"{b} {w}/{n}" for b, (w, n) in p.items()) for p in reds["per_blue"]
                ],
            }
        )
        out.append(
            "== red submissions (against the blue field, canonical cases) ==\n" + view.to_string(index=False)
        )
    return "\n\n".join(out)


# --------------------------------------------------------------------------- held-out
HELD_OUT_TITLE = "held-out variants"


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
    for name in sorted(held["track"].unique(), key=_track_order):
        vid = held.loc[held["track"] == name, "variant"].iloc[0]
        out.setdefault(vid, name.partition("@")[2])
    return out


def _track_order(name: str):
    order = {n: i for i, n in enumerate(board_tracks())}
    return (order.get(name, len(order)), name)


def held_out_view(table: pd.DataFrame, markdown: bool = True) -> pd.DataFrame:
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
        label = "steps over planner (upper bound)" if markdown else "over planner"
        view[label] = [
            f"{_num(g, 2)} ({n})" if n else "-" for g, n in zip(table["planner_gap"], table["planner_cases"])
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
                "mean found steps": _num(found.mean(), 2),
                "max": _num(found.max(), 0),
                "kind": kind,
            }
        )
    return pd.DataFrame(out)


def held_out_markdown(
    results: pd.DataFrame, table: pd.DataFrame, board_dir: Path, capture: pd.DataFrame | None = None
) -> str:
    """The held-out section of the README ("" without held-out rows)."""
    held = held_out_table(results, capture)
    if held.empty:
        return ""

    stale = table[table["track"].map(is_held_out)]
    stale_subs = set(stale.loc[stale_rows(stale), "submission"]) if len(stale) else set()
    view = held_out_view(held)
    view["submission"] = [s + (" (stale: re-submit)" if s in stale_subs else "") for s in view["submission"]]
    parts = [
        f"### {HELD_OUT_TITLE} (`held-out@VARIANT`)",
        "",
        f"Each submission on every registered variant: `suites.fair({HELD_OUT_SIZE}, "
        f"seed={HELD_OUT_SEED})` drawn and played under the variant's rules, "
        f"greedy-shooter red, observation noise seeded with {HELD_OUT_SEED}. Win rates "
        "in %; `*` marks the variant the submission was trained for (its manifest's "
        "`variant`), whose win rate is `trained`; `held-out mean` is the mean over the "
        "other variants and `gap` is trained minus held-out mean (percentage points).",
    ]
    if "planner_gap" in held.columns:
        parts[-1] += (
            " `steps over planner`: mean steps to win minus the planner's steps "
            f"(`{VARIANT_CAPTURE}`, upper bounds unless certified) over the won "
            "cases of the planner's sample on the held-out variants where its model "
            "applies (how many in brackets)."
        )
    parts.append("")
    parts.append(_markdown(view))
    summary = planner_summary(capture)
    if not summary.empty:
        parts += [
            "",
            f"The planner on each variant's sample (`{VARIANT_CAPTURE}`; "
            "`python baselines/planner/variant_capture.py`): its wins there are the "
            "best known win rate.",
            "",
            _markdown(summary),
        ]
    return "\n".join(parts) + "\n"


def _markdown(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    lines = [
        "| " + " | ".join(cols) + " |",
        "|"
        + "|".join("---" if c in ("submission", "trained for", "variant", "kind") else "---:" for c in cols)
        + "|",
    ]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return "\n".join(lines)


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
