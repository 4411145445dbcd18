"""The independent checker: re-verifies a safety certificate from its saved data alone.

It imports nothing of the code that searched for the certificate
(:mod:`gs_marl.certify.abstraction`): it reads the thresholds and actions of the file
(:mod:`gs_marl.certify.certificate`), and re-derives, with its own implementation of the
interval step, that every claim a start depends on holds. The claim of ``k`` steps for the
angular cell ``(i, j)`` with threshold ``r`` and action ``a`` is re-proved on the piece
``[r, e]`` (``e`` the next leaf edge above ``r``) and on the dyadic blocks of leaves from
``e`` to ``range + k * closing``, a block that fails split into its halves down to single
leaves; each piece's one-step successors under every red turn in ``[-R, R]`` must leave red
unable to fire and land at or beyond the ``k - 1``-step thresholds of every cell they
touch (or be blue's sure win, or far enough for the distance rule). The claims those
successors touch are verified in turn, down to ``k = 0``, which claims nothing.

A start is ``safe`` when its relative state lies in the cell whose ``max_steps`` claim it
meets (``rho >= r``), and every claim in that claim's dependency closure verifies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from gs_marl.certify.certificate import Certificate, CertificateError
from gs_marl.config import EngagementConfig

_TAU = 2.0 * math.pi
# failure codes, for messages
_OK, _RED_FIRES, _TOO_CLOSE, _HOLDS_ORIGIN, _BAD_ACTION = 0, 1, 2, 3, 4
_WHY = {
    _RED_FIRES: "red may fire after the step",
    _TOO_CLOSE: "a successor lands nearer than the threshold it needs",
    _HOLDS_ORIGIN: "a successor box holds blue's position",
    _BAD_ACTION: "the action is not one of blue's 10 (nor the distance rule with its distance)",
}


@numba.njit(cache=True)
def _w(a):
    return a - _TAU * math.floor((a + math.pi) / _TAU)


@numba.njit(cache=True)
def _cos_bounds(a, b):
    lo = min(math.cos(a), math.cos(b))
    hi = max(math.cos(a), math.cos(b))
    if math.floor(b / _TAU) != math.floor(a / _TAU):  # a multiple of 2 pi lies in (a, b]
        hi = 1.0
    if math.floor((b + math.pi) / _TAU) != math.floor((a + math.pi) / _TAU):  # an odd multiple of pi
        lo = -1.0
    return lo, hi


@numba.njit(cache=True)
def _box_polar(x0, x1, y0, y1):
    """(near, far, centre angle, lo, hi, holds origin) of an axis-aligned box."""
    nx = 0.0 if (x0 <= 0.0 and x1 >= 0.0) else min(abs(x0), abs(x1))
    ny = 0.0 if (y0 <= 0.0 and y1 >= 0.0) else min(abs(y0), abs(y1))
    near = math.sqrt(nx * nx + ny * ny)
    far = math.sqrt(max(x0 * x0, x1 * x1) + max(y0 * y0, y1 * y1))
    if x0 <= 0.0 and x1 >= 0.0 and y0 <= 0.0 and y1 >= 0.0:
        return near, far, 0.0, 0.0, 0.0, True
    mid = math.atan2(y0 + y1, x0 + x1)
    lo = 10.0
    hi = -10.0
    for cx in (x0, x1):
        for cy in (y0, y1):
            d = _w(math.atan2(cy, cx) - mid)
            if d < lo:
                lo = d
            if d > hi:
                hi = d
    return near, far, mid, lo, hi, False


@numba.njit(cache=True)
def _verify_piece(ra, rb, ta, tb, pa, pb, ub, vb, k, thr, rules, split, pad, refs, nref):
    """0 when the step rule proves ``k`` steps for the polar box; else a failure code.
    Appends the (k - 1, theta cell, phi cell) claims it relied on to ``refs``."""
    vr, lim, rng, half, closing = rules[0], rules[1], rules[2], rules[3], rules[4]
    if ra >= rng + closing * k + pad:
        return _OK, nref
    nt = thr.shape[1]
    npf = thr.shape[2]
    dt = _TAU / nt
    dp = _TAU / npf
    # the box turned by -u_b, then seen from its middle bearing: tight along the sight line
    beta = 0.5 * (ta + tb) - ub
    hw = 0.5 * (tb - ta)
    inner = ra * math.cos(hw)
    side = rb * math.sin(hw)
    vbx = -vb * math.cos(beta)
    vby = vb * math.sin(beta)
    lo_phi = pa - lim - ub - pad
    hi_phi = pb + lim - ub + pad
    first = int(math.floor((lo_phi - pad) / dp))
    last = int(math.floor((hi_phi + pad) / dp))
    need = rng + closing * (k - 1) + pad
    for cell in range(first, last + 1):
        e0 = max(lo_phi, cell * dp - pad)
        e1 = min(hi_phi, (cell + 1) * dp + pad)
        if e0 > e1:
            continue
        width = (e1 - e0) / split
        for part in range(split):
            a = e0 + part * width
            b = e1 if part == split - 1 else e0 + (part + 1) * width
            clo, chi = _cos_bounds(a - beta, b - beta)
            slo, shi = _cos_bounds(a - beta - 0.5 * math.pi, b - beta - 0.5 * math.pi)
            x0 = inner + vr * clo + vbx - pad
            x1 = rb + vr * chi + vbx + pad
            y0 = -side + vr * slo + vby - pad
            y1 = side + vr * shi + vby + pad
            near, far, mid, lo, hi, origin = _box_polar(x0, x1, y0, y1)
            if origin:
                return _HOLDS_ORIGIN, nref
            if near < rng + pad:
                # red's nose against the sight line from red to blue (the angles of -box)
                n2, f2, mid2, lo2, hi2, o2 = _box_polar(-x1, -x0, -y1, -y0)
                da = (a - beta) - (mid2 + hi2) - pad
                db = (b - beta) - (mid2 + lo2) + pad
                if db - da >= _TAU - 2.0 * half:
                    return _RED_FIRES, nref
                s0 = _w(da)
                s1 = s0 + (db - da)
                if (s0 < half and s1 > -half) or s1 > _TAU - half:
                    return _RED_FIRES, nref
            wm = _w(mid + beta)
            if far < rng - pad and wm + lo > -half + pad and wm + hi < half - pad:
                continue  # blue fires and red cannot: blue's win
            if k == 1 or near >= need:
                continue
            pc = cell % npf
            t_first = int(math.floor((mid + beta + lo - pad) / dt))
            t_last = int(math.floor((mid + beta + hi + pad) / dt))
            for t in range(t_first, t_last + 1):
                tc = t % nt
                if thr[k - 1, tc, pc] > near:
                    return _TOO_CLOSE, nref
                if nref < refs.shape[0]:
                    refs[nref, 0] = k - 1
                    refs[nref, 1] = tc
                    refs[nref, 2] = pc
                    nref += 1
    return _OK, nref


@numba.njit(cache=True)
def _verify_claim(k, i, j, thr, act, controls, rules, g, refs):
    """(failure code, rho where it failed, number of refs) for the claim (k, i, j)."""
    rho_min, leaf, depth, split, pad = g[0], g[1], int(g[2]), int(g[3]), g[4]
    r = float(thr[k, i, j])
    top = rules[2] + rules[4] * k + pad
    nref = 0
    if r >= top:
        return _OK, r, nref  # the distance rule
    a = int(act[k, i, j])
    if a > 9:
        return _BAD_ACTION, r, nref
    if r < rho_min:
        return _TOO_CLOSE, r, nref
    ub = controls[a, 0]
    vb = controls[a, 1]
    nt = thr.shape[1]
    npf = thr.shape[2]
    ta = i * (_TAU / nt) - pad
    tb = (i + 1) * (_TAU / nt) + pad
    pa = j * (_TAU / npf) - pad
    pb = (j + 1) * (_TAU / npf) + pad
    m = int(math.ceil((r - rho_min) / leaf))
    e = rho_min + m * leaf
    if e > r:
        code, nref = _verify_piece(
            r - pad, e + pad, ta, tb, pa, pb, ub, vb, k, thr, rules, split, pad, refs, nref
        )
        if code != _OK:
            return code, r, nref
    # dyadic blocks of leaves [m, 2**depth), largest first; a failing block is halved
    stack = np.empty((4 * depth + 8, 2), np.int64)
    sp = 0
    stack[0, 0] = depth
    stack[0, 1] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        lv = stack[sp, 0]
        idx = stack[sp, 1]
        lo_leaf = idx << lv
        hi_leaf = lo_leaf + (1 << lv)
        if hi_leaf <= m:
            continue
        ra = rho_min + lo_leaf * leaf
        if ra >= top:
            continue
        rb = rho_min + hi_leaf * leaf
        if lo_leaf >= m:
            mark = nref
            code, nref = _verify_piece(
                ra - pad, rb + pad, ta, tb, pa, pb, ub, vb, k, thr, rules, split, pad, refs, nref
            )
            if code == _OK:
                continue
            nref = mark
            if lv == 0:
                return code, ra, nref
        stack[sp, 0] = lv - 1
        stack[sp, 1] = 2 * idx
        stack[sp + 1, 0] = lv - 1
        stack[sp + 1, 1] = 2 * idx + 1
        sp += 2
    return _OK, r, nref


@numba.njit(cache=True)
def _closure(roots, thr, act, controls, rules, g, state):
    """Verify every claim reachable from ``roots`` ((n, 3) claims); ``state`` marks each
    claim 0 unseen, 1 verified, 2 failed. Returns (first failing claim or -1s, code, rho,
    root index)."""
    K1, nt, npf = thr.shape
    refs = np.empty((200000, 3), np.int64)
    work = np.empty((K1 * nt * npf, 3), np.int64)
    for q in range(roots.shape[0]):
        top = 0
        k0, i0, j0 = roots[q, 0], roots[q, 1], roots[q, 2]
        if state[k0, i0, j0] == 1:
            continue
        work[0, 0] = k0
        work[0, 1] = i0
        work[0, 2] = j0
        top = 1
        state[k0, i0, j0] = 3  # queued
        while top > 0:
            top -= 1
            k, i, j = work[top, 0], work[top, 1], work[top, 2]
            if k == 0:
                state[k, i, j] = 1
                continue
            code, rho, nref = _verify_claim(k, i, j, thr, act, controls, rules, g, refs)
            if code != _OK:
                state[k, i, j] = 2
                return k, i, j, code, rho, q
            if nref >= refs.shape[0]:
                state[k, i, j] = 2
                return k, i, j, 99, rho, q
            state[k, i, j] = 1
            for n in range(nref):
                a, b, c = refs[n, 0], refs[n, 1], refs[n, 2]
                if state[a, b, c] == 0:
                    state[a, b, c] = 3
                    work[top, 0] = a
                    work[top, 1] = b
                    work[top, 2] = c
                    top += 1
    return -1, -1, -1, 0, 0.0, -1


@dataclass
class CheckReport:
    """What the checker found: per start, ``safe`` or why not, and the claims verified."""

    safe: dict = field(default_factory=dict)  #: case -> True / reason string
    claims_verified: int = 0
    seconds: float = 0.0


class CheckFailed(CertificateError):
    """A claim of the certificate does not hold: the message names the case and the cell."""


def _controls(config: EngagementConfig) -> np.ndarray:
    c = np.empty((10, 2))
    for a in range(10):
        c[a, 0] = (a % 5 - 2) * config.blue_turn_step
        c[a, 1] = config.blue_speeds[a // 5]
    return c


def _relative(states: np.ndarray) -> np.ndarray:
    s = np.atleast_2d(np.asarray(states, np.float64))
    dx = s[:, 3] - s[:, 0]
    dy = s[:, 4] - s[:, 1]
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    x = c * dx + sn * dy
    y = c * dy - sn * dx
    return np.stack([np.hypot(x, y), np.arctan2(y, x) % _TAU, (s[:, 5] - s[:, 2]) % _TAU], axis=1)


def start_claims(cert: Certificate, states) -> tuple[np.ndarray, np.ndarray]:
    """The ``max_steps`` claim (k, i, j) of each start (N, 6), and whether the start's
    distance meets that claim's threshold."""
    g = cert.grid
    rel = _relative(states)
    K = cert.thresholds.shape[0] - 1
    i = np.floor(rel[:, 1] / (_TAU / g["n_theta"])).astype(np.int64) % g["n_theta"]
    j = np.floor(rel[:, 2] / (_TAU / g["n_phi"])).astype(np.int64) % g["n_phi"]
    claims = np.stack([np.full(len(i), K), i, j], axis=1)
    # every claim is proved from ``threshold - pad`` up: rounding of rho (1e-15) is covered
    meets = rel[:, 0] >= cert.thresholds[K, i, j].astype(np.float64)
    return claims, meets


def check(cert: Certificate, config: EngagementConfig, starts, cases) -> CheckReport:
    """Re-verify ``cert`` for the given starts ((N, 6) world states) named by ``cases``.

    Raises :class:`CheckFailed` (naming the case and the cell) when a claim some start
    relies on does not hold; a start whose distance is below its claim's threshold is
    reported as not safe (no failure: the certificate makes no claim there)."""
    import time

    t0 = time.perf_counter()
    cert.for_config(config)
    if config.max_steps != cert.thresholds.shape[0] - 1:
        raise CertificateError(
            f"certificate has {cert.thresholds.shape[0] - 1} levels, max_steps is {config.max_steps}"
        )
    g = cert.grid
    rules = np.array(
        [
            config.red_speed,
            config.red_turn_limit,
            config.targeting_range,
            config.targeting_half_angle,
            config.red_speed + max(config.blue_speeds),
        ]
    )
    gv = np.array([g["rho_min"], g["leaf"], float(g["depth"]), float(g["red_split"]), g["pad"]])
    thr = np.ascontiguousarray(cert.thresholds)
    if not np.all(np.isfinite(thr)) or thr.min() < 0:
        raise CheckFailed("thresholds hold a negative or non-finite value")
    claims, meets = start_claims(cert, starts)
    report = CheckReport()
    roots = claims[meets]
    root_cases = [c for c, m in zip(cases, meets) if m]
    state = np.zeros(thr.shape, np.int8)
    k, i, j, code, rho, q = _closure(roots, thr, cert.actions, _controls(config), rules, gv, state)
    if k >= 0:
        why = _WHY.get(int(code), "the claim references more cells than the checker holds")
        raise CheckFailed(
            f"case {root_cases[q]}: claim of {k} steps for cell (theta {i}, phi {j}) fails at "
            f"distance {rho:.6f} m under action {int(cert.actions[k, i, j])}: {why}"
        )
    for c, m, cl in zip(cases, meets, claims):
        r = float(cert.thresholds[tuple(cl)])
        report.safe[int(c)] = True if m else f"distance below the threshold {r:.4f} m of its cell"
    report.claims_verified = int((state == 1).sum())
    report.seconds = time.perf_counter() - t0
    return report
