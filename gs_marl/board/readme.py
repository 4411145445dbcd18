"""The board's README (Markdown tables, links, the submissions' section, the held-out and red
sections, figures): :func:`readme_text` renders it, :func:`draw_figures` draws the figures,
:func:`generate` does both and writes. The one writer of ``results.csv`` is
:func:`gs_marl.board.commit.commit`.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from gs_marl.board import exploitability, front
from gs_marl.board import figures as figs
from gs_marl.board.store import (
    FIGURES,
    OPTIMAL,
    README,
    VARIANT_CAPTURE,
    read_optimal,
    read_results,
    read_submission_notes,
    read_variant_capture,
)
from gs_marl.board.tables import (
    HELD_OUT_TITLE,
    board_table,
    changed_rows,
    held_out_table,
    held_out_view,
    number_text,
    planner_summary,
    red_rows,
    red_table,
    stale_rows,
    track_names,
)
from gs_marl.io import atomic_write
from gs_marl.scoring.tracks import (
    HELD_OUT_SEED,
    HELD_OUT_SIZE,
    TRACKS,
    is_held_out,
)
from gs_marl.stats import adjacent_separation
from gs_marl.submissions.loading import SubmissionError, read_manifest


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
            f"{number_text(r.mean_steps_of_wins, 1)} | `{r.submission_hash}` |"
        )
    return "\n".join(lines) + "\n"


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
    for name in track_names(table):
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
                number_text(r["mean_steps_to_win"], 1),
                number_text(r["max_steps_to_win"], 0),
            ]
            if gap:
                cells += [number_text(r.get("gap_mean"), 2), number_text(r.get("optimal_wins"), 0)]
            if separation is not None:
                test = separation[idx]
                cells.append("-" if test is None else f"{'yes' if test[1] else 'no'} (p={test[0]:.2g})")
            cells.append(f"`{r['submission_hash']}`")
            parts.append("| " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts) + "\n"


def _link(r, board_dir: Path) -> str:
    name = str(r["submission"])
    if r.get("link"):
        return f"[{name}]({r['link']})"
    spec = str(r.get("spec") or "")
    if spec and not spec.startswith("/") and (board_dir.parent / spec).exists():
        return f"[{name}]({Path(os.path.relpath(board_dir.parent / spec, board_dir)).as_posix()})"
    return name


def generate(board_dir: str | Path, results: pd.DataFrame | None = None, figures: bool = True) -> Path:
    """Write ``README.md`` (and draw the figures) from the results; returns the README's path.
    The caller holds the board's lock or accepts a race (:func:`gs_marl.board.commit.commit`
    is the writer that holds it briefly)."""
    board_dir = Path(board_dir)
    results = read_results(board_dir) if results is None else results
    text = readme_text(board_dir, results, figures)
    if figures:
        draw_figures(board_dir, results)
    path = board_dir / README
    if not path.is_file() or path.read_text() != text:
        atomic_write(path, text)
    return path


def draw_figures(board_dir: str | Path, results: pd.DataFrame) -> None:
    """Draw the board's figures into ``figures/`` (each written atomically, skipped where its
    key says it is up to date), the ones the board no longer shows removed."""
    board_dir = Path(board_dir)
    if results.empty:
        return
    table = board_table(results, read_optimal(board_dir))
    figs.board_figures(results, board_dir / FIGURES, table, front.game_values(board_dir))
    exploitability.front_figure(board_dir, results, board_dir / FIGURES)


def readme_text(
    board_dir: str | Path,
    results: pd.DataFrame | None = None,
    figures: bool = True,
    exploitability_table: pd.DataFrame | None = None,
) -> str:
    """The README that ``results`` (and the files beside them) give, drawing nothing: the
    figures it lists are those :func:`draw_figures` draws. ``exploitability_table``: the
    exploitability track's rows about to be written (default read from the board)."""
    board_dir = Path(board_dir)
    results = read_results(board_dir) if results is None else results
    optimal = read_optimal(board_dir)
    table = board_table(results, optimal)
    figure_lines = []
    if not results.empty:
        # without figures the figures stay on disk, only their drawing is skipped: the README
        # lists those on disk
        jobs = (
            [
                (rel, caption)
                for rel, caption, _ in figs.figure_jobs(
                    results, board_dir / FIGURES, table, front.game_values(board_dir)
                )
            ]
            if figures
            else figs.drawn_figures(results, board_dir / FIGURES, table)
        )
        for rel, caption in jobs:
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
    exploit_section = exploitability.markdown(board_dir, results, exploitability_table)
    if exploit_section:
        lines.append(exploit_section)
    lines.append(submissions_section(_with_red_entries(table, results), board_dir))
    if figure_lines:
        lines += ["## Figures", ""] + figure_lines
    return "\n".join(lines).rstrip() + "\n"


def _with_red_entries(table: pd.DataFrame, results: pd.DataFrame) -> pd.DataFrame:
    """The board table with a line per red submission (name, spec, link) for the
    submissions section."""
    reds = red_rows(results).drop_duplicates("submission")
    if reds.empty:
        return table
    extra = reds.loc[:, ["submission", "spec", "link"]]
    return extra if table.empty else pd.concat([table, extra], ignore_index=True)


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
