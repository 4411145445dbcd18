"""``gs-marl report SWEEP_DIR``: a sweep's rows as tables and figures across seeds.

An entry's score on a task is its win rate over the cases of one cell; a run is a seed and a
task is a track under one variant (the rows' ``track``, ``fair-100@fast-red``). From the
score matrices (:func:`score_matrices`) the report writes, under ``--out``
(default ``SWEEP_DIR/report``):

- ``aggregates.csv``: per entry, IQM, mean, median and optimality gap with stratified
  bootstrap 95% intervals (:mod:`gs_marl.stats`, rliable's definitions);
- ``per_task.csv``: per entry and task, the mean, min and max win rate over seeds;
- ``improvement.csv``: the probability of improvement of every entry over every other, with
  its interval;
- ``paired.csv``: every pair of entries on the starts both played (the same track, variant,
  seed and case, checked by suite hash): an exact McNemar test on wins and a paired
  bootstrap on steps to win over the cases both won;
- ``report.md``: those tables in Markdown; ``aggregates.png``, ``profiles.png`` (performance
  profiles with their bands) and ``improvement.png``;
- ``marl_eval.json``: the rows in marl-eval's raw-data layout (:func:`marl_eval_json`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from gs_marl import stats
from gs_marl.sweep.store import read_failures, read_rows

#: marl-eval's layout: environment -> task -> algorithm -> run -> step_k / absolute_metrics.
MARL_EVAL_ENVIRONMENT = "gs_marl"
ABSOLUTE_METRICS = "absolute_metrics"
PROFILE_TAUS = np.linspace(0.0, 1.0, 101)


# --------------------------------------------------------------------------- scores
def cell_scores(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per (entry, seed, task): ``win_rate``, ``n`` cases, ``mean_steps_to_win``."""
    cells = rows.drop_duplicates(["entry", "seed", "track", "cell"])
    twice = cells[cells.duplicated(["entry", "seed", "track"], keep=False)]
    if len(twice):
        first = twice.iloc[0]
        raise ValueError(
            f"entry {first['entry']!r} has {len(twice)} cells for seed {first['seed']} on "
            f"{first['track']} (cells {', '.join(sorted(set(twice['cell'])))[:80]}): two grids in "
            "one sweep directory gave different entries one name; rename one, or use a fresh directory"
        )
    won = rows["outcome"].eq("blue_win")
    frame = rows.assign(win=won, win_steps=rows["steps"].where(won))
    out = (
        frame.groupby(["entry", "seed", "track"], sort=False)
        .agg(win_rate=("win", "mean"), n=("case", "size"), mean_steps_to_win=("win_steps", "mean"))
        .reset_index()
        .rename(columns={"track": "task"})
    )
    return out


def score_matrices(rows: pd.DataFrame) -> tuple[dict[str, np.ndarray], list[str], dict[str, list[int]]]:
    """entry -> ``scores[run, task]`` (win rates), the tasks (columns, shared by all
    entries), entry -> its seeds (rows). Only tasks every entry played are kept, and per
    entry only the seeds it has on every one of them (rliable needs full matrices)."""
    scores = cell_scores(rows)
    entries = list(dict.fromkeys(scores["entry"]))
    task_sets = [set(scores.loc[scores["entry"] == e, "task"]) for e in entries]
    order = list(dict.fromkeys(scores["task"]))
    tasks = [t for t in order if all(t in s for s in task_sets)]
    matrices, seeds = {}, {}
    for entry in entries:
        table = scores[scores["entry"] == entry].pivot(index="seed", columns="task", values="win_rate")
        table = table.reindex(columns=tasks).dropna(axis=0, how="any").sort_index()
        if len(table):
            matrices[entry] = table.to_numpy(np.float64)
            seeds[entry] = [int(s) for s in table.index]
    return matrices, tasks, seeds


# --------------------------------------------------------------------------- tables
def aggregates_table(matrices, seeds, reps: int = stats.DEFAULT_REPS, seed: int = 0) -> pd.DataFrame:
    names = list(stats.AGGREGATES)
    estimates = stats.interval_estimates(matrices, names, reps=reps, seed=seed)
    out = []
    for entry, by_name in estimates.items():
        row = {"entry": entry, "runs": len(seeds[entry]), "tasks": matrices[entry].shape[1]}
        for name in names:
            point, low, high = by_name[name]
            key = name.replace(" ", "_")
            row.update({key: point, f"{key}_low": low, f"{key}_high": high})
        out.append(row)
    table = pd.DataFrame(out)
    return table.sort_values(["IQM", "entry"], ascending=[False, True], kind="mergesort").reset_index(
        drop=True
    )


def per_task_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per task and entry (sorted by name): the win rate's mean, min and max over seeds."""
    scores = cell_scores(rows)
    return (
        scores.groupby(["task", "entry"], sort=True)
        .agg(
            runs=("seed", "size"),
            mean_win_rate=("win_rate", "mean"),
            min_win_rate=("win_rate", "min"),
            max_win_rate=("win_rate", "max"),
            mean_steps_to_win=("mean_steps_to_win", "mean"),
        )
        .reset_index()
    )


def improvement_table(matrices, reps: int = stats.DEFAULT_REPS, seed: int = 0) -> pd.DataFrame:
    out = []
    names = list(matrices)
    for i, x in enumerate(names):
        for j, y in enumerate(names):
            if i == j:
                continue
            point, low, high = stats.probability_of_improvement_interval(
                matrices[x], matrices[y], reps=reps, seed=seed
            )
            out.append({"x": x, "y": y, "p_x_beats_y": point, "low": low, "high": high})
    return pd.DataFrame(out, columns=["x", "y", "p_x_beats_y", "low", "high"])


def paired_table(rows: pd.DataFrame, reps: int = stats.DEFAULT_REPS, seed: int = 0) -> pd.DataFrame:
    """Each pair of entries on the cases both played from the same start: the same track
    (variant included), seed and case, with the same suite hash."""
    keyed = rows.assign(won=rows["outcome"].eq("blue_win"))[
        ["entry", "track", "seed", "case", "suite_hash", "won", "steps"]
    ]
    names = list(dict.fromkeys(rows["entry"]))
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            pair = keyed[keyed["entry"] == a].merge(
                keyed[keyed["entry"] == b], on=["track", "seed", "case", "suite_hash"], suffixes=("_a", "_b")
            )
            test = stats.mcnemar_exact(pair["won_a"], pair["won_b"])
            both = pair[pair["won_a"] & pair["won_b"]]
            steps = stats.paired_bootstrap_steps(both["steps_a"], both["steps_b"], reps=reps, seed=seed)
            out.append(
                {
                    "a": a,
                    "b": b,
                    "cases": test["n"],
                    "a_wins": test["a_wins"],
                    "b_wins": test["b_wins"],
                    "a_only": test["a_only"],
                    "b_only": test["b_only"],
                    "mcnemar_p": test["p"],
                    "both_won": steps["n"],
                    "steps_a_minus_b": steps["mean_difference"],
                    "steps_low": steps["low"],
                    "steps_high": steps["high"],
                    "steps_p": steps["p"],
                }
            )
    return pd.DataFrame(out)


# --------------------------------------------------------------------------- marl-eval
def marl_eval_json(
    rows: pd.DataFrame, environment: str = MARL_EVAL_ENVIRONMENT, step_counts: dict | None = None
) -> dict:
    """The rows in marl-eval's raw-data layout::

        {environment: {task: {algorithm: {run: {
            "step_0": {"step_count": int, "win_rate": [...], "episode_length": [...]},
            "absolute_metrics": {"win_rate": [...], "episode_length": [...]}}}}}}

    task = the rows' ``track`` (variant included), algorithm = ``entry``, run = the seed
    (as a string), names lower-cased (marl-eval lower-cases the names it is asked for). Each
    metric lists one value per case, in case order: ``win_rate`` 1.0 for a blue win and 0.0
    otherwise, ``episode_length`` the steps played. A cell is one evaluation, so each run has
    one logged step, whose ``step_count`` is the training's environment steps
    (``step_counts[(entry, seed)]``, 0 when not given), and its absolute metrics are the
    same episodes."""
    step_counts = step_counts or {}
    out: dict = {environment.lower(): {}}
    env = out[environment.lower()]
    frame = rows.sort_values(["track", "entry", "seed", "case"], kind="mergesort")
    for (track, entry, seed), g in frame.groupby(["track", "entry", "seed"], sort=False):
        metrics = {
            "win_rate": g["outcome"].eq("blue_win").astype(float).tolist(),
            "episode_length": g["steps"].astype(int).tolist(),
        }
        step = {"step_count": int(step_counts.get((entry, int(seed)), 0)), **metrics}
        runs = env.setdefault(str(track).lower(), {}).setdefault(str(entry).lower(), {})
        runs[str(int(seed))] = {"step_0": step, ABSOLUTE_METRICS: {k: list(v) for k, v in metrics.items()}}
    return out


def training_steps(rows: pd.DataFrame, sweep_dir: Path) -> dict:
    """(entry, seed) -> the environment steps of the training run a train cell played (the
    last ``steps`` of its ``log.csv``); absent for other cells."""
    out = {}
    for (entry, seed, spec), _ in rows.groupby(["entry", "seed", "spec"], sort=False):
        log = sweep_dir / Path(str(spec)).parent / "log.csv"
        if str(spec).startswith("runs/") and log.is_file():
            steps = pd.read_csv(log)["steps"]
            if len(steps):
                out[(entry, int(seed))] = int(steps.iloc[-1])
    return out


# --------------------------------------------------------------------------- output
def interval_text(point, low, high, digits: int = 3) -> str:
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def markdown(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join(_cell(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def _cell(value) -> str:
    if isinstance(value, (float, np.floating)):
        return "-" if np.isnan(value) else f"{value:.4g}"
    return str(value)


def report_markdown(
    aggregates, per_task, improvement, paired, tasks, reps: int, cells: int = 0, failed: int = 0
) -> str:
    parts = [
        "# Sweep report",
        "",
        f"Scores: win rate per cell; runs are seeds, tasks the tracks ({', '.join(tasks)}). "
        f"Intervals: 95%, stratified bootstrap ({reps} replicates), percentile method.",
        "",
        f"Cells: {cells} finished, {failed} failed"
        + (" (their tracebacks: failures/CELL.json in the sweep directory)." if failed else "."),
        "",
        "## Aggregates",
        "",
    ]
    view = pd.DataFrame(
        {
            "entry": aggregates["entry"],
            "runs": aggregates["runs"],
            "tasks": aggregates["tasks"],
            **{
                name: [
                    interval_text(r[key], r[f"{key}_low"], r[f"{key}_high"]) for _, r in aggregates.iterrows()
                ]
                for name, key in (
                    ("IQM", "IQM"),
                    ("mean", "mean"),
                    ("median", "median"),
                    ("optimality gap", "optimality_gap"),
                )
            },
        }
    )
    parts += [markdown(view), "## Per task", "", markdown(per_task), "## Probability of improvement", ""]
    if len(improvement):
        parts.append(
            markdown(
                pd.DataFrame(
                    {
                        "X": improvement["x"],
                        "Y": improvement["y"],
                        "P(X > Y)": [
                            interval_text(p, lo, hi)
                            for p, lo, hi in zip(
                                improvement["p_x_beats_y"], improvement["low"], improvement["high"]
                            )
                        ],
                    }
                )
            )
        )
    parts += [
        "## Paired comparisons (same starts)",
        "",
        "`mcnemar_p`: exact McNemar test on the wins (a binomial test on the cases exactly one "
        "of the two won). `steps_a_minus_b`: mean steps to win of A minus B over the cases both "
        "won, with a paired bootstrap interval and p-value.",
        "",
    ]
    if len(paired):
        parts.append(markdown(paired))
    return "\n".join(parts)


def write_figures(matrices, aggregates, improvement, out: Path, reps: int, seed: int) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    names = list(aggregates["entry"])
    fig, axes = plt.subplots(1, 2, figsize=(9, 0.6 * len(names) + 1.6), sharey=True)
    for ax, key in zip(axes, ("IQM", "mean")):
        y = np.arange(len(names))
        point = aggregates[key].to_numpy()
        ax.errorbar(
            point,
            y,
            xerr=[point - aggregates[f"{key}_low"].to_numpy(), aggregates[f"{key}_high"].to_numpy() - point],
            fmt="o",
            capsize=4,
        )
        ax.set_yticks(y, names)
        ax.set_xlim(-0.02, 1.02)
        ax.set_xlabel(f"{key} win rate (95% CI)")
        ax.grid(alpha=0.3)
    axes[0].invert_yaxis()
    fig.tight_layout()
    paths.append(out / "aggregates.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, (name, scores) in enumerate(matrices.items()):
        profile, low, high = stats.performance_profile_band(
            scores, PROFILE_TAUS, reps=min(reps, 2000), seed=seed + i
        )
        ax.plot(PROFILE_TAUS, profile, label=name)
        ax.fill_between(PROFILE_TAUS, low, high, alpha=0.2)
    ax.set_xlabel("win rate threshold tau")
    ax.set_ylabel("fraction of runs x tasks with score > tau")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "profiles.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    if len(improvement):
        fig, ax = plt.subplots(figsize=(6, 0.45 * len(improvement) + 1.2))
        labels = [f"P({x} > {y})" for x, y in zip(improvement["x"], improvement["y"])]
        y = np.arange(len(labels))
        p = improvement["p_x_beats_y"].to_numpy()
        ax.errorbar(
            p,
            y,
            xerr=[p - improvement["low"].to_numpy(), improvement["high"].to_numpy() - p],
            fmt="o",
            capsize=4,
        )
        ax.axvline(0.5, color="grey", ls=":")
        ax.set_yticks(y, labels)
        ax.set_xlim(-0.02, 1.02)
        ax.set_xlabel("probability of improvement (95% CI)")
        ax.invert_yaxis()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        paths.append(out / "improvement.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def build_report(
    sweep_dir: str | Path,
    out: str | Path | None = None,
    reps: int = stats.DEFAULT_REPS,
    seed: int = 0,
    figures: bool = True,
) -> dict[str, Path]:
    """Write the report's files (see the module docstring); return name -> path."""

    sweep_dir = Path(sweep_dir)
    out = Path(out) if out else sweep_dir / "report"
    rows = read_rows(sweep_dir)
    if rows.empty:
        raise ValueError(f"{sweep_dir}: no finished cell (run gs-marl sweep first)")
    out.mkdir(parents=True, exist_ok=True)
    matrices, tasks, seeds = score_matrices(rows)
    aggregates = aggregates_table(matrices, seeds, reps=reps, seed=seed)
    per_task = per_task_table(rows)
    improvement = improvement_table(matrices, reps=reps, seed=seed)
    paired = paired_table(rows, reps=reps, seed=seed)
    written = {}
    for name, frame in (
        ("aggregates.csv", aggregates),
        ("per_task.csv", per_task),
        ("improvement.csv", improvement),
        ("paired.csv", paired),
    ):
        frame.to_csv(out / name, index=False)
        written[name] = out / name

    failed = len(read_failures(sweep_dir))
    text = report_markdown(
        aggregates, per_task, improvement, paired, tasks, reps, cells=rows["cell"].nunique(), failed=failed
    )
    (out / "report.md").write_text(text)
    written["report.md"] = out / "report.md"
    export = marl_eval_json(rows, step_counts=training_steps(rows, sweep_dir))
    (out / "marl_eval.json").write_text(json.dumps(export, indent=1) + "\n")
    written["marl_eval.json"] = out / "marl_eval.json"
    if figures:
        for path in write_figures(matrices, aggregates, improvement, out, reps, seed):
            written[path.name] = path
    return written
