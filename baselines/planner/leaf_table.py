"""The planner's leaf tables: per cell of the relative state, a proven lower bound on the steps
blue needs to win against the greedy shooter, built by backward reachability with sound
interval images of one step (docs/planner.md, "Leaf table").

* :func:`leaf_table` -- builds a :class:`planner.LeafTable` of a configuration;
* :func:`terminal_cells` -- the cells whose every state has ended (blue may fire, or red);
* the numba interval geometry the images rest on (``_polar_images``, ``_polar_hits``,
  ``_cos_range``, ``_box_bearing``, ...).

The certification tool (``certify.py``) reads the tables as admissible bounds of its
exhaustive search; the search library (``planner.py``) reads them by :func:`planner.table_value`.
This module imports the library, under the module name ``policy.py`` loads it by.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config

HERE = Path(__file__).resolve().parent


def _load_planner():
    """The search library, under the module name ``policy.py`` loads it by (one copy, one
    compilation, in a process that loads both)."""
    name = "gs_marl_baselines_planner_search"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, HERE / "planner.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


planner = _load_planner()

#: Not cached on disk, like the library's loops: this file is loaded under several module
#: names (a script, the tests), and numba's cache pickles the module name.
_njit = numba.njit(cache=False)

#: Slack of the leaf table's cells and images (docs/planner.md, "Leaf table").
TABLE_SLACK = 1e-9


def leaf_table(
    config: EngagementConfig | str = "reference",
    K: int = 4,
    cell: float = 0.01,
    cell_angle: float = math.radians(1.0),
    log=None,
    rho0: float = 0.0,
    terminal: bool = True,
    base: planner.LeafTable | None = None,
) -> planner.LeafTable:
    """Build the leaf table up to ``K`` steps (docs/planner.md, "Leaf table"): P_1 = cells
    whose one-step image may hold a win, P_k = P_{k-1} + cells whose image meets a cell of
    P_{k-1} that is not terminal (``terminal`` = False: terminal cells count too, the first
    version). ``rho0`` > 0: separation cells of relative width ``cell`` about rho0 + rho
    (finer near red, where the bearing of a short separation is most sensitive).
    ``base``: a table of the same configuration, geometry and ``terminal`` built to fewer
    steps; its levels are kept and only levels ``base.K + 1`` to ``K`` are swept (the result
    equals a fresh build: level k only touches cells within range + k * closing, all inside
    ``base`` for k <= base.K)."""
    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    closing = max(cfg.blue_speeds) + cfg.red_speed
    reach = cfg.targeting_range + K * closing
    if rho0 > 0.0:
        nr = int(math.ceil(math.log1p(reach / rho0) / cell)) + 2
    else:
        nr = int(math.ceil(reach / cell)) + 2
    na = int(math.ceil(kernel.TWO_PI / cell_angle))
    wa = kernel.TWO_PI / na
    B = np.full((nr, na, na), K + 1, np.uint8)
    first = 1
    if base is not None:
        for name, got, want in (
            ("cell", base.cell, cell),
            ("rho0", base.rho0, rho0),
            ("angle cells", base.values.shape[1:], (na, na)),
        ):
            if got != want:
                raise ValueError(f"base: its {name} is {got!r}, this table's {want!r}")
        if base.K >= K or base.values.shape[0] > nr:
            raise ValueError(
                f"base: K={base.K} with {base.values.shape[0]} separation cells, "
                f"not fewer steps than K={K} ({nr} cells)"
            )
        v = base.values
        B[: v.shape[0]] = np.where(v <= base.K, v, K + 1)
        first = base.K + 1
    Q = np.zeros((1, 1, 1), np.int32)
    params = planner.engagement_params(cfg)
    live = (
        ~terminal_cells(nr, na, cell, wa, rho0, cfg.targeting_range, cfg.targeting_half_angle)
        if terminal
        else np.ones((nr, na, na), np.bool_)
    )
    for k in range(first, K + 1):
        if k > 1:
            Q = np.zeros((nr + 1, na + 1, na + 1), np.int32)
            Q[1:, 1:, 1:] = ((B < k) & live).astype(np.int32).cumsum(0).cumsum(1).cumsum(2)
        added = _table_sweep(B, Q, k, cell, wa, wa, params, closing, rho0)
        if log:
            log(f"leaf table k={k}: {added} cells added ({time.perf_counter() - t0:.1f} s)")
    return planner.LeafTable(B, K, cell, wa, wa, time.perf_counter() - t0, rho0)


def terminal_cells(nr, na, wr, wa, rho0, rng, half):
    """Cells every state of which (within twice the slack) ends the game: in range and in
    red's sector (red wins) or in blue's (blue can fire: a blue or a red win). A step into
    such a cell is never a continuation (docs/planner.md, "Leaf table", terminal cells)."""
    s = TABLE_SLACK
    edges = np.array([planner.rho_edge(i + 1, wr, rho0) for i in range(nr)])
    near = edges + 2 * s < rng
    lo = -math.pi + np.arange(na) * wa
    red = (lo - 2 * s > -half) & (lo + wa + 2 * s < half)
    lo = np.arange(na) * wa
    blue = (lo - 2 * s > math.pi - half) & (lo + wa + 2 * s < math.pi + half)
    return near[:, None, None] & (red[None, :, None] | blue[None, None, :])


@_njit
def _table_sweep(B, Q, k, wr, wphi, wpsi, params, closing, rho0):
    """One level of the leaf table: every cell not yet in P_{k-1} whose image under some
    action may hold a win (k = 1) or meets a cell of P_{k-1} (prefix sums Q, k > 1) gets
    B = k."""
    turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps = params
    s = TABLE_SLACK
    nr, nphi, npsi = B.shape
    out = np.empty((3, 8))
    rs = np.empty((2, 2), np.int64)
    added = 0
    for ir in range(nr):
        r0 = planner.rho_edge(ir, wr, rho0) - s
        r1 = planner.rho_edge(ir + 1, wr, rho0) + s
        if r0 >= rng + k * closing + s:
            break  # the distance bound: no win within k steps
        for ip in range(nphi):
            p0 = -math.pi + ip * wphi - s
            p1 = -math.pi + (ip + 1) * wphi + s
            if k == 1:
                # the final-step lemma: a win in the next step needs rho < Rmax(BU), BU = red's
                # new heading off the old line of sight, max(0, |phi| - R) <= bu over the cell
                bu = max(abs(p0), abs(p1)) - red_limit
                if bu < 0.0:
                    bu = 0.0
                if r0 >= planner.final_step_reach(bu, rng, half, red_speed, fast) + s:
                    continue
            for iq in range(npsi):
                if B[ir, ip, iq] < k:
                    continue
                s0 = iq * wpsi - s
                s1 = (iq + 1) * wpsi + s
                hit = False
                for a in range(10):
                    bt, v = kernel.blue_controls_one(a, turn_step, slow, fast)
                    m = _polar_images(r0, r1, p0, p1, s0, s1, bt, v, red_speed, red_limit, out)
                    for q in range(m):
                        if k == 1:
                            hit = _polar_may_win(out[q], rng, half)
                        else:
                            hit = _polar_hits(Q, out[q], nr, nphi, npsi, wr, wphi, wpsi, rs, rho0)
                        if hit:
                            break
                    if hit:
                        break
                if hit:
                    B[ir, ip, iq] = k
                    added += 1
    return added


@_njit
def _polar_images(r0, r1, p0, p1, s0, s1, bt, v, red_speed, red_limit, out):
    """Boxes (rho0', rho1', phi0', phi1', psi0', psi1') covering the relative state after one
    step by blue's controls (bt, v) from every state with rho in [r0, r1], phi in [p0, p1],
    psi in [s0, s1] (phi: red's angle-off, the bearing of blue in red's frame; psi = blue's
    heading in red's frame minus phi), red flying pure pursuit: one box per regime of red's
    turn rt, with alpha = phi - rt red's new heading off the old line of sight: unsaturated
    (|phi| <= R, alpha = 0), +R and -R (alpha = phi -+ R; a bearing within 1e-9 of pi turns
    -R, the kernel's reversal tie-break). In the frame of the line at alpha,
    q = (rho + v cos u - v_red cos alpha, v sin u + v_red sin alpha), u = psi + bt, and
    rho' = |q|, phi' = alpha + angle(q), psi' = u - angle(q); columns 6, 7 bound
    phi' + psi' = alpha + u. Returns the number of boxes."""
    s = TABLE_SLACK
    R = red_limit
    m = 0
    u0 = s0 + bt
    u1 = s1 + bt
    cul, cuh = _cos_range(u0, u1)
    sul, suh = _cos_range(u0 - 0.5 * math.pi, u1 - 0.5 * math.pi)
    for regime in range(3):
        if regime == 0:
            ok, a0, a1 = _meets(p0, p1, -R - s, R + s)
            a0, a1 = -s, s
        elif regime == 1:
            ok, a0, a1 = _meets(p0, p1, R - s, math.pi + s)
            a0 -= R
            a1 -= R
        else:
            ok, a0, a1 = _meets(p0, p1, -math.pi - 1e-8, -R + s)
            a0 += R
            a1 += R
        if not ok:
            continue
        cal, cah = _cos_range(a0, a1)
        sal, sah = _cos_range(a0 - 0.5 * math.pi, a1 - 0.5 * math.pi)
        qx0 = r0 + v * cul - red_speed * cah - s
        qx1 = r1 + v * cuh - red_speed * cal + s
        qy0 = v * sul + red_speed * sal - s
        qy1 = v * suh + red_speed * sah + s
        dx = qx0 if qx0 > 0.0 else (-qx1 if qx1 < 0.0 else 0.0)
        dy = qy0 if qy0 > 0.0 else (-qy1 if qy1 < 0.0 else 0.0)
        ax = max(abs(qx0), abs(qx1))
        ay = max(abs(qy0), abs(qy1))
        out[m, 0] = math.sqrt(dx * dx + dy * dy) - s
        out[m, 1] = math.sqrt(ax * ax + ay * ay) + s
        bl, bh, full = _box_bearing(qx0, qx1, qy0, qy1)
        if full:
            out[m, 2] = -math.pi
            out[m, 3] = 3.0 * math.pi
            out[m, 4] = 0.0
            out[m, 5] = 4.0 * math.pi
        else:
            out[m, 2] = a0 + bl - s
            out[m, 3] = a1 + bh + s
            out[m, 4] = u0 - bh - s
            out[m, 5] = u1 - bl + s
        # phi' + psi' = alpha + u (blue's new heading in red's new frame): no angle(q) in it
        out[m, 6] = a0 + u0 - s
        out[m, 7] = a1 + u1 + s
        m += 1
    return m


@_njit
def _polar_may_win(img, rng, half):
    """May a relative state of the image ``img`` (rho' >= img[0], phi' in [img[2], img[3]],
    psi' in [img[4], img[5]], phi' + psi' in [img[6], img[7]], angles modulo 2*pi) be a blue
    win? A win needs rho' < range, |wrap(psi' - pi)| < half (blue can fire) and
    |wrap(phi')| >= half (red cannot, being in range). With psi' = sum - phi', blue's
    condition puts phi' in [sum0 - pi - half, sum1 - pi + half]; that part of phi''s range
    must reach |wrap(phi')| >= half."""
    s = TABLE_SLACK
    if img[0] >= rng + s:
        return False
    if not _near_multiple(img[4] - math.pi, img[5] - math.pi, half + s):
        return False
    p0 = img[2]
    p1 = img[3]
    if p1 - p0 >= kernel.TWO_PI:
        p0, p1 = -math.pi, math.pi
    c0 = img[6] - math.pi - half - s
    c1 = img[7] - math.pi + half + s
    if (p1 - p0) + (c1 - c0) >= kernel.TWO_PI:
        p0, p1 = c0, c1  # the intervals could meet twice: keep the superset [c0, c1]
    else:
        ok, p0, p1 = _meets(p0, p1, c0, c1)
        if not ok:
            return False
    if p1 - p0 < kernel.TWO_PI:
        n = math.floor(0.5 * (p0 + p1) / kernel.TWO_PI + 0.5)
        if p0 - kernel.TWO_PI * n > -half + s and p1 - kernel.TWO_PI * n < half - s:
            return False
    return True


@_njit
def _polar_hits(Q, img, nr, nphi, npsi, wr, wphi, wpsi, rs, rho0):
    """True iff the image ``img`` meets a cell counted in the prefix sums Q: per phi' cell
    of its range, the psi' cells of [img[4], img[5]] and of [sum0 - phi'_hi, sum1 - phi'_lo]
    (rho beyond the table: no cell)."""
    if img[0] > planner.rho_edge(nr, wr, rho0):
        return False
    i0 = max(0, planner.rho_index(img[0], wr, rho0))
    i1 = min(nr - 1, planner.rho_index(img[1], wr, rho0))
    if i1 < i0:
        return False
    x0 = i0
    x1 = i1 + 1
    j0 = int(math.floor((img[2] + math.pi) / wphi))
    j1 = int(math.floor((img[3] + math.pi) / wphi))
    if j1 - j0 + 1 > nphi:
        j1 = j0 + nphi - 1
    for j in range(j0, j1 + 1):
        lo = -math.pi + j * wphi
        hi = lo + wphi
        a = max(img[4], img[6] - hi)
        b = min(img[5], img[7] - lo)
        if b < a:
            continue
        y0 = j % nphi
        y1 = y0 + 1
        n2 = _ring_ranges(a, b, wpsi, npsi, rs)
        for c in range(n2):
            z0 = rs[c, 0]
            z1 = rs[c, 1] + 1
            cnt = (
                Q[x1, y1, z1]
                - Q[x0, y1, z1]
                - Q[x1, y0, z1]
                + Q[x0, y0, z1]
                - Q[x1, y1, z0]
                + Q[x0, y1, z0]
                + Q[x1, y0, z0]
                - Q[x0, y0, z0]
            )
            if cnt > 0:
                return True
    return False


@_njit
def _cos_range(a0, a1):
    """(min, max) of cos over [a0, a1], a1 >= a0 (endpoints, and the extremes inside)."""
    if a1 - a0 >= kernel.TWO_PI:
        return -1.0, 1.0
    c0 = math.cos(a0)
    c1 = math.cos(a1)
    lo = min(c0, c1)
    hi = max(c0, c1)
    if kernel.TWO_PI * math.ceil(a0 / kernel.TWO_PI) <= a1:
        hi = 1.0
    if math.pi + kernel.TWO_PI * math.ceil((a0 - math.pi) / kernel.TWO_PI) <= a1:
        lo = -1.0
    return lo, hi


@_njit
def _box_bearing(x0, x1, y0, y1):
    """(lo, hi, full): atan2(y, x) of every point of the box lies in [lo, hi] modulo 2*pi
    (widened by the slack); full: the box comes within 1e-5 of the origin (every bearing;
    farther out, a float error of 1e-14 in a position moves its bearing by < 1e-9)."""
    s = TABLE_SLACK
    g = 1e-5
    if x0 <= g and x1 >= -g and y0 <= g and y1 >= -g:
        return -math.pi, math.pi, True
    # a box off the origin subtends less than pi, its extreme bearings at corners; offsets
    # from the centre's bearing lie in (-pi, pi)
    c = math.atan2(0.5 * (y0 + y1), 0.5 * (x0 + x1))
    lo = 0.0
    hi = 0.0
    for q in range(4):
        x = x0 if q & 1 else x1
        y = y0 if q & 2 else y1
        dd = kernel.wrap_angle(math.atan2(y, x) - c)
        if dd < lo:
            lo = dd
        if dd > hi:
            hi = dd
    return c + lo - s, c + hi + s, False


@_njit
def _meets(lo, hi, a, b):
    """The part of [lo, hi] that meets [a, b] modulo 2*pi, shifted next to [a, b]:
    (found, lo', hi'). Both intervals are short enough (together under 2*pi) to meet once."""
    for n in range(-2, 3):
        l2 = lo - kernel.TWO_PI * n
        h2 = hi - kernel.TWO_PI * n
        if h2 >= a and l2 <= b:
            return True, max(l2, a), min(h2, b)
    return False, 0.0, 0.0


@_njit
def _near_multiple(d0, d1, thr):
    """True iff some a in [d0, d1] is within thr of a multiple of 2*pi."""
    m = math.ceil((d0 - thr) / kernel.TWO_PI)
    return kernel.TWO_PI * m <= d1 + thr


@_njit
def _ring_ranges(a0, a1, w, nc, out):
    """Cell index ranges (first, last) of the angle interval [a0, a1] on a ring of nc cells of
    width w starting at angle ``start`` = 0: one range, two (wrapping) or all."""
    i0 = int(math.floor(a0 / w))
    i1 = int(math.floor(a1 / w))
    if i1 - i0 + 1 >= nc:
        out[0, 0] = 0
        out[0, 1] = nc - 1
        return 1
    i0 = i0 % nc
    i1 = i1 % nc
    if i0 <= i1:
        out[0, 0] = i0
        out[0, 1] = i1
        return 1
    out[0, 0] = i0
    out[0, 1] = nc - 1
    out[1, 0] = 0
    out[1, 1] = i1
    return 2
