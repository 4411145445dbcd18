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
#: A strategy is in some equilibrium's support when an LP can give it more weight than this.
SUPPORT_THRESHOLD = 1e-7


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


# --------------------------------------------------------------------------- max entropy
def _equilibrium_support(a: np.ndarray, value: float, tolerance: float) -> np.ndarray:
    """Which rows of ``a`` some maximin strategy plays: row i is in the support of an
    equilibrium iff the LP "maximise x_i over the maximin strategies" has a positive optimum
    (one LP per row; above ``SUPPORT_THRESHOLD`` counts)."""
    from scipy.optimize import linprog

    n_rows, n_cols = a.shape
    inside = np.zeros(n_rows, bool)
    for i in range(n_rows):
        if inside[i]:
            continue
        cost = np.zeros(n_rows)
        cost[i] = -1.0
        result = linprog(
            cost,
            A_ub=-a.T,
            b_ub=-(value - tolerance) * np.ones(n_cols),
            A_eq=np.ones((1, n_rows)),
            b_eq=[1.0],
            bounds=[(0.0, None)] * n_rows,
            method="highs-ds",
        )
        if result.status != 0:
            raise RuntimeError(f"the support LP failed: {result.message}")
        # The optimum of one row's LP also shows other rows in the support.
        inside |= result.x > SUPPORT_THRESHOLD
        inside[i] = -result.fun > SUPPORT_THRESHOLD
    return inside


def _max_entropy_maximin(a: np.ndarray, value: float, tolerance: float) -> np.ndarray:
    """The maximum-entropy strategy among the row player's maximin strategies of ``a``:
    maximise -sum x log x over {x in the simplex : x @ a[:, j] >= value - tolerance for all j}.

    The entropy is strictly concave, so the answer is unique (the set is a polytope). The
    rows outside every equilibrium's support (:func:`_equilibrium_support`) are fixed at 0
    first, so the tolerance cannot leak weight onto them; on the rest the optimum is found
    with SLSQP from the uniform strategy, a deterministic method.
    """
    from scipy.optimize import minimize

    support = np.flatnonzero(_equilibrium_support(a, value, tolerance))
    x = np.zeros(a.shape[0])
    if support.size == 1:
        x[support] = 1.0
        return x
    sub = a[support]
    floor = 1e-300

    def negative_entropy(y):
        y = np.maximum(y, floor)
        return float(np.sum(y * np.log(y)))

    def gradient(y):
        return np.log(np.maximum(y, floor)) + 1.0

    constraints = [
        {"type": "eq", "fun": lambda y: np.sum(y) - 1.0, "jac": lambda y: np.ones_like(y)},
        {"type": "ineq", "fun": lambda y: y @ sub - (value - tolerance), "jac": lambda y: sub.T},
    ]
    result = minimize(
        negative_entropy,
        np.full(support.size, 1.0 / support.size),
        jac=gradient,
        bounds=[(0.0, 1.0)] * support.size,
        constraints=constraints,
        method="SLSQP",
        options={"maxiter": 1000, "ftol": 1e-14},
    )
    y = np.clip(result.x, 0.0, None)
    if not result.success or np.min(y @ sub) < value - 10 * tolerance:
        raise RuntimeError(f"the maximum-entropy equilibrium was not found: {result.message}")
    x[support] = y
    return _clean(x)


def max_entropy_equilibrium(payoff, tolerance: float = 1e-9) -> NashEquilibrium:
    """The Nash equilibrium of the zero-sum game ``payoff`` (row maximises) in which each
    player's strategy has the largest entropy among that player's equilibrium strategies.

    The game's value comes from :func:`solve_matrix_game`; each player's equilibrium set is
    the polytope of strategies that guarantee it (to ``tolerance``, absolute, in payoff
    units), and the maximum-entropy point of a polytope is unique, so the answer does not
    depend on the order of rows or columns. This is the equilibrium Nash averaging uses.

    >>> import numpy as np
    >>> # Columns 0 and 1 are copies: any split between them is an equilibrium; max
    >>> # entropy splits evenly.
    >>> eq = max_entropy_equilibrium([[1, 1, -1], [-1, -1, 1]])
    >>> np.round(eq.row, 4), np.round(eq.col, 4), round(eq.value, 6)
    (array([0.5, 0.5]), array([0.25, 0.25, 0.5 ]), 0.0)
    """
    a = _as_payoff(payoff)
    value = solve_matrix_game(a).value
    row = _max_entropy_maximin(a, value, tolerance)
    col = _max_entropy_maximin(-a.T, -value, tolerance)
    return NashEquilibrium(row=row, col=col, value=value)


@dataclass(frozen=True)
class NashAverage:
    """Nash-averaging ratings of the two meta-players' strategies (Balduzzi et al., 2018).

    ``row_rating[i]`` is row strategy ``i``'s payoff against the column player's
    maximum-entropy equilibrium mix; ``col_rating[j]`` is column strategy ``j``'s payoff
    (``-payoff``) against the row player's. Strategies in the equilibrium's support rate the
    game's value (0 for a symmetric game); the others rate below it, by how much a best
    response to the equilibrium would punish them.
    """

    row_rating: np.ndarray
    col_rating: np.ndarray
    equilibrium: NashEquilibrium


def nash_average(payoff, tolerance: float = 1e-9) -> NashAverage:
    """Nash averaging of a zero-sum meta-game: each strategy rated against the opponent's
    maximum-entropy Nash mix (:func:`max_entropy_equilibrium`).

    For policies that all play each other, pass the antisymmetric matrix ``payoff[i, j] =
    score(i vs j) - score(j vs i)`` (or a logit): the rows and columns are the same players.
    For two populations (blues against reds), pass the blue-by-red matrix of blue's score
    minus its value at parity (a win rate minus 1/2): ratings of blues are their expected
    advantage against red's equilibrium mix, and of reds against blue's.

    Adding copies of a strategy does not change any rating (the maximum-entropy
    equilibrium spreads its weight over the copies), which is why Nash averaging does not
    reward beating many copies of one weak opponent; the members of a cycle (rock, paper,
    scissors) rate the same.

    >>> import numpy as np
    >>> rps = [[0, -1, 1], [1, 0, -1], [-1, 1, 0]]
    >>> np.round(nash_average(rps).row_rating, 6) + 0.0
    array([0., 0., 0.])
    """
    a = _as_payoff(payoff)
    eq = max_entropy_equilibrium(a, tolerance)
    return NashAverage(row_rating=a @ eq.col, col_rating=-(eq.row @ a), equilibrium=eq)


# --------------------------------------------------------------------------- Bradley-Terry
@dataclass(frozen=True)
class BradleyTerry:
    """Bradley-Terry ratings: P(i beats j) = 1 / (1 + exp(-(rating[i] - rating[j]))).

    Ratings are natural log-odds (multiply by 400 / ln 10 = 173.7 for the Elo scale).
    """

    rating: np.ndarray  #: (n,) log-odds; the gauge is ``anchor`` at 0, or mean 0
    log_likelihood: float  #: of the data at ``rating`` (without the prior)
    prior_sd: float | None  #: the Gaussian prior's standard deviation, or None (pure ML)


def _check_counts(wins, games) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(wins, dtype=np.float64)
    g = np.asarray(games, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] != w.shape[1] or g.shape != w.shape:
        raise ValueError(f"wins and games must be square matrices of one shape, got {w.shape} and {g.shape}")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(g))) or np.any(w < 0):
        raise ValueError("wins and games must be finite and wins non-negative")
    if not np.allclose(g, g.T):
        raise ValueError("games must be symmetric (games[i, j] counts the games between i and j)")
    if not np.allclose(w + w.T, g):
        raise ValueError("wins[i, j] + wins[j, i] must equal games[i, j] (draws count half to each)")
    return w, g


def ml_exists(wins) -> bool:
    """Whether the Bradley-Terry maximum-likelihood estimate is finite (Zermelo, Ford 1957):
    for every split of the players into two groups, someone in each group won (or drew)
    against someone in the other; that is, the graph "i -> j when i scored against j" is
    strongly connected."""
    from scipy.sparse.csgraph import connected_components

    w = np.asarray(wins, dtype=np.float64)
    count, _ = connected_components(w > 0, directed=True, connection="strong")
    return count == 1


def bradley_terry(wins, games, prior_sd: float | None = None, anchor: int | None = None) -> BradleyTerry:
    """The Bradley-Terry fit of ``wins[i, j]`` (i's wins over j, draws counted half to each
    side) out of ``games[i, j]`` games between i and j, on the whole matrix at once.

    ``prior_sd=None``: maximum likelihood, which is finite only when :func:`ml_exists`
    (otherwise a player who won every game would rate +infinity): a ValueError then.
    ``prior_sd=s``: the maximum a posteriori fit under independent N(0, s^2) priors on the
    ratings, finite always; a weak prior (s of a few log-odds) matters only where the data
    leave a rating unbounded, and there it says "at least this good" rather than a measured
    value. The log-likelihood is concave, so the optimum (L-BFGS-B from 0, analytic
    gradient, deterministic) is global. Gauge: ratings shifted so that player ``anchor``
    rates 0, or their mean is 0 (the data only determine differences).
    """
    from scipy.optimize import minimize

    w, g = _check_counts(wins, games)
    n = w.shape[0]
    if prior_sd is None and not ml_exists(w):
        raise ValueError(
            "the maximum-likelihood Bradley-Terry ratings are unbounded (some group of players "
            "never scored against the rest): pass prior_sd"
        )
    if prior_sd is not None and not prior_sd > 0:
        raise ValueError(f"prior_sd must be positive, got {prior_sd!r}")

    def objective(theta):
        diff = theta[:, None] - theta[None, :]
        # log sigmoid(d) = -log(1 + exp(-d)), computed stably
        log_p = -np.logaddexp(0.0, -diff)
        value = -np.sum(w * log_p)
        p = np.exp(log_p)
        # d/dtheta_i of -sum w_ij log s(theta_i - theta_j): -(w_ij (1 - p_ij)) summed both ways
        m = w * (1.0 - p)
        grad = -(m.sum(axis=1) - m.sum(axis=0))
        if prior_sd is None:  # fix the free shift so the optimiser has a strict optimum
            mean = theta.mean()
            value += 0.5 * n * mean**2
            grad = grad + mean
        else:
            value += 0.5 * np.sum(theta**2) / prior_sd**2
            grad = grad + theta / prior_sd**2
        return value, grad

    result = minimize(
        objective, np.zeros(n), jac=True, method="L-BFGS-B", options={"maxiter": 10000, "gtol": 1e-10}
    )
    theta = result.x
    theta = theta - (theta[anchor] if anchor is not None else theta.mean())
    diff = theta[:, None] - theta[None, :]
    log_likelihood = float(np.sum(w * -np.logaddexp(0.0, -diff)))
    return BradleyTerry(rating=theta + 0.0, log_likelihood=log_likelihood, prior_sd=prior_sd)


def bipartite_counts(scores) -> tuple[np.ndarray, np.ndarray]:
    """``(wins, games)`` over ``n_blue + n_red`` players (blues first) from ``scores[b, r, k]``,
    blue ``b``'s score against red ``r`` on start ``k`` (1 a win, 1/2 a draw, 0 a loss):
    every start is one game between b and r; blues never meet blues, nor reds reds."""
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 3:
        raise ValueError(f"scores must be (blues, reds, starts), got shape {s.shape}")
    n_blue, n_red, n_starts = s.shape
    n = n_blue + n_red
    wins = np.zeros((n, n))
    games = np.zeros((n, n))
    blue_wins = s.sum(axis=2)
    wins[:n_blue, n_blue:] = blue_wins
    wins[n_blue:, :n_blue] = (n_starts - blue_wins).T
    games[:n_blue, n_blue:] = n_starts
    games[n_blue:, :n_blue] = n_starts
    return wins, games


def bootstrap_bradley_terry(
    scores,
    n_boot: int = 200,
    seed: int = 0,
    prior_sd: float | None = None,
    anchor: int | None = None,
    level: float = 0.95,
) -> tuple[BradleyTerry, np.ndarray]:
    """The bipartite Bradley-Terry fit of ``scores[b, r, k]`` (:func:`bipartite_counts`) and
    percentile intervals from ``n_boot`` refits on resampled starts: each replicate draws
    ``n_starts`` starts with replacement (one draw for all pairs, so a replicate is a suite)
    and refits. Returns ``(fit, intervals)``, intervals of shape ``(n_blue + n_red, 2)``.
    A replicate in which the ML fit is unbounded raises, as :func:`bradley_terry` does: pass
    ``prior_sd`` where a resample can make some player unbeaten.
    """
    s = np.asarray(scores, dtype=np.float64)
    fit = bradley_terry(*bipartite_counts(s), prior_sd=prior_sd, anchor=anchor)
    rng = np.random.default_rng(seed)
    n_starts = s.shape[2]
    replicates = np.empty((n_boot, fit.rating.shape[0]))
    for b in range(n_boot):
        pick = rng.integers(0, n_starts, n_starts)
        replicates[b] = bradley_terry(
            *bipartite_counts(s[:, :, pick]), prior_sd=prior_sd, anchor=anchor
        ).rating
    tail = (1.0 - level) / 2.0
    intervals = np.quantile(replicates, [tail, 1.0 - tail], axis=0).T
    return fit, intervals
