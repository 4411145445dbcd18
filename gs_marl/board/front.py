"""The front: every blue's wins against the greedy shooter beside its losses to the best
response, and the game value of the cases it loses.

A blue is better when it wins more canonical cases against the greedy shooter (the board's
``canonical`` track) and loses fewer to the red that plays to beat it (the exploitability
track). A blue is *on the front* when no other measured blue wins at least as many and loses
at most as many, one of them strictly. A row whose best-response lines did not all replay
(a policy that answers a state differently in play and in the search, such as ``random``)
is *not measured*: its count is a lower bound, never a good figure, and it is neither drawn
nor ranked. The losses are split by ``game_values.csv``: on ``lost`` cases no blue can hold
them; on ``safe`` cases a certified blue holds them, so those losses are the policy's own.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from gs_marl.scoring.figures import BLUE, DRAW, RED, figure_key, save_figure, up_to_date  # noqa: E402

GAME_VALUES = "game_values.csv"
FRONT_FIGURE = "front.png"
COLUMNS = (
    "submission",
    "wins",
    "lost_to_best_response",
    "on_lost",
    "on_safe",
    "on_open",
    "measured",
    "front",
)


def game_values(board_dir: str | Path) -> pd.DataFrame | None:
    """``game_values.csv`` of the board (None without it)."""
    path = Path(board_dir) / GAME_VALUES
    if not path.is_file():
        return None
    return pd.read_csv(path, keep_default_na=False)


def value_counts(values: pd.DataFrame | None) -> dict:
    if values is None:
        return {}
    return {v: int((values["value"] == v).sum()) for v in ("lost", "safe", "open")}


def lost_cases(row) -> set[int] | None:
    """The cases a track row lost (its ``lost_cases``; all of them when it lost every case;
    None for an older row that did not record which)."""
    text = str(getattr(row, "lost_cases", "") or "").strip()
    if text:
        return {int(c) for c in text.split()}
    if int(row.lost) == int(row.cases):
        return set(range(1, int(row.cases) + 1))
    if int(row.lost) == 0:
        return set()
    return None  # an older row: which cases were lost was not recorded


def table(results: pd.DataFrame, exploit: pd.DataFrame, values: pd.DataFrame | None) -> pd.DataFrame:
    """One row per blue of the exploitability track (:data:`COLUMNS`)."""
    canon = results[results["track"] == "canonical"]
    by_value = (
        {}
        if values is None
        else {v: set(values.loc[values["value"] == v, "case"].astype(int)) for v in ("lost", "safe", "open")}
    )
    rows = []
    for r in exploit[exploit["side"] == "blue"].itertuples(index=False):
        mine = canon[canon["submission"] == r.name]
        wins = int((mine["outcome"] == "blue_win").sum()) if len(mine) else None
        measured = str(r.not_replayed).strip() == ""
        cases = lost_cases(r)
        split = {
            v: (len(cases & by_value[v]) if cases is not None and by_value else None)
            for v in ("lost", "safe", "open")
        }
        rows.append((r.name, wins, int(r.lost), split["lost"], split["safe"], split["open"], measured, False))
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    ok = df["measured"] & df["wins"].notna()
    for i in df.index[ok]:
        w, lost = df.at[i, "wins"], df.at[i, "lost_to_best_response"]
        others = df[ok & (df.index != i)]
        dominated = (
            (others["wins"] >= w)
            & (others["lost_to_best_response"] <= lost)
            & ((others["wins"] > w) | (others["lost_to_best_response"] < lost))
        ).any()
        df.at[i, "front"] = not dominated
    return df.sort_values(
        ["measured", "front", "wins"], ascending=[False, False, False], kind="stable"
    ).reset_index(drop=True)


def _cell(v) -> str:
    return "-" if v is None or (isinstance(v, float) and pd.isna(v)) else str(int(v))


def markdown(df: pd.DataFrame, values: pd.DataFrame | None) -> str:
    counts = value_counts(values)
    lines = [
        "### The front",
        "",
        "Wins against the greedy shooter (canonical track) beside the cases lost to the best-response "
        "red; more wins and fewer losses is better. **front**: no other measured blue does at least as "
        "well on both, better on one. A row whose best-response lines did not replay is *not measured*.",
        "",
    ]
    if counts:
        lines += [
            f"Game values (`{GAME_VALUES}`, docs/game_values.md): {counts['lost']} cases proven lost for "
            f"every blue, {counts['safe']} certified safe (a blue exists that no red ever fires on), "
            f"{counts['open']} open. A loss on a safe case is the policy's own.",
            "",
        ]
    lines += [
        "| submission | wins vs greedy shooter | lost to the best response | on lost cases | on safe cases | on open cases | front |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in df.itertuples(index=False):
        lost = (
            f"{r.lost_to_best_response}/80"
            if r.measured
            else f"not measured ({r.lost_to_best_response} replayed)"
        )
        lines.append(
            f"| {r.submission} | {_cell(r.wins)} | {lost} | {_cell(r.on_lost)} | {_cell(r.on_safe)} | "
            f"{_cell(r.on_open)} | {'yes' if r.front else ''} |"
        )
    return "\n".join(lines) + "\n"


def figure(df: pd.DataFrame, path: Path) -> Path:
    """Wins against the greedy shooter (y) against losses to the best response (x, reversed
    so that better is up and right), the front joined."""
    shown = df[df["measured"] & df["wins"].notna()]
    key = figure_key("front", shown)
    if up_to_date(path, key):
        return path
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    on = shown[shown["front"]].sort_values("lost_to_best_response")
    ax.plot(on["lost_to_best_response"], on["wins"], color=DRAW, linewidth=1, zorder=1)
    for (x, y), group in shown.groupby(["lost_to_best_response", "wins"], sort=True):
        ax.scatter(x, y, color=BLUE if group["front"].any() else RED, s=28, zorder=2)
        ax.annotate(
            "\n".join(group["submission"]),
            (x, y),
            fontsize=7,
            xytext=(4, -3),
            textcoords="offset points",
            va="top",
        )
    ax.set_xlim(82, -2)
    ax.set_ylim(-2, 82)
    ax.set_xlabel("canonical cases lost to the best-response red (fewer is better)")
    ax.set_ylabel("canonical cases won against the greedy shooter")
    missing = df.loc[~df["measured"], "submission"].tolist()
    title = "The front: strong and unexploitable"
    if missing:
        title += f" (not measured: {', '.join(missing)})"
    ax.set_title(title, loc="left", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, key)
