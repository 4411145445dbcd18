"""Game-theory tools for meta-games over policies: Nash equilibria of zero-sum matrix games,
Bradley-Terry ratings, and Nash averaging.

A *meta-game* is a matrix of scores between policies: ``payoff[i, j]`` is what row policy
``i`` gets against column policy ``j`` (a blue's win rate against a red, say). Self-play
(PSRO) solves it for the meta-strategies; the cross-play report (``gs-marl crossplay``)
rates the policies on it.

- :func:`solve_matrix_game`: a Nash equilibrium of a two-player zero-sum matrix game, by
  linear programming (both players' LPs).
- :func:`max_entropy_equilibrium`: among all equilibria, the one of maximum entropy for each
  player (unique), as Nash averaging needs.
- :func:`nash_average`: the Nash-averaging ratings (Balduzzi et al., 2018, "Re-evaluating
  evaluation"), which do not reward a policy for beating many copies of one weak opponent,
  and rate the members of a cycle equally.
- :func:`bradley_terry`: maximum-likelihood (or, with a prior, MAP) Bradley-Terry ratings
  from a matrix of wins and games; :func:`bipartite_counts` turns a blue-by-red matrix of
  per-start scores into one.
- :func:`bootstrap_bradley_terry`: percentile intervals for those ratings, resampling starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Strategy weights below this are set to exactly 0 (and the rest renormalised), so that an
#: equilibrium's support does not depend on the LP solver's round-off.
WEIGHT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class NashEquilibrium:
    """A Nash equilibrium of a zero-sum matrix game: the row player's mixed strategy, the
    column player's, and the game's value to the row player (``row @ payoff @ col``)."""

    row: np.ndarray  #: (n_rows,) probabilities, summing to 1
    col: np.ndarray  #: (n_cols,) probabilities, summing to 1
    value: float


def _as_payoff(payoff) -> np.ndarray:
    a = np.asarray(payoff, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"payoff must be a non-empty 2-D matrix, got shape {np.shape(payoff)}")
    if not np.all(np.isfinite(a)):
        raise ValueError("payoff must be finite (no NaN or infinity)")
    return a


def _clean(weights: np.ndarray) -> np.ndarray:
    w = np.where(weights < WEIGHT_TOLERANCE, 0.0, weights)
    return w / w.sum()


def _maximin(a: np.ndarray) -> tuple[np.ndarray, float]:
    """The row player's maximin strategy of ``a`` and its guaranteed value.

    Variables (x, v): maximise v subject to x @ a[:, j] >= v for every column j, x in the
    simplex. HiGHS (dual simplex) is deterministic: the same matrix gives the same vertex.
    """
    from scipy.optimize import linprog

    n_rows, n_cols = a.shape
    cost = np.zeros(n_rows + 1)
    cost[-1] = -1.0
    # v - x @ a[:, j] <= 0 for each column j
    upper = np.hstack([-a.T, np.ones((n_cols, 1))])
    equal = np.hstack([np.ones((1, n_rows)), np.zeros((1, 1))])
    bounds = [(0.0, None)] * n_rows + [(None, None)]
    result = linprog(
        cost,
        A_ub=upper,
        b_ub=np.zeros(n_cols),
        A_eq=equal,
        b_eq=[1.0],
        bounds=bounds,
        method="highs-ds",
    )
    if result.status != 0:
        raise RuntimeError(f"the matrix-game LP failed: {result.message}")
    return _clean(result.x[:n_rows]), float(result.x[-1]) + 0.0  # + 0.0: no -0.0


def solve_matrix_game(payoff) -> NashEquilibrium:
    """A Nash equilibrium of the zero-sum game in which the row player receives
    ``payoff[i, j]`` (and the column player pays it) when row plays ``i`` and column ``j``.

    Two linear programs: the row player's maximin strategy over ``payoff`` and the column
    player's over ``-payoff.T``; by the minimax theorem the pair is an equilibrium and both
    LPs have the same value (returned as the row player's; the two agree to about 1e-9 on
    well-scaled payoffs). Weights below :data:`WEIGHT_TOLERANCE` are set to 0.

    Tie-breaking: where the game has several equilibria, each player's strategy is the vertex
    of its equilibrium set that the HiGHS dual simplex reaches; that is deterministic (the
    same matrix gives the same answer), but which vertex depends on the order of the rows and
    columns. :func:`max_entropy_equilibrium` gives the unique maximum-entropy one instead.

    >>> import numpy as np
    >>> eq = solve_matrix_game([[3, -1], [-2, 1]])
    >>> np.round(eq.row * 7, 6), np.round(eq.col * 7, 6), round(eq.value * 7, 6)
    (array([3., 4.]), array([2., 5.]), 1.0)
    """
    a = _as_payoff(payoff)
    row, value = _maximin(a)
    col, _ = _maximin(-a.T)
    return NashEquilibrium(row=row, col=col, value=value)
