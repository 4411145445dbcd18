"""Board figures (matplotlib, Agg, PNG): per-case outcome heatmaps and trajectory plots.

Trajectories are drawn in the style of the paper's figures: one marker per step, blue for
the learner and red for the greedy shooter, the start circled, small arrows for the
headings, and the winner's targeting sector at the end. They are re-played from the
actions recorded in ``results.csv``: no submission code runs when the board is drawn.
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch, Wedge  # noqa: E402

from gs_marl.config import EngagementConfig  # noqa: E402
from gs_marl.io import atomic_write
from gs_marl.kernel import Outcome  # noqa: E402
from gs_marl.scoring import evaluate  # noqa: E402
from gs_marl.scoring.tracks import TRACKS  # noqa: E402

#: The canonical cases the paper's figures show (docs/rules.md, "The canonical 80-initialization suite").
PAPER_CASES = (2, 11, 21, 25, 26, 41, 46, 47, 51, 56, 71)
BLUE = "#1f5fbf"
RED = "#c8282d"
DRAW = "#c9c9c9"
OUTCOME_CODES = {"blue_win": 0, "red_win": 1, "draw": 2}
#: Heatmaps are drawn for tracks with at most this many cases.
HEATMAP_MAX_CASES = 100
#: Trajectory grids are drawn for this many submissions, best on the canonical track first
#: (any other: ``gs-marl show SPEC --case N``).
TRAJECTORY_SUBMISSIONS = 6
DPI = 110


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "x"


def outcome_heatmap(results: pd.DataFrame, track: str, order: list[str], path: Path) -> Path:
    """Submissions (rows, board order) x cases (columns), coloured by outcome."""
    rows = results[results["track"] == track]
    key = _key("heatmap", track, order, rows[["submission", "case", "outcome"]])
    if _up_to_date(path, key):
        return path
    cases = np.sort(rows["case"].unique())
    grid = np.full((len(order), len(cases)), np.nan)
    index = {c: j for j, c in enumerate(cases)}
    for i, name in enumerate(order):
        sub = rows[rows["submission"] == name]
        for case, outcome in zip(sub["case"], sub["outcome"]):
            grid[i, index[case]] = OUTCOME_CODES[outcome]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.12 * len(cases) + 2.5), 0.38 * len(order) + 1.3))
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
    return _save(fig, path, key)


RED_LABELS = {"greedy": "red (greedy shooter)", "lead-pursuit": "red (lead pursuit)"}


def draw_engagement(
    ax,
    states: np.ndarray,
    outcome: int,
    steps: int,
    config: EngagementConfig,
    title: str = "",
    red: str = "greedy",
) -> None:
    """One game on ``ax``: ``states`` is (T + 1, 6), start first."""
    states = np.asarray(states)[: steps + 1]
    xb, yb, hb, xr, yr, hr = (states[:, k] for k in range(6))
    scale = 0.045
    for x, y, h, colour, label in (
        (xb, yb, hb, BLUE, "blue (learner)"),
        (xr, yr, hr, RED, RED_LABELS.get(red, f"red ({red})")),
    ):
        ax.plot(x, y, "-", color=colour, linewidth=0.6, alpha=0.5)
        ax.plot(x, y, "o", color=colour, markersize=2.6, label=label)
        ax.quiver(
            x,
            y,
            np.cos(h),
            np.sin(h),
            color=colour,
            angles="xy",
            scale_units="xy",
            scale=1 / scale,
            width=0.004,
            headwidth=3,
            headlength=3,
            alpha=0.8,
        )
        ax.plot(x[0], y[0], "o", markersize=8, markerfacecolor="none", markeredgecolor=colour)
    winner = {int(Outcome.BLUE_WIN): (xb, yb, hb, BLUE), int(Outcome.RED_WIN): (xr, yr, hr, RED)}
    if int(outcome) in winner:
        x, y, h, colour = winner[int(outcome)]
        half = math.degrees(config.targeting_half_angle)
        ax.add_patch(
            Wedge(
                (x[-1], y[-1]),
                config.targeting_range,
                math.degrees(h[-1]) - half,
                math.degrees(h[-1]) + half,
                color=colour,
                alpha=0.18,
                linewidth=0,
            )
        )
    name = {1: "blue wins", 2: "red wins", 3: "draw"}.get(int(outcome), "in play")
    ax.set_title(
        f"{title}{' — ' if title else ''}{name} in {steps}" if title else f"{name} in {steps}", fontsize=9
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.tick_params(labelsize=7)
    ax.grid(True, linewidth=0.3, alpha=0.5)


def trajectory_grid(
    results: pd.DataFrame, submission: str, track_name: str, path: Path, cases=PAPER_CASES
) -> Path | None:
    """The chosen cases of one submission on one track, re-played from the recorded actions."""
    track = TRACKS[track_name]
    rows = results[(results["submission"] == submission) & (results["track"] == track_name)]
    rows = rows[rows["case"].isin(cases)].sort_values("case")
    if rows.empty:
        return None
    key = _key("trajectories", submission, track_name, rows[["case", "blue_actions", "trajectory_hash"]])
    if _up_to_date(path, key):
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
    return _save(fig, path, key)


def single_engagement(
    states: np.ndarray,
    outcome: int,
    steps: int,
    config: EngagementConfig,
    title: str,
    path: Path,
    red: str = "greedy",
) -> Path:
    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    draw_engagement(ax, states, outcome, steps, config, title=title, red=red)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def board_figures(results: pd.DataFrame, figure_dir: Path, table: pd.DataFrame):
    """Draw every board figure; return ``(path relative to figure_dir, caption)`` pairs."""
    import sys

    from tqdm import tqdm

    figure_dir.mkdir(parents=True, exist_ok=True)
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
                lambda t=track, o=order, n=name: outcome_heatmap(results, t, o, figure_dir / n),
            )
        )
    if "canonical" in set(results["track"]):
        order = list(table.loc[table["track"] == "canonical", "submission"])
        for submission in order[:TRAJECTORY_SUBMISSIONS]:
            name = f"trajectories_{slug(submission)}_canonical.png"
            jobs.append(
                (
                    name,
                    f"{submission}: canonical cases {', '.join(map(str, PAPER_CASES))}",
                    lambda s=submission, n=name: trajectory_grid(results, s, "canonical", figure_dir / n),
                )
            )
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
            old.unlink()
    return out


#: Bump to redraw every figure when the drawing code changes.
STYLE_VERSION = "1"
_KEY_FIELD = "gs-marl-key"


def _key(*parts) -> str:
    """Hash of everything a figure is drawn from, stored in the PNG to skip redrawing it."""
    h = hashlib.sha256(STYLE_VERSION.encode())
    for part in parts:
        if isinstance(part, pd.DataFrame):
            h.update(part.to_csv(index=False).encode())
        else:
            h.update(repr(part).encode())
    return h.hexdigest()[:16]


def _up_to_date(path: Path, key: str) -> bool:
    if not path.is_file():
        return False
    try:
        from PIL import Image

        with Image.open(path) as im:
            return im.text.get(_KEY_FIELD) == key
    except Exception:
        return False


def _save(fig, path: Path, key: str | None = None) -> Path:
    import io

    buf = io.BytesIO()
    # No timestamp: identical inputs give identical bytes. The key lets a later board skip it.
    metadata = {"Software": None}
    if key:
        metadata[_KEY_FIELD] = key
    fig.savefig(buf, format="png", dpi=DPI, metadata=metadata)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
    return path
