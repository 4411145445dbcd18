"""gs_marl.gametheory: the zero-sum Nash solver, Bradley-Terry ratings and Nash averaging."""

import numpy as np
import pytest

from gs_marl.gametheory import NashEquilibrium, solve_matrix_game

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
