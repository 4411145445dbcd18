"""A shield: let a nominal blue play whenever its move keeps the certificate's guarantee.

The certificate's claims (:mod:`gs_marl.certify.abstraction`) give each relative state a
*level*: the largest ``k`` whose claim holds it (``rho >= r[k, i, j]``). A start of level
``max_steps`` is safe: blue keeps red from firing for the whole game if every move keeps
the successor at a level at most one lower, whatever red turns. :func:`shielded_actions`
plays the nominal action when a one-step interval check on the exact state proves that
(every successor under every red turn at or beyond the ``level - 1`` thresholds of the
cells it touches), and the certificate's own action otherwise, which the certificate
proves for the whole cell. A claim that rests on the distance rule guarantees its steps
whatever blue does. The shield depends on the observation only: no step counter.
"""

from __future__ import annotations

import numba
import numpy as np

from gs_marl.certify.abstraction import (
    DISTANCE,
    TWO_PI,
    blue_actions,
    piece_ok,
    relative_from_blue_obs,
    rule_params,
)
from gs_marl.certify.certificate import Certificate
from gs_marl.config import EngagementConfig

#: A state counts for a claim when its distance is at least the threshold plus this margin
#: (m). None is needed: every claim is proved from ``threshold - pad`` (1e-9 m) up, far more
#: than the rounding of a distance computed from an observation (about 1e-15 m).
MARGIN = 0.0


@numba.njit(cache=True)
def _levels(rho, i, j, thr, margin):
    n = rho.shape[0]
    K1 = thr.shape[0]
    out = np.zeros(n, np.int64)
    for q in range(n):
        for k in range(K1 - 1, 0, -1):
            if rho[q] >= thr[k, i[q], j[q]] + margin:
                out[q] = k
                break
    return out


@numba.njit(cache=True)
def _point_ok(rho, th, ph, a, level, thr, controls, params, split, pad, buf):
    prev = thr[level - 1].astype(np.float64)
    return piece_ok(
        rho - pad,
        rho + pad,
        th - pad,
        th + pad,
        ph - pad,
        ph + pad,
        controls[a, 0],
        controls[a, 1],
        level,
        prev,
        params,
        split,
        pad,
        buf,
    )


@numba.njit(cache=True)
def _shield(rho, th, ph, i, j, ranking, thr, acts, controls, params, split, pad, margin):
    n = rho.shape[0]
    out = ranking[:, 0].copy()
    kept = np.zeros(n, np.int8)  # 0 no claim holds the state, 1 a ranked action kept, 2 the certificate's
    levels = _levels(rho, i, j, thr, margin)
    buf = np.empty((256, 8))
    for q in range(n):
        L = levels[q]
        if L == 0:
            continue
        kept[q] = 2
        for r in range(ranking.shape[1]):
            b = ranking[q, r]
            if _point_ok(rho[q], th[q], ph[q], b, L, thr, controls, params, split, pad, buf):
                out[q] = b
                kept[q] = 1
                break
        if kept[q] == 2:
            a = acts[L, i[q], j[q]]
            out[q] = ranking[q, 0] if a == DISTANCE else a  # the cell's proof covers the state
    return out, levels, kept


@numba.njit(cache=True)
def _allowed(rho, th, ph, i, j, thr, controls, params, split, pad, margin):
    n = rho.shape[0]
    levels = _levels(rho, i, j, thr, margin)
    mask = np.ones((n, 10), np.bool_)
    buf = np.empty((256, 8))
    for q in range(n):
        L = levels[q]
        if L == 0:
            continue
        for a in range(10):
            mask[q, a] = _point_ok(rho[q], th[q], ph[q], a, L, thr, controls, params, split, pad, buf)
    return levels, mask


class Shield:
    """The certificate's guarantee around any nominal blue (batched, deterministic)."""

    def __init__(self, cert: Certificate, config: EngagementConfig):
        cert.for_config(config)
        self.cert = cert
        self.config = config
        g = cert.grid
        self.n_theta, self.n_phi = int(g["n_theta"]), int(g["n_phi"])
        self.split, self.pad = int(g["red_split"]), float(g["pad"])
        self.params = rule_params(config)
        self.controls = blue_actions(config)
        self.thr = np.ascontiguousarray(cert.thresholds)
        self.acts = np.ascontiguousarray(cert.actions)

    def cells(self, obs):
        rel = relative_from_blue_obs(obs)
        rho = np.hypot(rel[:, 0], rel[:, 1])
        th = np.arctan2(rel[:, 1], rel[:, 0]) % TWO_PI
        i = np.floor(th / (TWO_PI / self.n_theta)).astype(np.int64) % self.n_theta
        j = np.floor(rel[:, 2] / (TWO_PI / self.n_phi)).astype(np.int64) % self.n_phi
        return rho, th, rel[:, 2].copy(), i, j

    def levels(self, obs) -> np.ndarray:
        """The level of each observation's state (0: no claim holds it)."""
        rho, _, _, i, j = self.cells(obs)
        return _levels(rho, i, j, self.thr, MARGIN)

    def allowed(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """(levels, mask): each observation's level and which of the 10 actions the point
        check lets it play (all 10 where no claim holds the state)."""
        rho, th, ph, i, j = self.cells(obs)
        return _allowed(rho, th, ph, i, j, self.thr, self.controls, self.params, self.split, self.pad, MARGIN)

    def actions(self, obs, ranking) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(actions, levels, kept) for a batch of blue observations and the nominal blue's
        preferences ``ranking`` ((N, 10) actions, best first; or (N,) single actions): the
        first preferred action the point check passes, else the certificate's. ``kept`` is
        0 where no claim holds the state (the first preference is played), 1 where a
        preferred action was kept, 2 where the certificate's action was played."""
        rho, th, ph, i, j = self.cells(obs)
        ranking = np.asarray(ranking, np.int64)
        if ranking.ndim == 1:
            ranking = ranking[:, None]
        return _shield(
            rho,
            th,
            ph,
            i,
            j,
            np.ascontiguousarray(ranking),
            self.thr,
            self.acts,
            self.controls,
            self.params,
            self.split,
            self.pad,
            MARGIN,
        )
