"""Statistics across seeds (rliable's estimators) and paired tests on the same starts.

rliable (Agarwal et al., 2021, "Deep Reinforcement Learning at the Edge of the Statistical
Precipice") summarises an entry by a score matrix ``scores[run, task]`` (here a run is a
seed and a task a track, each track under one variant, and the score a win rate). Its
definitions, reproduced here with numpy and scipy:

- the interquartile mean (IQM): the 25% trimmed mean of all ``runs x tasks`` scores
  (``scipy.stats.trim_mean(scores, 0.25, axis=None)``); the mean and the median are those of
  the per-task means, the optimality gap ``gamma - mean(min(score, gamma))``;
- 95% intervals by the **stratified** bootstrap: each replicate redraws the runs with
  replacement within each task, independently across tasks; the interval is the
  percentile interval of the replicates;
- the probability of improvement of X over Y: per task, the Mann-Whitney U of X's runs
  against Y's divided by ``n_x n_y`` (the chance that a run of X beats a run of Y, ties
  counting one half), averaged over tasks; its interval bootstraps X and Y independently,
  each stratified;
- the performance profile: for each threshold ``tau``, the fraction of all runs and tasks
  whose score exceeds ``tau``, with a stratified-bootstrap band.

Beyond rliable, two entries that played the **same starts** (the same cases of the same
track) are compared case by case: :func:`mcnemar_exact` tests the wins (an exact binomial
test on the discordant cases: where exactly one of the two won) and
:func:`paired_bootstrap_steps` the steps to win (the mean difference over the cases both
won, cases redrawn with replacement).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

#: Replicates of the bootstrap by default (rliable's default is 50,000; the estimates here
#: are vectorised, so 10,000 takes well under a second for a grid of a few seeds and tracks).
DEFAULT_REPS = 10_000
CONFIDENCE = 0.95


# --------------------------------------------------------------------------- aggregates


def _scipy_stats():
    """scipy.stats, imported when a statistic needs it (it takes a second to import)."""
    from scipy import stats

    return stats


def iqm(scores) -> float:
    """Interquartile mean: the 25% trimmed mean of every score of the matrix."""
    return float(_scipy_stats().trim_mean(np.asarray(scores, dtype=np.float64), 0.25, axis=None))


def aggregate_mean(scores) -> float:
    """Mean over tasks of each task's mean over runs."""
    return float(np.mean(np.mean(np.asarray(scores, dtype=np.float64), axis=0)))


def aggregate_median(scores) -> float:
    """Median over tasks of each task's mean over runs."""
    return float(np.median(np.mean(np.asarray(scores, dtype=np.float64), axis=0)))


def optimality_gap(scores, gamma: float = 1.0) -> float:
    """How far the scores fall short of ``gamma`` on average (scores above it count as it)."""
    return float(gamma - np.mean(np.minimum(np.asarray(scores, dtype=np.float64), gamma)))


AGGREGATES: dict[str, Callable] = {
    "IQM": iqm,
    "mean": aggregate_mean,
    "median": aggregate_median,
    "optimality gap": optimality_gap,
}


def _batched(name: str, replicates: np.ndarray) -> np.ndarray:
    """An aggregate of every replicate ``replicates[rep, run, task]`` at once."""
    reps = replicates.shape[0]
    if name == "IQM":
        return _scipy_stats().trim_mean(replicates.reshape(reps, -1), 0.25, axis=1)
    if name == "mean":
        return replicates.mean(axis=1).mean(axis=1)
    if name == "median":
        return np.median(replicates.mean(axis=1), axis=1)
    if name == "optimality gap":
        return 1.0 - np.minimum(replicates, 1.0).reshape(reps, -1).mean(axis=1)
    raise KeyError(name)


# --------------------------------------------------------------------------- bootstrap
def stratified_replicates(scores, reps: int = DEFAULT_REPS, rng=0) -> np.ndarray:
    """``reps`` stratified-bootstrap replicates of ``scores[run, task]``: shape
    ``(reps, runs, tasks)``, each task's runs redrawn with replacement on their own."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or scores.size == 0:
        raise ValueError(f"scores must be a non-empty (runs, tasks) matrix, got shape {scores.shape}")
    rng = np.random.default_rng(rng)
    runs, tasks = scores.shape
    rows = rng.integers(0, runs, size=(reps, runs, tasks))
    return scores[rows, np.arange(tasks)[None, None, :]]


def percentile_interval(values, confidence: float = CONFIDENCE) -> tuple[float, float]:
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(np.asarray(values, dtype=np.float64), [tail, 100 - tail])
    return float(low), float(high)


def interval_estimates(
    score_dict: Mapping[str, np.ndarray],
    aggregates=("IQM", "mean"),
    reps: int = DEFAULT_REPS,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> dict[str, dict[str, tuple[float, float, float]]]:
    """entry -> aggregate -> (point estimate, low, high): rliable's
    ``get_interval_estimates`` with the stratified bootstrap and percentile intervals."""
    out: dict[str, dict[str, tuple[float, float, float]]] = {}
    for i, (name, scores) in enumerate(score_dict.items()):
        replicates = stratified_replicates(scores, reps, rng=[seed, i])
        out[name] = {}
        for agg in aggregates:
            low, high = percentile_interval(_batched(agg, replicates), confidence)
            out[name][agg] = (AGGREGATES[agg](scores), low, high)
    return out


# --------------------------------------------------------------------------- improvement
def probability_of_improvement(x, y) -> float:
    """P(X > Y): per task, Mann-Whitney U of X's runs against Y's over ``n_x n_y``, averaged
    over tasks. ``x[run, task]`` and ``y[run, task]`` may have different numbers of runs."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must have the same tasks, got {x.shape[1]} and {y.shape[1]}")
    return float(np.mean(_pairwise_wins(x[None], y[None])[0]))


def _pairwise_wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per replicate and task: the fraction of (run of x, run of y) pairs x wins, ties half.
    ``x[rep, run, task]``, ``y[rep, run, task]``; returns ``[rep, task]``."""
    diff = x[:, :, None, :] - y[:, None, :, :]
    return (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))


def probability_of_improvement_interval(
    x, y, reps: int = DEFAULT_REPS, confidence: float = CONFIDENCE, seed: int = 0
) -> tuple[float, float, float]:
    """(point, low, high): X and Y bootstrapped independently, each stratified by task."""
    rx = stratified_replicates(x, reps, rng=[seed, 0])
    ry = stratified_replicates(y, reps, rng=[seed, 1])
    values = _pairwise_wins(rx, ry).mean(axis=1)
    return (probability_of_improvement(x, y), *percentile_interval(values, confidence))


# --------------------------------------------------------------------------- profiles
def performance_profile(scores, taus) -> np.ndarray:
    """For each ``tau``: the fraction of all (run, task) scores above it."""
    scores = np.asarray(scores, dtype=np.float64)
    taus = np.asarray(taus, dtype=np.float64)
    return (scores.reshape(-1)[None, :] > taus[:, None]).mean(axis=1)


def performance_profile_band(
    scores, taus, reps: int = DEFAULT_REPS, confidence: float = CONFIDENCE, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(profile, low, high) over ``taus``, the band from the stratified bootstrap."""
    taus = np.asarray(taus, dtype=np.float64)
    replicates = stratified_replicates(scores, reps, rng=seed)
    flat = replicates.reshape(replicates.shape[0], -1)
    values = (flat[:, None, :] > taus[None, :, None]).mean(axis=2)  # [rep, tau]
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(values, [tail, 100 - tail], axis=0)
    return performance_profile(scores, taus), low, high


# --------------------------------------------------------------------------- paired
def mcnemar_exact(a_won, b_won) -> dict[str, float]:
    """Exact McNemar test on paired wins (the same cases played by A and B): a two-sided
    binomial test, p = 1/2, on the cases exactly one of them won.

    Returns ``n`` (cases), ``a_wins``, ``b_wins``, ``a_only`` (A won, B did not),
    ``b_only`` and ``p`` (1.0 with no discordant case)."""
    a = np.asarray(a_won, dtype=bool)
    b = np.asarray(b_won, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes must have the same shape, got {a.shape} and {b.shape}")
    a_only = int(np.sum(a & ~b))
    b_only = int(np.sum(~a & b))
    discordant = a_only + b_only
    p = 1.0 if discordant == 0 else float(_scipy_stats().binomtest(a_only, discordant, 0.5).pvalue)
    return {
        "n": int(a.size),
        "a_wins": int(a.sum()),
        "b_wins": int(b.sum()),
        "a_only": a_only,
        "b_only": b_only,
        "p": p,
    }


def paired_bootstrap_steps(
    a_steps, b_steps, reps: int = DEFAULT_REPS, confidence: float = CONFIDENCE, seed: int = 0
) -> dict[str, float]:
    """Mean of ``a_steps - b_steps`` over the paired cases given (the cases both won), with
    a percentile bootstrap interval (cases redrawn with replacement) and a two-sided
    bootstrap p-value for "no difference". Negative: A wins sooner. ``n`` = 0 gives NaNs."""
    a = np.asarray(a_steps, dtype=np.float64)
    b = np.asarray(b_steps, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired steps must have the same shape, got {a.shape} and {b.shape}")
    n = int(a.size)
    if n == 0:
        return {"n": 0, "mean_difference": np.nan, "low": np.nan, "high": np.nan, "p": np.nan}
    d = a - b
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, n, size=(reps, n))].mean(axis=1)
    low, high = percentile_interval(means, confidence)
    p = min(1.0, 2 * min(np.mean(means <= 0), np.mean(means >= 0))) if np.any(d != 0) else 1.0
    return {"n": n, "mean_difference": float(d.mean()), "low": low, "high": high, "p": float(p)}


# --------------------------------------------------------------------------- the board
#: Level at which the board calls two adjacent entries separated.
SEPARATION_ALPHA = 0.05


def adjacent_separation(table, results, alpha: float = SEPARATION_ALPHA):
    """For each row of a ranked board table (``board.board_table``): the exact McNemar test
    of its wins against the next-ranked entry's on the same track, paired by case (the
    same starts; rows of another suite hash are not paired). A Series of ``(p, separated)``
    tuples, ``separated`` being ``p < alpha``; None for the last entry of a track or where no
    case pairs."""
    import pandas as pd

    won = results.assign(won=results["outcome"].eq("blue_win"))
    keyed = {
        key: g[["case", "suite_hash", "won"]] for key, g in won.groupby(["track", "submission"], sort=False)
    }
    out = pd.Series([None] * len(table), index=table.index, dtype=object)
    for _, rows in table.sort_values(["track", "rank"]).groupby("track", sort=False):
        ranked = list(rows.index)
        for this, after in zip(ranked, ranked[1:]):
            track = table.at[this, "track"]
            a = keyed.get((track, table.at[this, "submission"]))
            b = keyed.get((track, table.at[after, "submission"]))
            if a is None or b is None:
                continue
            pair = a.merge(b, on=["case", "suite_hash"], suffixes=("_a", "_b"))
            if len(pair):
                p = mcnemar_exact(pair["won_a"], pair["won_b"])["p"]
                out[this] = (p, p < alpha)
    return out
