"""gs_marl.stats: rliable's estimators (IQM, stratified bootstrap, probability of
improvement, performance profiles) and the paired tests, on data whose answers are known;
and against rliable itself where it imports."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as scipy_stats

from gs_marl import stats

RNG = np.random.default_rng(7)
#: Two entries, 5 runs x 3 tasks of win rates (the shape of a sweep's score matrix).
SCORES_X = RNG.uniform(0.3, 1.0, size=(5, 3))
SCORES_Y = RNG.uniform(0.0, 0.8, size=(5, 3))


# --------------------------------------------------------------------------- aggregates
def test_iqm_is_the_mean_of_the_middle_half():
    scores = np.arange(1.0, 9.0).reshape(4, 2)  # 1..8: the middle half is 3, 4, 5, 6
    assert stats.iqm(scores) == pytest.approx(4.5)
    # one outlier moves the mean but not the IQM
    spiked = scores.copy()
    spiked[3, 1] = 1000.0  # the largest score, 8, becomes an outlier
    assert stats.iqm(spiked) == pytest.approx(4.5)
    assert stats.aggregate_mean(spiked) > 100


def test_mean_and_median_are_over_per_task_means():
    scores = np.array([[0.0, 1.0, 0.5], [1.0, 1.0, 0.1]])  # task means 0.5, 1.0, 0.3
    assert stats.aggregate_mean(scores) == pytest.approx(0.6)
    assert stats.aggregate_median(scores) == pytest.approx(0.5)
    assert stats.optimality_gap(scores) == pytest.approx(1 - scores.mean())
    assert stats.optimality_gap(np.array([[1.5, 0.5]])) == pytest.approx(0.25)  # above gamma counts as it


def test_stratified_bootstrap_redraws_runs_within_each_task():
    scores = np.array([[0.1, 10.0], [0.2, 20.0], [0.3, 30.0]])
    reps = stats.stratified_replicates(scores, reps=500, rng=1)
    assert reps.shape == (500, 3, 2)
    # every replicate's column j holds only column j's values
    assert set(np.unique(reps[:, :, 0])) <= {0.1, 0.2, 0.3}
    assert set(np.unique(reps[:, :, 1])) <= {10.0, 20.0, 30.0}
    # the tasks are drawn independently: some replicate pairs rows differently in the two columns
    rows_0 = np.round(reps[:, :, 0] * 10).astype(int)
    rows_1 = np.round(reps[:, :, 1] / 10).astype(int)
    assert np.any(rows_0 != rows_1)


def test_intervals_contain_the_point_and_collapse_without_spread():
    est = stats.interval_estimates({"x": SCORES_X, "y": SCORES_Y}, ("IQM", "mean"), reps=2000, seed=0)
    for name, scores in (("x", SCORES_X), ("y", SCORES_Y)):
        for agg, fn in (("IQM", stats.iqm), ("mean", stats.aggregate_mean)):
            point, low, high = est[name][agg]
            assert point == pytest.approx(fn(scores))
            assert low <= point <= high
            assert high - low > 0.01
    flat = np.tile([[0.2, 0.7, 0.9]], (4, 1))  # every run alike: nothing to resample
    point, low, high = stats.interval_estimates({"flat": flat}, ("mean",), reps=200)["flat"]["mean"]
    assert point == low == high == pytest.approx(0.6)
    # the same seed gives the same interval
    again = stats.interval_estimates({"x": SCORES_X, "y": SCORES_Y}, ("IQM", "mean"), reps=2000, seed=0)
    assert again == est


# --------------------------------------------------------------------------- improvement
def test_probability_of_improvement_is_mann_whitney_over_pairs_averaged_over_tasks():
    expected = np.mean(
        [
            scipy_stats.mannwhitneyu(SCORES_X[:, t], SCORES_Y[:, t], alternative="greater").statistic / 25
            for t in range(3)
        ]
    )
    assert stats.probability_of_improvement(SCORES_X, SCORES_Y) == pytest.approx(expected)
    assert stats.probability_of_improvement(SCORES_X, SCORES_Y) + stats.probability_of_improvement(
        SCORES_Y, SCORES_X
    ) == pytest.approx(1.0)
    assert stats.probability_of_improvement(SCORES_X + 2, SCORES_X) == 1.0
    assert stats.probability_of_improvement(SCORES_X, SCORES_X) == 0.5
    # runs of different counts
    assert 0 <= stats.probability_of_improvement(SCORES_X[:3], SCORES_Y) <= 1
    point, low, high = stats.probability_of_improvement_interval(SCORES_X, SCORES_Y, reps=2000)
    assert low <= point <= high


def test_performance_profile_counts_scores_above_each_threshold():
    scores = np.array([[0.1, 0.5], [0.5, 0.9]])
    taus = np.array([0.0, 0.1, 0.5, 0.8, 1.0])
    np.testing.assert_allclose(stats.performance_profile(scores, taus), [1.0, 0.75, 0.25, 0.25, 0.0])
    profile, low, high = stats.performance_profile_band(scores, taus, reps=500)
    np.testing.assert_allclose(profile, [1.0, 0.75, 0.25, 0.25, 0.0])
    assert np.all(low <= profile + 1e-12) and np.all(profile <= high + 1e-12)


# --------------------------------------------------------------------------- paired
def test_mcnemar_exact_uses_only_the_discordant_cases():
    a = np.array([True] * 30 + [False] * 10 + [True] * 10)
    b = np.array([True] * 30 + [False] * 10 + [False] * 10)
    out = stats.mcnemar_exact(a, b)
    assert (out["n"], out["a_wins"], out["b_wins"], out["a_only"], out["b_only"]) == (50, 40, 30, 10, 0)
    assert out["p"] == pytest.approx(2 * 0.5**10)
    assert stats.mcnemar_exact(a, a)["p"] == 1.0
    # 7 against 3 discordant: scipy's exact two-sided binomial test
    c = np.array([True] * 7 + [False] * 3)
    assert stats.mcnemar_exact(c, ~c)["p"] == pytest.approx(scipy_stats.binomtest(7, 10).pvalue)
    with pytest.raises(ValueError):
        stats.mcnemar_exact(a, b[:5])


def test_paired_bootstrap_on_steps():
    a = np.array([10, 12, 14, 16, 18], dtype=float)
    shifted = stats.paired_bootstrap_steps(a, a + 3, reps=1000)
    assert shifted["n"] == 5
    assert shifted["mean_difference"] == pytest.approx(-3)
    assert shifted["low"] == shifted["high"] == pytest.approx(-3)
    assert shifted["p"] == 0.0
    same = stats.paired_bootstrap_steps(a, a, reps=1000)
    assert same["mean_difference"] == 0 and same["p"] == 1.0
    noisy = stats.paired_bootstrap_steps(a, a[::-1], reps=4000)
    assert noisy["low"] < 0 < noisy["high"] and noisy["p"] > 0.5
    empty = stats.paired_bootstrap_steps([], [])
    assert empty["n"] == 0 and np.isnan(empty["mean_difference"])


# --------------------------------------------------------------------------- rliable
def test_against_rliable_on_the_same_data():
    try:
        from rliable import library as rly
        from rliable import metrics
    except Exception as exc:  # rliable (through arch) fails to import beside pandas 3
        pytest.skip(f"rliable does not import here ({type(exc).__name__}: {exc})")
    data = {"x": SCORES_X, "y": SCORES_Y}
    assert stats.iqm(SCORES_X) == pytest.approx(metrics.aggregate_iqm(SCORES_X))
    assert stats.aggregate_mean(SCORES_X) == pytest.approx(metrics.aggregate_mean(SCORES_X))
    assert stats.aggregate_median(SCORES_X) == pytest.approx(metrics.aggregate_median(SCORES_X))
    assert stats.optimality_gap(SCORES_X) == pytest.approx(metrics.aggregate_optimality_gap(SCORES_X))
    assert stats.probability_of_improvement(SCORES_X, SCORES_Y) == pytest.approx(
        metrics.probability_of_improvement(SCORES_X, SCORES_Y)
    )
    points, intervals = rly.get_interval_estimates(
        data, lambda s: np.array([metrics.aggregate_iqm(s), metrics.aggregate_mean(s)]), reps=20000
    )
    ours = stats.interval_estimates(data, ("IQM", "mean"), reps=20000)
    for name in data:
        for k, agg in enumerate(("IQM", "mean")):
            point, low, high = ours[name][agg]
            assert point == pytest.approx(points[name][k])
            # two bootstraps with different random draws: the intervals agree to sampling noise
            assert low == pytest.approx(intervals[name][0, k], abs=0.02)
            assert high == pytest.approx(intervals[name][1, k], abs=0.02)
    taus = np.linspace(0, 1, 11)
    profiles, _ = rly.create_performance_profile(data, taus)
    np.testing.assert_allclose(stats.performance_profile(SCORES_X, taus), profiles["x"])


# --------------------------------------------------------------------------- the board
def test_the_board_states_whether_adjacent_entries_are_separated(tmp_path):
    import pandas as pd

    from gs_marl import board
    from gs_marl.policies.base import as_policy
    from gs_marl.policies.pursuit import LeadPursuit, PurePursuit
    from gs_marl.scoring import evaluate
    from gs_marl.scoring.tracks import TRACKS

    track = TRACKS["canonical"]
    plays = {
        "lead": LeadPursuit(),
        "lead_again": LeadPursuit(),
        "pure": PurePursuit(),
        "straight": as_policy(lambda obs: 2),
    }
    results = pd.concat(
        [evaluate.evaluate(p, track, {"name": name}) for name, p in plays.items()], ignore_index=True
    )
    table = board.board_table(results)
    separation = stats.adjacent_separation(table, results)
    by_name = dict(zip(table["submission"], separation))
    ranked = list(table.sort_values("rank")["submission"])
    assert by_name[ranked[-1]] is None  # nothing ranked below the last
    won = results.assign(won=results["outcome"].eq("blue_win"))
    for this, after in zip(ranked, ranked[1:]):
        a = won[won["submission"] == this].sort_values("case")["won"].to_numpy()
        b = won[won["submission"] == after].sort_values("case")["won"].to_numpy()
        p, separated = by_name[this]
        assert p == pytest.approx(stats.mcnemar_exact(a, b)["p"])
        assert separated == (p < stats.SEPARATION_ALPHA)
    # identical plays are never separated
    pair = sorted(["lead", "lead_again"], key=ranked.index)
    if ranked.index(pair[1]) == ranked.index(pair[0]) + 1:
        assert by_name[pair[0]] == (1.0, False)
    text = board.markdown_tables(table, tmp_path, results=results)
    assert "separated from next (McNemar p)" in text
    assert text.count(" (p=") == len(ranked) - 1
