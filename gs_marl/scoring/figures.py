"""Figures of engagements (matplotlib, Agg, PNG): one game, or a grid of them, drawn from its states.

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
from matplotlib.patches import Wedge  # noqa: E402

from gs_marl.config import EngagementConfig  # noqa: E402
from gs_marl.io import atomic_write
from gs_marl.kernel import Outcome  # noqa: E402

#: The canonical cases the paper's figures show (docs/rules.md, "The canonical 80-initialization suite").
PAPER_CASES = (2, 11, 21, 25, 26, 41, 46, 47, 51, 56, 71)
BLUE = "#1f5fbf"
RED = "#c8282d"
DRAW = "#c9c9c9"
DPI = 110


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "x"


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
    return save_figure(fig, path)


#: Bump to redraw every figure when the drawing code changes.
STYLE_VERSION = "1"
_KEY_FIELD = "gs-marl-key"


def figure_key(*parts) -> str:
    """Hash of everything a figure is drawn from, stored in the PNG to skip redrawing it."""
    h = hashlib.sha256(STYLE_VERSION.encode())
    for part in parts:
        if isinstance(part, pd.DataFrame):
            h.update(part.to_csv(index=False).encode())
        else:
            h.update(repr(part).encode())
    return h.hexdigest()[:16]


def up_to_date(path: Path, key: str) -> bool:
    if not path.is_file():
        return False
    try:
        from PIL import Image

        with Image.open(path) as im:
            return im.text.get(_KEY_FIELD) == key
    except Exception:
        return False


def save_figure(fig, path: Path, key: str | None = None) -> Path:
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
