"""The board's figures: per-case outcome heatmaps and trajectory grids, in ``leaderboard/figures``.

Trajectories are re-played from the actions recorded in ``results.csv`` (no submission code
runs when the board is drawn) and drawn by :func:`gs_marl.scoring.figures.draw_engagement`.
A figure whose inputs did not change is not drawn again (its PNG carries a key).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from gs_marl.scoring import evaluate  # noqa: E402
from gs_marl.scoring.figures import (  # noqa: E402
    BLUE,
    DRAW,
    PAPER_CASES,
    RED,
    draw_engagement,
    figure_key,
    save_figure,
    slug,
    up_to_date,
)
from gs_marl.scoring.tracks import TRACKS  # noqa: E402

OUTCOME_CODES = {"blue_win": 0, "red_win": 1, "draw": 2}
#: Heatmaps are drawn for tracks with at most this many cases.
HEATMAP_MAX_CASES = 100
#: Trajectory grids are drawn for this many submissions, best on the canonical track first
#: (any other: ``gs-marl show SPEC --case N``).
TRAJECTORY_SUBMISSIONS = 6


#: Colours of the game values of the canonical cases (``game_values.csv``) on its heatmap.
VALUE_COLOURS = {"lost": "#5a0f12", "safe": "#2e8b57", "open": "#f0f0f0"}


def outcome_heatmap(
    results: pd.DataFrame, track: str, order: list[str], path: Path, values: pd.DataFrame | None = None
) -> Path:
    """Submissions (rows, board order) x cases (columns), coloured by outcome; with the
    canonical cases' game ``values``, a strip of them above."""
    rows = results[results["track"] == track]
    parts = ("heatmap", track, order, rows[["submission", "case", "outcome"]])
    key = figure_key(*parts) if values is None else figure_key(*parts, values[["case", "value"]])
    if up_to_date(path, key):
        return path
    cases = np.sort(rows["case"].unique())
    grid = np.full((len(order), len(cases)), np.nan)
    index = {c: j for j, c in enumerate(cases)}
    for i, name in enumerate(order):
        sub = rows[rows["submission"] == name]
        for case, outcome in zip(sub["case"], sub["outcome"]):
            grid[i, index[case]] = OUTCOME_CODES[outcome]
    size = (max(6.0, 0.12 * len(cases) + 2.5), 0.38 * len(order) + 1.3)
    if values is None:
        fig, ax = plt.subplots(figsize=size)
    else:
        fig, (top, ax) = plt.subplots(
            2,
            1,
            figsize=(size[0], size[1] + 0.5),
            sharex=True,
            gridspec_kw={"height_ratios": [1, len(order)]},
        )
        names = list(VALUE_COLOURS)
        by_case = dict(zip(values["case"].astype(int), values["value"]))
        strip = np.array([[names.index(by_case.get(int(c), "open")) for c in cases]])
        top.imshow(strip, cmap=ListedColormap(list(VALUE_COLOURS.values())), vmin=0, vmax=2, aspect="auto")
        top.set_yticks([0], ["game value"])
        top.tick_params(axis="x", length=0)
        top.legend(
            handles=[Patch(color=c, label=v) for v, c in VALUE_COLOURS.items()],
            loc="lower left",
            bbox_to_anchor=(0.0, 1.0),
            ncol=3,
            frameon=False,
            fontsize=8,
        )
    ax.imshow(
        np.ma.masked_invalid(grid),
        cmap=ListedColormap([BLUE, RED, DRAW]),
        vmin=0,
        vmax=2,
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_yticks(range(len(order)), order)
    ticks = [j for j, c in enumerate(cases) if c == cases[0] or c % 10 == 0 or c == cases[-1]]
    ax.set_xticks(ticks, [str(cases[j]) for j in ticks])
    ax.set_xticks(np.arange(-0.5, len(cases)), minor=True)
    ax.set_yticks(np.arange(-0.5, len(order)), minor=True)
    ax.grid(which="minor", color="white", linewidth=0.5)
    ax.tick_params(which="minor", length=0)
    ax.set_xlabel("case")
    ax.set_title(f"Outcome per case, track {track}", loc="left")
    ax.legend(
        handles=[
            Patch(color=BLUE, label="blue wins"),
            Patch(color=RED, label="red wins"),
            Patch(color=DRAW, label="draw"),
        ],
        loc="lower right",
        bbox_to_anchor=(1.0, 1.0),
        ncol=3,
        frameon=False,
        fontsize=8,
    )
    fig.tight_layout()
    return save_figure(fig, path, key)


def trajectory_grid(
    results: pd.DataFrame, submission: str, track_name: str, path: Path, cases=PAPER_CASES
) -> Path | None:
    """The chosen cases of one submission on one track, re-played from the recorded actions."""
    track = TRACKS[track_name]
    rows = results[(results["submission"] == submission) & (results["track"] == track_name)]
    rows = rows[rows["case"].isin(cases)].sort_values("case")
    if rows.empty:
        return None
    key = figure_key(
        "trajectories", submission, track_name, rows[["case", "blue_actions", "trajectory_hash"]]
    )
    if up_to_date(path, key):
        return path
    suite = track.load_suite()
    config = track.config()
    cols = 4
    nrows = math.ceil(len(rows) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.1 * cols, 3.0 * nrows), squeeze=False)
    for ax, (_, row) in zip(axes.flat, rows.iterrows()):
        rollout = evaluate.replay_row(row, track, suite)
        draw_engagement(
            ax,
            rollout.states[:, 0],
            int(rollout.outcome[0]),
            int(rollout.steps[0]),
            config,
            title=f"case {int(row['case'])}",
            red=track.red,
        )
    for ax in list(axes.flat)[len(rows) :]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False, fontsize=8)
    fig.suptitle(f"{submission} on {track_name}: the paper's figure cases", fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return save_figure(fig, path, key)


def figure_jobs(
    results: pd.DataFrame, figure_dir: Path, table: pd.DataFrame, values: pd.DataFrame | None = None
) -> list[tuple[str, str, object]]:
    """The board's figures as ``(file name, caption, draw)`` without drawing any: what the
    README lists is known before a figure is drawn (:func:`gs_marl.board.readme.readme_text`)."""
    jobs = []
    for track in [t for t in TRACKS if t in set(results["track"])]:
        if results.loc[results["track"] == track, "case"].nunique() > HEATMAP_MAX_CASES:
            continue
        order = list(table.loc[table["track"] == track, "submission"])
        name = f"heatmap_{slug(track)}.png"
        jobs.append(
            (
                name,
                f"Outcome per case on {track} (rows in board order)",
                lambda t=track, o=order, n=name: outcome_heatmap(
                    results, t, o, figure_dir / n, values if t == "canonical" else None
                ),
            )
        )
    if "canonical" in set(results["track"]):
        order = list(table.loc[table["track"] == "canonical", "submission"])
        canonical = results[(results["track"] == "canonical") & results["case"].isin(PAPER_CASES)]
        for submission in order[:TRAJECTORY_SUBMISSIONS]:
            if not (canonical["submission"] == submission).any():
                continue  # no paper case on the track: trajectory_grid draws nothing
            name = f"trajectories_{slug(submission)}_canonical.png"
            jobs.append(
                (
                    name,
                    f"{submission}: canonical cases {', '.join(map(str, PAPER_CASES))}",
                    lambda s=submission, n=name: trajectory_grid(results, s, "canonical", figure_dir / n),
                )
            )
    return jobs


def board_figures(
    results: pd.DataFrame, figure_dir: Path, table: pd.DataFrame, values: pd.DataFrame | None = None
):
    """Draw every board figure; return ``(path relative to figure_dir, caption)`` pairs."""
    figure_dir.mkdir(parents=True, exist_ok=True)
    jobs = figure_jobs(results, figure_dir, table, values)
    out = []
    for name, caption, draw in tqdm(
        jobs, desc="figures", unit="fig", leave=False, file=sys.stderr, disable=None
    ):
        if draw() is not None:
            out.append((name, caption))
    # Figures this board no longer shows (a submission fell out of the top) are removed.
    drawn = {name for name, _ in out}
    for old in list(figure_dir.glob("heatmap_*.png")) + list(figure_dir.glob("trajectories_*.png")):
        if old.name not in drawn:
            old.unlink(missing_ok=True)
    return out


def drawn_figures(results: pd.DataFrame, figure_dir: Path, table: pd.DataFrame) -> list[tuple[str, str]]:
    """The ``(file name, caption)`` pairs of :func:`board_figures` already on disk, drawn by
    an earlier ``gs-marl board``: what the README shows when the figures are not redrawn."""
    return [(n, c) for n, c, _ in figure_jobs(results, figure_dir, table) if (figure_dir / n).is_file()]
