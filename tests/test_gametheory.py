"""gs_marl.gametheory: the zero-sum Nash solver, Bradley-Terry ratings and Nash averaging."""

import numpy as np
import pytest

from gs_marl.gametheory import (
    NashEquilibrium,
    bipartite_counts,
    bootstrap_bradley_terry,
    bradley_terry,
    max_entropy_equilibrium,
    ml_exists,
    nash_average,
    solve_matrix_game,
)

ROCK_PAPER_SCISSORS = np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]], dtype=float)


def test_rock_paper_scissors_is_uniform_with_value_zero():
    eq = solve_matrix_game(ROCK_PAPER_SCISSORS)
    assert isinstance(eq, NashEquilibrium)
    np.testing.assert_allclose(eq.row, [1 / 3] * 3, atol=1e-9)
    np.testing.assert_allclose(eq.col, [1 / 3] * 3, atol=1e-9)
    assert eq.value == pytest.approx(0.0, abs=1e-9)


def test_two_by_two_known_value():
    # Row mixes (3/7, 4/7) to make column indifferent: 3p - 2(1-p) = -p + (1-p).
    eq = solve_matrix_game([[3, -1], [-2, 1]])
    np.testing.assert_allclose(eq.row, [3 / 7, 4 / 7], atol=1e-9)
    np.testing.assert_allclose(eq.col, [2 / 7, 5 / 7], atol=1e-9)
    assert eq.value == pytest.approx(1 / 7, abs=1e-9)
    assert eq.row @ np.array([[3, -1], [-2, 1]]) @ eq.col == pytest.approx(1 / 7, abs=1e-9)


def test_strictly_dominated_strategies_get_no_weight():
    # Row 1 is strictly dominated by row 0; column 2 is strictly dominated (for the column
    # player, who pays) by column 0.
    payoff = np.array([[1.0, 2.0, 3.0], [0.0, 1.0, 2.5], [3.0, -1.0, 4.0]])
    eq = solve_matrix_game(payoff)
    assert eq.row[1] == 0.0
    assert eq.col[2] == 0.0
    # Neither player gains by deviating to any pure strategy.
    assert np.max(payoff @ eq.col) == pytest.approx(eq.value, abs=1e-9)
    assert np.min(eq.row @ payoff) == pytest.approx(eq.value, abs=1e-9)


def test_pure_saddle_point_and_rectangular_games():
    eq = solve_matrix_game([[2.0, 5.0, 3.0]])
    np.testing.assert_array_equal(eq.row, [1.0])
    np.testing.assert_array_equal(eq.col, [1.0, 0.0, 0.0])
    assert eq.value == 2.0
    eq = solve_matrix_game([[4.0], [1.0], [7.0]])
    np.testing.assert_array_equal(eq.row, [0.0, 0.0, 1.0])
    assert eq.value == 7.0


def test_solver_is_deterministic():
    payoff = np.random.default_rng(3).normal(size=(6, 5))
    a, b = solve_matrix_game(payoff), solve_matrix_game(payoff)
    np.testing.assert_array_equal(a.row, b.row)
    np.testing.assert_array_equal(a.col, b.col)
    assert a.value == b.value


@pytest.mark.parametrize("bad", [[], [[np.nan, 1.0]], [1.0, 2.0]])
def test_bad_payoff_is_refused(bad):
    with pytest.raises(ValueError):
        solve_matrix_game(bad)


def test_module_examples():
    import doctest

    from gs_marl import gametheory

    failures, tried = doctest.testmod(gametheory)
    assert tried > 0 and failures == 0


def synthetic_bt(strengths, games_per_pair, seed):
    """A win matrix drawn from the Bradley-Terry model with the given strengths."""
    rng = np.random.default_rng(seed)
    n = len(strengths)
    wins, games = np.zeros((n, n)), np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            p = 1.0 / (1.0 + np.exp(-(strengths[i] - strengths[j])))
            won = rng.binomial(games_per_pair, p)
            wins[i, j], wins[j, i] = won, games_per_pair - won
            games[i, j] = games[j, i] = games_per_pair
    return wins, games


def test_bradley_terry_recovers_known_strengths():
    strengths = np.array([1.5, 0.8, 0.0, -0.4, -1.9])
    wins, games = synthetic_bt(strengths, 4000, seed=7)
    fit = bradley_terry(wins, games)
    # Gauge: mean 0. Each pair's 4,000 games give a standard error of about 0.03 per rating.
    np.testing.assert_allclose(fit.rating, strengths - strengths.mean(), atol=0.1)
    assert fit.rating.mean() == pytest.approx(0.0, abs=1e-9)
    anchored = bradley_terry(wins, games, anchor=2)
    assert anchored.rating[2] == 0.0
    np.testing.assert_allclose(anchored.rating - anchored.rating.mean(), fit.rating, atol=1e-6)
    # The ML point is a stationary point: a shift of any one rating lowers the likelihood.
    for i in range(5):
        nudged = fit.rating.copy()
        nudged[i] += 1e-3
        diff = nudged[:, None] - nudged[None, :]
        assert np.sum(wins * -np.logaddexp(0.0, -diff)) < fit.log_likelihood


def test_bradley_terry_draws_count_half():
    # Two players who always draw rate the same.
    wins = np.array([[0.0, 5.0], [5.0, 0.0]])
    games = np.array([[0.0, 10.0], [10.0, 0.0]])
    np.testing.assert_allclose(bradley_terry(wins, games).rating, [0.0, 0.0], atol=1e-9)


def test_unbeaten_player_needs_a_prior():
    wins = np.array([[0.0, 10.0, 10.0], [0.0, 0.0, 6.0], [0.0, 4.0, 0.0]])
    games = wins + wins.T
    assert not ml_exists(wins)
    with pytest.raises(ValueError, match="prior_sd"):
        bradley_terry(wins, games)
    fit = bradley_terry(wins, games, prior_sd=3.0)
    assert np.all(np.isfinite(fit.rating))
    assert fit.rating[0] > fit.rating[1] > fit.rating[2]
    # A weak prior barely moves a fit the data determine.
    strengths = np.array([0.7, 0.0, -0.7])
    w, g = synthetic_bt(strengths, 2000, seed=1)
    np.testing.assert_allclose(
        bradley_terry(w, g, prior_sd=5.0).rating, bradley_terry(w, g).rating, atol=0.01
    )


def test_bipartite_counts_and_bootstrap():
    # Two blues against two reds over 40 starts, drawn from known strengths.
    rng = np.random.default_rng(0)
    strengths = {"blue": np.array([1.0, -0.5]), "red": np.array([0.3, -0.8])}
    p = 1.0 / (1.0 + np.exp(-(strengths["blue"][:, None] - strengths["red"][None, :])))
    scores = (rng.random((2, 2, 400)) < p[:, :, None]).astype(float)
    scores[0, 0, :3] = 0.5  # draws
    wins, games = bipartite_counts(scores)
    assert wins.shape == (4, 4)
    assert wins[0, 2] == scores[0, 0].sum() and wins[2, 0] == 400 - scores[0, 0].sum()
    np.testing.assert_array_equal(games[:2, :2], 0)
    np.testing.assert_allclose(wins + wins.T, games)
    fit, intervals = bootstrap_bradley_terry(scores, n_boot=60, seed=3)
    truth = np.concatenate([strengths["blue"], strengths["red"]])
    truth = truth - truth.mean()
    assert np.all(intervals[:, 0] <= fit.rating) and np.all(fit.rating <= intervals[:, 1])
    np.testing.assert_allclose(fit.rating, truth, atol=0.35)
    again = bootstrap_bradley_terry(scores, n_boot=60, seed=3)[1]
    np.testing.assert_array_equal(intervals, again)


def test_max_entropy_equilibrium_splits_copies_evenly():
    # Rock-paper-scissors with rock duplicated: any split of rock's third between the two
    # copies is an equilibrium; the max-entropy one splits it evenly.
    rps = ROCK_PAPER_SCISSORS
    doubled = np.vstack([rps[:1], rps])[:, [0, 0, 1, 2]]
    eq = max_entropy_equilibrium(doubled)
    np.testing.assert_allclose(eq.row, [1 / 6, 1 / 6, 1 / 3, 1 / 3], atol=1e-6)
    np.testing.assert_allclose(eq.col, [1 / 6, 1 / 6, 1 / 3, 1 / 3], atol=1e-6)
    # The same answer whatever the order of the strategies.
    order = [2, 0, 3, 1]
    np.testing.assert_allclose(
        max_entropy_equilibrium(doubled[order][:, order]).row, eq.row[order], atol=1e-6
    )


def test_nash_average_rates_a_cycle_equally():
    result = nash_average(ROCK_PAPER_SCISSORS)
    np.testing.assert_allclose(result.row_rating, 0.0, atol=1e-7)
    np.testing.assert_allclose(result.col_rating, 0.0, atol=1e-7)
    # Copies of rock do not make paper (which beats rock) look better.
    doubled = np.vstack([ROCK_PAPER_SCISSORS[:1], ROCK_PAPER_SCISSORS])[:, [0, 0, 1, 2]]
    np.testing.assert_allclose(nash_average(doubled).row_rating, 0.0, atol=1e-6)


def test_nash_average_on_a_transitive_game():
    # Player 0 beats 1 and 2, 1 beats 2: the equilibrium is pure 0; ratings follow the order.
    strength = np.array([2.0, 1.0, 0.0])
    antisymmetric = strength[:, None] - strength[None, :]
    result = nash_average(antisymmetric)
    np.testing.assert_allclose(result.equilibrium.row, [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(result.row_rating, [0.0, -1.0, -2.0], atol=1e-9)
    np.testing.assert_allclose(result.col_rating, result.row_rating, atol=1e-9)
    # Two populations: blue 0 scores 0.5 against either red, so red's equilibrium is any mix
    # (max entropy: half each), blue 1 rates its mean against that mix, and both reds rate
    # the same: the blue they must face beats them alike.
    bipartite = np.array([[0.5, 0.5], [0.1, 0.4]])
    two = nash_average(bipartite)
    np.testing.assert_allclose(two.equilibrium.col, [0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(two.row_rating, [0.5, 0.25], atol=1e-6)
    np.testing.assert_allclose(two.col_rating, [-0.5, -0.5], atol=1e-9)
