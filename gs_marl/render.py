"""Frames from world states: both aircraft, their headings, targeting sectors and trails.

Drawing only, no rules: a frame is made from a (T, 6) array of world states
``(xb, yb, hb, xr, yr, hr)`` (the trail, last row the current poses) and the configuration
(for the sectors' range and half-angle). Frames are drawn with matplotlib's Agg canvas, so
:func:`rgb_frame` never opens a window; :class:`Viewer` is the ``"human"`` window.
"""

from __future__ import annotations

import math

import numpy as np

from gs_marl.config import EngagementConfig

BLUE_COLOR = "#1f5fbf"
RED_COLOR = "#c8312b"
OUTCOME_TEXT = {0: "", 1: "blue wins", 2: "red wins", 3: "draw", 4: "tie"}


def _axes_limits(trail: np.ndarray, config: EngagementConfig) -> tuple[float, float, float, float]:
    xs = np.concatenate([trail[:, 0], trail[:, 3]])
    ys = np.concatenate([trail[:, 1], trail[:, 4]])
    margin = 1.2 * config.targeting_range
    x0, x1 = xs.min() - margin, xs.max() + margin
    y0, y1 = ys.min() - margin, ys.max() + margin
    half = max(x1 - x0, y1 - y0) / 2  # square view, equal scales
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return cx - half, cx + half, cy - half, cy + half


def draw(
    ax, trail, config: EngagementConfig, step: int | None = None, outcome: int = 0, title: str | None = None
) -> None:
    """Draw an engagement on a matplotlib Axes.

    The first call on an Axes creates the artists; later calls move them (much cheaper than
    clearing and redrawing the axes), so one Axes can show a whole game frame by frame.
    """
    from matplotlib.patches import Polygon, Wedge

    trail = np.asarray(trail, dtype=np.float64).reshape(-1, 6)
    artists = getattr(ax, "_gs_marl_artists", None)
    if artists is None:
        ax.set_aspect("equal")
        ax.grid(True, color="#dddddd", linewidth=0.5)
        artists = []
        for color, label in ((BLUE_COLOR, "blue_0"), (RED_COLOR, "red_0")):
            (line,) = ax.plot([], [], color=color, linewidth=1.0, alpha=0.6)
            wedge = ax.add_patch(Wedge((0, 0), 1.0, 0, 1, color=color, alpha=0.18))
            body = ax.add_patch(Polygon(np.zeros((3, 2)), closed=True, color=color, label=label))
            artists.append((line, wedge, body))
        ax.legend(loc="upper right", fontsize=7)
        ax._gs_marl_artists = artists
    x0, x1, y0, y1 = _axes_limits(trail, config)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    size = 0.035 * (x1 - x0)
    half_deg = math.degrees(config.targeting_half_angle)
    for offset, (line, wedge, body) in zip((0, 3), artists):
        line.set_data(trail[:, offset], trail[:, offset + 1])
        x, y, h = trail[-1, offset : offset + 3]
        wedge.set_center((x, y))
        wedge.set_radius(config.targeting_range)
        wedge.set_theta1(math.degrees(h) - half_deg)
        wedge.set_theta2(math.degrees(h) + half_deg)
        c, s = math.cos(h), math.sin(h)
        body.set_xy(
            [
                (x + 1.2 * size * c, y + 1.2 * size * s),
                (x - size * c - 0.6 * size * s, y - size * s + 0.6 * size * c),
                (x - size * c + 0.6 * size * s, y - size * s - 0.6 * size * c),
            ]
        )
    text = title or ""
    if step is not None:
        text = f"{text}  step {step}".strip()
    if OUTCOME_TEXT.get(int(outcome)):
        text = f"{text}: {OUTCOME_TEXT[int(outcome)]}"
    ax.set_title(text, fontsize=9)


class FrameRenderer:
    """Draws frames on one reused Agg figure (cheaper than a new figure per frame)."""

    def __init__(self, size: int = 400) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        self.fig = Figure(figsize=(size / dpi, size / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.1, 0.08, 0.86, 0.84))

    def frame(self, trail, config: EngagementConfig, **kwargs) -> np.ndarray:
        draw(self.ax, trail, config, **kwargs)
        self.canvas.draw()
        return np.array(np.asarray(self.canvas.buffer_rgba())[:, :, :3])


def rgb_frame(
    trail,
    config: EngagementConfig,
    step: int | None = None,
    outcome: int = 0,
    size: int = 400,
    title: str | None = None,
) -> np.ndarray:
    """A ``(size, size, 3)`` uint8 frame of the engagement (no window)."""
    return FrameRenderer(size).frame(trail, config, step=step, outcome=outcome, title=title)


def save_png(path, trail, config: EngagementConfig, **kwargs) -> None:
    """Write :func:`rgb_frame` to a PNG file."""
    import matplotlib.image

    matplotlib.image.imsave(str(path), rgb_frame(trail, config, **kwargs))


class Viewer:
    """The ``"human"`` render mode: one matplotlib window, opened on the first frame."""

    def __init__(self, fps: float = 10) -> None:
        self.fps = fps
        self.fig = None
        self.ax = None

    def show(self, trail, config: EngagementConfig, **kwargs) -> None:
        import matplotlib.pyplot as plt

        if self.fig is None:
            plt.ion()
            self.fig, self.ax = plt.subplots(figsize=(5, 5))
        draw(self.ax, trail, config, **kwargs)
        self.fig.canvas.draw_idle()
        self.fig.canvas.flush_events()
        if plt.get_backend().lower() != "agg":  # headless (Agg): nothing to wait for
            plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self.fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
            self.fig = None
            self.ax = None
