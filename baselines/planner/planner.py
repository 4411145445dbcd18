"""The optimal planner: shortest winning action sequences against the greedy shooter.

Red's policy is known and the rules are deterministic, so blue's game against the greedy
shooter is a deterministic shortest-path problem. Two searches, both simulating every step
with the kernel's element functions (:mod:`gs_marl.kernel`: ``_blue_controls``,
``_pursuit_turn``, ``_advance`` -- the one implementation of the rules; nothing here steps
a state by any other code):

* :func:`solve` -- the **upper bound**: breadth-first search over blue's 10 actions per step.
  Every kept state is an exact float64 world state simulated from the real start, so the
  returned sequence replays bit for bit in any env that uses the kernel. States are
  de-duplicated on a grid of the relative state (blue's observation: x, y in red's frame and
  the relative heading), first come first kept; the grid makes the search fast and may make
  it miss the optimum, never return a non-winning sequence.
* :func:`certify` -- the **lower bound**: depth-first search over *every* action sequence
  (no de-duplication) pruned only by admissible bounds (docs/planner.md proves each). If no
  win exists in fewer than ``target`` steps the search says so, and ``target`` is proven
  optimal; if it meets a shorter win it returns it (a better upper bound).

Both are deterministic. Run ``python baselines/planner/planner.py --help`` for the command
that writes ``leaderboard/optimal_capture.csv``.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config

#: Default de-duplication grid of the BFS: relative position (m) and relative heading (rad).
DEFAULT_CELL = 0.01
DEFAULT_CELL_HEADING = math.radians(2.0)
#: The BFS grid covers relative positions within this many metres of red (per axis).
DEFAULT_RADIUS = 3.0
#: Slack added to every admissible bound's threshold so float rounding can never prune a win.
BOUND_SLACK = 1e-9

_NONE, _BLUE = 0, 1
#: Not cached on disk: this file is loaded under several module names (a script, the board,
#: the tests), and numba's cache pickles the module name, so a cached entry can poison another.
_njit = numba.njit(cache=False)


def _params(cfg: EngagementConfig) -> tuple:
    slow, fast = cfg.blue_speeds
    return (cfg.blue_turn_step, slow, fast, cfg.red_speed, cfg.red_turn_limit,
            cfg.targeting_range, cfg.targeting_half_angle, cfg.max_steps)


# --------------------------------------------------------------------------- numba core
@_njit
def _step_greedy(S, BO, RO, T, OC, BF, RF, i, action, turn_step, slow, fast, red_speed,
                 red_limit, rng, half, max_steps):
    """One step of row i against the greedy shooter: the kernel's _step_actions_loop body."""
    bt, bv = kernel._blue_controls(action, turn_step, slow, fast)
    rt = kernel._pursuit_turn(RO[i, 0], RO[i, 1], RO[i, 2], red_limit)
    kernel._advance(S, T, OC, i, bt, bv, rt, red_speed, rng, half, max_steps, BF, RF, BO, RO)


@_njit
def _distance_steps(bx, by, closing, rng):
    """Fewest steps from relative position (bx, by) to any separation below ``rng``."""
    d = math.sqrt(bx * bx + by * by)
    if d < rng:
        return 1
    return int(math.floor((d - rng - 1e-9) / closing)) + 1


@_njit
def _bfs_layer(S, BO, RO, depth, params, inv_cell, inv_cell_h, limit_depth, closing,
               nS, nBO, nRO, parent, act, T, OC, BF, RF, seen, half_n, n_h, mode, tab, geom,
               tab_k):
    """Expand every frontier row by the 10 actions; keep the first state of each grid cell.

    Returns (kept count, index of the first winning child or -1). Child rows are written
    into nS/nBO/nRO; parent/act say where each came from. With ``limit_depth``, children the
    bound of index ``mode`` (1 joint, 2 fire) or the leaf table (``tab_k`` > 0) prove unable
    to win by then are dropped.
    """
    turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps = params
    m = 0
    n = S.shape[0]
    for i in range(n):
        for a in range(10):
            for k in range(6):
                nS[m, k] = S[i, k]
            for k in range(3):
                nBO[m, k] = BO[i, k]
                nRO[m, k] = RO[i, k]
            T[m] = depth - 1
            OC[m] = _NONE
            _step_greedy(nS, nBO, nRO, T, OC, BF, RF, m, a, turn_step, slow, fast, red_speed,
                         red_limit, rng, half, max_steps)
            if OC[m] == _BLUE:
                parent[m] = i
                act[m] = a
                return m, m
            if OC[m] != _NONE:
                continue
            if limit_depth > 0:
                left = limit_depth - depth
                if _distance_steps(nBO[m, 0], nBO[m, 1], closing, rng) > left:
                    continue
                if left <= tab_k and _table_value(tab, geom, nBO[m, 0], nBO[m, 1],
                                                  nBO[m, 2]) > left:
                    continue
                if mode == 1 and _joint_steps(nBO[m, 0], nBO[m, 1], nBO[m, 2], closing,
                                              2.0 * turn_step, rng, half, red_speed, slow, fast,
                                              red_limit, left) > left:
                    continue
                if mode == 2 and _fire_steps(nBO[m, 0], nBO[m, 1], nBO[m, 2], closing,
                                             2.0 * turn_step, rng, half, red_speed, slow, fast,
                                             red_limit, left) > left:
                    continue
            ix = int(math.floor(nBO[m, 0] * inv_cell)) + half_n
            iy = int(math.floor(nBO[m, 1] * inv_cell)) + half_n
            ih = int(math.floor(nBO[m, 2] * inv_cell_h))
            if ih >= n_h:
                ih = n_h - 1
            if ix < 0 or iy < 0 or ix >= 2 * half_n or iy >= 2 * half_n:
                continue  # beyond the grid: farther than any win within max_depth needs
            bit = (ix * 2 * half_n + iy) * n_h + ih
            word = bit >> 6
            b = np.uint64(1) << np.uint64(bit & 63)
            if seen[word] & b:
                continue
            seen[word] |= b
            parent[m] = i
            act[m] = a
            m += 1
    return m, -1


@dataclass
class Plan:
    """A search's answer for one start."""

    steps: int | None  #: capture time of ``actions`` (None: no win found within max_depth)
    actions: list[int] = field(default_factory=list)  #: blue's action indices, one per step
    nodes: int = 0  #: states simulated
    seconds: float = 0.0


def _start(start) -> np.ndarray:
    s = kernel.as_states(start)
    if s.shape[0] != 1:
        raise ValueError(f"one start at a time, got {s.shape[0]}")
    return s


def solve(start, config: EngagementConfig | str = "reference", cell: float = DEFAULT_CELL,
          cell_heading: float = DEFAULT_CELL_HEADING, max_depth: int | None = None,
          limit_depth: int = 0, closed: bool = True, radius: float = DEFAULT_RADIUS,
          max_nodes: int | None = None, bound: str = "joint", table=None) -> Plan:
    """Upper bound: BFS with grid de-duplication from world state ``start`` (6,).

    Returns the first depth at which some kept state wins, with its action sequence.
    ``limit_depth`` > 0 drops states that the admissible bounds (distance, and ``bound``:
    "joint" or "fire"; and the leaf table ``table`` if given) prove cannot win by then.
    ``closed``: a grid cell met at any earlier depth is not re-entered (else only within
    a layer). States farther than ``radius`` from red are not expanded. ``max_nodes``
    stops the search (no plan) once that many states were simulated.
    """
    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    S = _start(start)
    bf, rf = kernel.can_fire(S, cfg)
    if bf[0] or rf[0]:
        raise ValueError("the start is a firing state")
    BO, RO = kernel.observe(S)
    params = _params(cfg)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    max_depth = cfg.max_steps if max_depth is None else min(max_depth, cfg.max_steps)
    half_n = int(math.ceil(radius / cell))
    n_h = int(math.ceil(kernel.TWO_PI / cell_heading))
    seen = np.zeros(((2 * half_n) ** 2 * n_h + 63) // 64, np.uint64)
    mode = BOUNDS.index(bound)
    if mode < 1:
        raise ValueError("the BFS prunes by the joint or the fire bound")
    tab, geom, tab_k = _table_args(table)
    parents: list[np.ndarray] = []
    acts: list[np.ndarray] = []
    nodes = 0
    for depth in range(1, max_depth + 1):
        n = S.shape[0]
        if n == 0:
            break
        cap = 10 * n
        if max_nodes is not None and nodes + cap > max_nodes:
            break
        nS = np.empty((cap, 6))
        nBO = np.empty((cap, 3))
        nRO = np.empty((cap, 3))
        parent = np.empty(cap, np.int64)
        act = np.empty(cap, np.int8)
        T = np.empty(cap, np.int64)
        OC = np.empty(cap, np.int8)
        BF = np.empty(cap, np.bool_)
        RF = np.empty(cap, np.bool_)
        if not closed:
            seen[:] = 0
        m, win = _bfs_layer(S, BO, RO, depth, params, 1.0 / cell, 1.0 / cell_heading,
                            limit_depth, closing, nS, nBO, nRO, parent, act, T, OC, BF, RF, seen,
                            half_n, n_h, mode, tab, geom, tab_k)
        if win >= 0:
            nodes += int(win) + 1
            seq = [int(act[win])]
            p = int(parent[win])
            for par, ac in zip(reversed(parents), reversed(acts)):
                seq.append(int(ac[p]))
                p = int(par[p])
            return Plan(depth, seq[::-1], nodes, time.perf_counter() - t0)
        nodes += cap
        parents.append(parent[:m].copy())
        acts.append(act[:m].copy())
        S, BO, RO = nS[:m], nBO[:m], nRO[:m]
    return Plan(None, [], nodes, time.perf_counter() - t0)


def solve_deepening(start, config: EngagementConfig | str = "reference",
                    cell: float = DEFAULT_CELL, cell_heading: float = DEFAULT_CELL_HEADING,
                    max_depth: int | None = None, radius: float = DEFAULT_RADIUS,
                    bound: str = "joint", table=None, first_depth: int = 0) -> Plan:
    """Upper bound, faster: the BFS of :func:`solve` with a target depth D, every state that
    the admissible bounds prove cannot win within D dropped; D = the root bound (or
    ``first_depth`` if larger), +1, ... (``bound``, ``table``: as in :func:`solve`).

    Returns the first (smallest-D) win; nodes and seconds cover all passes.
    """
    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    max_depth = cfg.max_steps if max_depth is None else min(max_depth, cfg.max_steps)
    nodes = 0
    for D in range(max(root_bound(start, cfg, "joint"), first_depth), max_depth + 1):
        p = solve(start, cfg, cell=cell, cell_heading=cell_heading, max_depth=D,
                  limit_depth=D, radius=radius, bound=bound, table=table)
        nodes += p.nodes
        if p.steps is not None:
            return Plan(p.steps, p.actions, nodes, time.perf_counter() - t0)
    return Plan(None, [], nodes, time.perf_counter() - t0)


# --------------------------------------------------------------------------- certification
@_njit
def _heading_steps(bx, by, bh, closing, turn_max, rng, half):
    """Fewest steps before blue's nose can be within ``half`` of the line of sight to red.

    Blue's angle-off e = wrap(h_blue - bearing(blue -> red)), in red's frame (bx, by, bh),
    changes per step by at most blue's largest turn plus the rotation of the line of sight,
    which is at most asin(closing / rho) while the separation rho exceeds ``closing`` (else
    pi), with rho at least d - closing * j after j steps. Proof: docs/planner.md.
    """
    d = math.sqrt(bx * bx + by * by)
    e = abs(kernel._wrap(bh - math.atan2(-by, -bx)))
    need = e - half - 1e-9
    if need < 0.0:
        return 1
    total = 0.0
    for j in range(1, 1000):
        rho = d - closing * (j - 1)
        if rho > closing:
            total += turn_max + math.asin(closing / rho)
        else:
            return j
        if total >= need:
            return j
    return 1000


@_njit
def _sight_rotation(rho, c, perp, cl):
    """Largest rotation of the line of sight in one step (docs/planner.md, joint bound, item 3):
    separation at least ``rho``, relative displacement at most ``c``, its crossing component at
    most ``perp`` and its closing component at most ``cl``."""
    if rho <= c:
        theta = math.pi
    else:
        tangent = c * math.sqrt(rho * rho - c * c) / rho
        if perp >= tangent:
            theta = math.asin(c / rho)
        else:
            theta = math.atan2(perp, rho - math.sqrt(c * c - perp * perp))
    if rho - cl > 0.0:
        t2 = math.atan2(perp, rho - cl)
        if t2 < theta:
            theta = t2
    return theta


@_njit
def _joint_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast, red_limit,
                 max_j=1000):
    """Fewest steps to a state with separation < ``rng`` AND blue's angle-off < ``half``.

    Tracks lower bounds together: rho on the separation, L on blue's |angle-off| (blue's
    heading against the line of sight to red) and M on red's |angle-off| (red's heading
    against the line of sight to blue). In a step blue's new heading is at least
    A = L - turn_max off the old line of sight and red's exactly max(0, |phi| - R) >= M - R
    (red turns toward blue by at most R), so each side closes at most v*cos(angle) and moves
    across the line of sight at most v*sin(angle) (angle >= pi/2) or v. That bounds the
    step's closing and its line-of-sight rotation theta; then L' = L - turn_max - theta,
    M' = max(0, M - R) - theta, rho' = rho - closing. Proof and monotonicity: docs/planner.md.
    Returns at most ``max_j + 1`` (the search only asks whether the bound exceeds max_j).
    """
    rho = math.sqrt(bx * bx + by * by)
    L = abs(kernel._wrap(bh - math.atan2(-by, -bx)))
    M = abs(kernel._wrap(math.atan2(by, bx)))
    c = closing
    half_pi = 0.5 * math.pi
    for j in range(1, max_j + 1):
        A = L - turn_max
        if A < 0.0:
            A = 0.0
        B = M - red_limit
        if B < 0.0:
            B = 0.0
        cA = math.cos(A)
        cl = red_speed * math.cos(B) + (fast * cA if cA >= 0.0 else slow * cA)
        perp = ((red_speed * math.sin(B) if B >= half_pi else red_speed)
                + (fast * math.sin(A) if A >= half_pi else fast))
        if perp > c:
            perp = c
        theta = _sight_rotation(rho, c, perp, cl)
        L = L - turn_max - theta
        M = B - theta
        rho = rho - cl
        if rho < 0.0:
            rho = 0.0
        if L < half + 1e-9 and rho < rng + 1e-9:
            return j
        if L < 0.0:
            L = 0.0
        if M < 0.0:
            M = 0.0
    return max_j + 1


@_njit
def _final_step_reach(b_up, rng, half, red_speed, fast):
    """Largest separation before a step in which blue can win, red's new heading within b_up
    of the old line of sight (red to blue).

    In the step's last frame (red's new pose at the origin, heading +x), the old relative
    position is p = (v_red, 0) + s*e(g) + v*e(g + eps) with s = the new separation (< range),
    |g| >= half (red cannot fire), |eps| < half (blue can), v <= fast; red flew along its new
    heading, so |angle(p)| <= b_up. Then |p| <= (v_red + fast + cos(half) * min(range,
    (v_red + fast) sin(b_up) / sin(half - b_up))) / cos(b_up) while b_up < half; no limit
    past that (the caller's distance bound applies). Proof: docs/planner.md.
    """
    if b_up >= half:
        return 1e300
    s = (red_speed + fast) * math.sin(b_up) / math.sin(half - b_up)
    if s > rng:
        s = rng
    return (red_speed + fast + math.cos(half) * s) / math.cos(b_up)


@_njit
def _fire_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast, red_limit,
                max_j=1000):
    """The joint bound sharpened by red's pursuit and red's fire rule.

    On top of the lower bounds of :func:`_joint_steps` (rho, L, M) it tracks UPPER bounds on
    both angle-offs: U on red's (red turns toward blue by exactly min(|phi|, R), so its new
    heading is at most BU = max(0, U - R) off the old line of sight, and then
    U' = BU + theta) and E on blue's (E' = E + turn_max + theta). They bound each side's
    crossing speed by v*sin(upper) while the upper angle is below pi/2, which shrinks theta.
    Each side's own crossing turns the line of sight away from its own nose, so blue's
    angle-off falls by at most the rotation that red's crossing can make (th_r) and red's by
    at most blue's (th_b): L' = min(A - th_r, pi - theta), M' = min(B - th_b, pi - theta).
    A win in step j also needs red unable to fire: U_j >= half, and (final-step lemma,
    :func:`_final_step_reach`) rho_{j-1} < the largest separation from which one step can
    put blue in front of red's sector with BU_j. Proof: docs/planner.md.
    Returns at most ``max_j + 1``.
    """
    rho = math.sqrt(bx * bx + by * by)
    L = abs(kernel._wrap(bh - math.atan2(-by, -bx)))
    E = L
    M = abs(kernel._wrap(math.atan2(by, bx)))
    U = M
    c = closing
    half_pi = 0.5 * math.pi
    for j in range(1, max_j + 1):
        A = L - turn_max
        if A < 0.0:
            A = 0.0
        AU = E + turn_max
        if AU > math.pi:
            AU = math.pi
        B = M - red_limit
        if B < 0.0:
            B = 0.0
        BU = U - red_limit
        if BU < 0.0:
            BU = 0.0
        cA = math.cos(A)
        cl = red_speed * math.cos(B) + (fast * cA if cA >= 0.0 else slow * cA)
        if B >= half_pi:
            pr = red_speed * math.sin(B)
        elif BU < half_pi:
            pr = red_speed * math.sin(BU)
        else:
            pr = red_speed
        if A >= half_pi:
            pb = fast * math.sin(A)
        elif AU < half_pi:
            pb = fast * math.sin(AU)
        else:
            pb = fast
        if pr > c:
            pr = c
        if pb > c:
            pb = c
        perp = pr + pb
        if perp > c:
            perp = c
        theta = _sight_rotation(rho, c, perp, cl)
        # each side's own crossing turns the line of sight away from its own nose: blue's
        # angle-off can fall only by the rotation red's crossing makes, red's only by blue's
        if rho - cl > 0.0:
            th_r = min(theta, math.atan2(pr, rho - cl))
            th_b = min(theta, math.atan2(pb, rho - cl))
        else:
            th_r = theta
            th_b = theta
        L = min(A - th_r, math.pi - theta)
        E = E + turn_max + theta
        if E > math.pi:
            E = math.pi
        M = min(B - th_b, math.pi - theta)
        U = BU + theta
        if U > math.pi:
            U = math.pi
        rho_prev = rho
        rho = rho - cl
        if rho < 0.0:
            rho = 0.0
        if (L < half + 1e-9 and rho < rng + 1e-9 and U > half - 1e-9
                and rho_prev < _final_step_reach(BU, rng, half, red_speed, fast) + 1e-9):
            return j
        if L < 0.0:
            L = 0.0
        if M < 0.0:
            M = 0.0
    return max_j + 1


# --------------------------------------------------------------------------- leaf table
#: Slack of the leaf table's cells and images (docs/planner.md, "Leaf table").
TABLE_SLACK = 1e-9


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
        dd = kernel._wrap(math.atan2(y, x) - c)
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


@_njit
def _rho_edge(i, wr, rho0):
    """Inner edge of separation cell i: i*wr (rho0 = 0), else rho0*(exp(i*wr) - 1) (cells
    of width about (rho0 + rho)*wr, finer near red)."""
    if rho0 > 0.0:
        return rho0 * math.expm1(i * wr)
    return i * wr


@_njit
def _rho_index(rho, wr, rho0):
    """The separation cell of rho (floor; may be out of range)."""
    if rho < 0.0:
        return -1
    if rho0 > 0.0:
        return int(math.floor(math.log1p(rho / rho0) / wr))
    return int(math.floor(rho / wr))


@_njit
def _polar_hits(Q, img, nr, nphi, npsi, wr, wphi, wpsi, rs, rho0):
    """True iff the image ``img`` meets a cell counted in the prefix sums Q: per phi' cell
    of its range, the psi' cells of [img[4], img[5]] and of [sum0 - phi'_hi, sum1 - phi'_lo]
    (rho beyond the table: no cell)."""
    if img[0] > _rho_edge(nr, wr, rho0):
        return False
    i0 = max(0, _rho_index(img[0], wr, rho0))
    i1 = min(nr - 1, _rho_index(img[1], wr, rho0))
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
            cnt = (Q[x1, y1, z1] - Q[x0, y1, z1] - Q[x1, y0, z1] + Q[x0, y0, z1]
                   - Q[x1, y1, z0] + Q[x0, y1, z0] + Q[x1, y0, z0] - Q[x0, y0, z0])
            if cnt > 0:
                return True
    return False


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
        r0 = _rho_edge(ir, wr, rho0) - s
        r1 = _rho_edge(ir + 1, wr, rho0) + s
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
                if r0 >= _final_step_reach(bu, rng, half, red_speed, fast) + s:
                    continue
            for iq in range(npsi):
                if B[ir, ip, iq] < k:
                    continue
                s0 = iq * wpsi - s
                s1 = (iq + 1) * wpsi + s
                hit = False
                for a in range(10):
                    bt, v = kernel._blue_controls(a, turn_step, slow, fast)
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


@dataclass
class LeafTable:
    """Lower bounds on the steps to a blue win over cells of the relative state in polar
    form (the leaf table).

    A cell (ir, ip, iq) holds the states with separation rho in [ir*cell, (ir+1)*cell], red's
    angle-off phi (blue's bearing in red's frame) in [-pi + ip*cell_phi, ...+cell_phi] and
    psi = (blue's heading in red's frame - phi) mod 2*pi in [iq*cell_psi, ...+cell_psi].
    ``values`` = k <= ``K``: some state of the cell may win within k steps (over-approximated);
    ``K + 1``: no state of the cell (or within the slack of it) wins within ``K`` steps.
    Proof: docs/planner.md, "Leaf table".
    """

    values: np.ndarray
    K: int
    cell: float
    cell_phi: float
    cell_psi: float
    seconds: float = 0.0
    rho0: float = 0.0  #: 0: separation cells of width ``cell``; else of about (rho0 + rho)*cell

    def geometry(self) -> np.ndarray:
        return np.array([self.cell, self.cell_phi, self.cell_psi, self.rho0])

    def save(self, path) -> None:
        np.savez_compressed(path, values=self.values, K=self.K, cell=self.cell,
                            cell_phi=self.cell_phi, cell_psi=self.cell_psi, seconds=self.seconds,
                            rho0=self.rho0)

    @classmethod
    def load(cls, path) -> "LeafTable":
        z = np.load(path)
        return cls(z["values"], int(z["K"]), float(z["cell"]), float(z["cell_phi"]),
                   float(z["cell_psi"]), float(z["seconds"]),
                   float(z["rho0"]) if "rho0" in z else 0.0)


def _terminal_cells(nr, na, wr, wa, rho0, rng, half):
    """Cells every state of which (within twice the slack) ends the game: in range and in
    red's sector (red wins) or in blue's (blue can fire: a blue or a red win). A step into
    such a cell is never a continuation (docs/planner.md, "Leaf table", terminal cells)."""
    s = TABLE_SLACK
    edges = np.array([_rho_edge(i + 1, wr, rho0) for i in range(nr)])
    near = edges + 2 * s < rng
    lo = -math.pi + np.arange(na) * wa
    red = (lo - 2 * s > -half) & (lo + wa + 2 * s < half)
    lo = np.arange(na) * wa
    blue = (lo - 2 * s > math.pi - half) & (lo + wa + 2 * s < math.pi + half)
    return near[:, None, None] & (red[None, :, None] | blue[None, None, :])


def leaf_table(config: EngagementConfig | str = "reference", K: int = 4, cell: float = 0.01,
               cell_angle: float = math.radians(1.0), log=None, rho0: float = 0.0,
               terminal: bool = True, base: LeafTable | None = None) -> LeafTable:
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
        for name, got, want in (("cell", base.cell, cell), ("rho0", base.rho0, rho0),
                                ("angle cells", base.values.shape[1:], (na, na))):
            if got != want:
                raise ValueError(f"base: its {name} is {got!r}, this table's {want!r}")
        if base.K >= K or base.values.shape[0] > nr:
            raise ValueError(f"base: K={base.K} with {base.values.shape[0]} separation cells, "
                             f"not fewer steps than K={K} ({nr} cells)")
        v = base.values
        B[:v.shape[0]] = np.where(v <= base.K, v, K + 1)
        first = base.K + 1
    Q = np.zeros((1, 1, 1), np.int32)
    params = _params(cfg)
    live = (~_terminal_cells(nr, na, cell, wa, rho0, cfg.targeting_range,
                             cfg.targeting_half_angle) if terminal
            else np.ones((nr, na, na), np.bool_))
    for k in range(first, K + 1):
        if k > 1:
            Q = np.zeros((nr + 1, na + 1, na + 1), np.int32)
            Q[1:, 1:, 1:] = ((B < k) & live).astype(np.int32).cumsum(0).cumsum(1).cumsum(2)
        added = _table_sweep(B, Q, k, cell, wa, wa, params, closing, rho0)
        if log:
            log(f"leaf table k={k}: {added} cells added ({time.perf_counter() - t0:.1f} s)")
    return LeafTable(B, K, cell, wa, wa, time.perf_counter() - t0, rho0)


@_njit
def _table_value(tab, geom, bx, by, bh):
    """The leaf table's lower bound at relative state (bx, by, bh) (blue in red's frame);
    0 (no information) beyond the table or within 1e-5 of red."""
    rho = math.sqrt(bx * bx + by * by)
    ir = _rho_index(rho, geom[0], geom[3])
    if ir >= tab.shape[0] or rho < 1e-5:
        return 0
    phi = math.atan2(by, bx)
    ip = int(math.floor((phi + math.pi) / geom[1]))
    if ip >= tab.shape[1]:
        ip = 0  # phi = pi is -pi
    if ip < 0:
        ip = 0
    psi = (bh - phi) % kernel.TWO_PI
    iq = int(math.floor(psi / geom[2]))
    if iq >= tab.shape[2]:
        iq = tab.shape[2] - 1
    return tab[ir, ip, iq]

def _table_args(table):
    """(values, geometry, K) of a :class:`LeafTable` for the numba searches; K = 0: none."""
    if table is None:
        return np.full((1, 1, 1), 0, np.uint8), np.array([1.0, 1.0, 1.0, 0.0]), 0
    return table.values, table.geometry(), int(table.K)


#: Bounds the exhaustive search can use, weakest first: the distance bound alone; with the
#: joint bound; with the pursuit-and-fire bound (the default; each includes the previous).
BOUNDS = ("distance", "joint", "fire")


@_njit
def _bound(bx, by, bh, closing, turn_max, rng, half, mode, red_speed, slow, fast,
           red_limit):
    """The bound of index ``mode`` in :data:`BOUNDS` (0 distance, 1 joint, 2 fire)."""
    k = _distance_steps(bx, by, closing, rng)
    if mode >= 1:
        kh = _heading_steps(bx, by, bh, closing, turn_max, rng, half)
        if kh > k:
            k = kh
        kj = _joint_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast,
                          red_limit)
        if kj > k:
            k = kj
    if mode >= 2:
        kf = _fire_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast,
                         red_limit)
        if kf > k:
            k = kf
    return k


@_njit
def _dfs(S, BO, RO, T, OC, BF, RF, nxt, limit, params, closing, turn_max, mode,
         budget, tab, geom, tab_k, tab2, geom2, tab2_k):
    """Every action sequence of at most ``limit`` steps from row 0, admissible pruning only.

    Returns (code, nodes, win depth): code 0 = no win within ``limit`` (proof), 1 = a win
    (its actions are ``nxt[1..depth] - 1``), 2 = the node budget ran out (no conclusion).
    ``tab``/``geom``/``tab_k``: a leaf table (:class:`LeafTable`) pruning nodes with at most
    ``tab_k`` steps left (``tab_k`` = 0: none); ``tab2``/``geom2``/``tab2_k``: a second one
    (each is a lower bound on its own, so a node either proves unable to win is dropped).
    """
    turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps = params
    nodes = 0
    d = 1
    nxt[1] = 0
    while d >= 1:
        a = nxt[d]
        if a == 10:
            d -= 1
            continue
        nxt[d] = a + 1
        for k in range(6):
            S[d, k] = S[d - 1, k]
        for k in range(3):
            BO[d, k] = BO[d - 1, k]
            RO[d, k] = RO[d - 1, k]
        T[d] = d - 1
        OC[d] = _NONE
        _step_greedy(S, BO, RO, T, OC, BF, RF, d, a, turn_step, slow, fast, red_speed,
                     red_limit, rng, half, max_steps)
        nodes += 1
        if OC[d] == _BLUE:
            return 1, nodes, d
        if OC[d] != _NONE or d >= limit:
            continue
        left = limit - d
        if _distance_steps(BO[d, 0], BO[d, 1], closing, rng) > left:
            continue
        if left <= tab_k and _table_value(tab, geom, BO[d, 0], BO[d, 1], BO[d, 2]) > left:
            continue
        if left <= tab2_k and _table_value(tab2, geom2, BO[d, 0], BO[d, 1], BO[d, 2]) > left:
            continue
        if mode == 1 and _joint_steps(BO[d, 0], BO[d, 1], BO[d, 2], closing, turn_max, rng,
                                      half, red_speed, slow, fast, red_limit, left) > left:
            continue
        if mode == 2 and _fire_steps(BO[d, 0], BO[d, 1], BO[d, 2], closing, turn_max, rng,
                                     half, red_speed, slow, fast, red_limit, left) > left:
            continue
        if nodes >= budget:
            return 2, nodes, d
        d += 1
        nxt[d] = 0
    return 0, nodes, 0


@dataclass
class Certificate:
    """What the exhaustive search proved for one start."""

    lower_bound: int  #: no win exists in fewer steps (proven)
    win: Plan | None  #: a win shorter than the target, if the search met one
    complete: bool  #: True iff the lower bound reached the target (target proven optimal)
    nodes: int = 0
    seconds: float = 0.0
    limits: list = field(default_factory=list)  #: (limit, code, nodes, cpu s) per pass
    cpu_seconds: float = 0.0  #: process CPU time of the call


def root_bound(start, config: EngagementConfig | str = "reference", bound: str = "fire") -> int:
    """The admissible bound at the start itself: a proven lower bound on its capture time.

    ``bound``: one of :data:`BOUNDS`."""
    cfg = make_config(config) if isinstance(config, str) else config
    S = _start(start)
    BO, _ = kernel.observe(S)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    slow, fast = cfg.blue_speeds
    return int(_bound(BO[0, 0], BO[0, 1], BO[0, 2], closing, 2 * cfg.blue_turn_step,
                      cfg.targeting_range, cfg.targeting_half_angle, BOUNDS.index(bound),
                      cfg.red_speed, slow, fast, cfg.red_turn_limit))


def certify(start, target: int, config: EngagementConfig | str = "reference",
            budget: int = 10**8, bound: str = "fire", proven: int = 0,
            table: LeafTable | None = None) -> Certificate:
    """Prove that no win exists in fewer than ``target`` steps, by iterative deepening.

    Pass ``limit`` (from the root bound up to ``target - 1``) searches every sequence of at
    most ``limit`` steps; each completed pass without a win proves ``lower_bound = limit + 1``.
    A win met on the way is returned (deepening makes it a shortest one, so it is optimal)
    and ends the search. ``budget`` caps the nodes of the whole call. ``proven``: a lower
    bound already proven (an earlier run's), so the passes below it are skipped. ``bound``:
    which admissible bounds prune (one of :data:`BOUNDS`; "distance" is the plain search).
    ``table``: a :class:`LeafTable` of this configuration (:func:`leaf_table`) that also prunes
    every node with at most ``table.K`` steps left whose cell cannot win within them; or a
    list of two (e.g. a fine table of few steps beside a coarse deep one), each pruning alike.
    """
    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    c0 = time.process_time()
    S0 = _start(start)
    BO0, RO0 = kernel.observe(S0)
    params = _params(cfg)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    turn_max = 2 * cfg.blue_turn_step
    mode = BOUNDS.index(bound)
    lb = max(root_bound(S0, cfg, bound), int(proven))
    n = max(target, lb) + 1
    S = np.zeros((n, 6))
    BO = np.zeros((n, 3))
    RO = np.zeros((n, 3))
    S[0], BO[0], RO[0] = S0[0], BO0[0], RO0[0]
    T = np.zeros(n, np.int64)
    OC = np.zeros(n, np.int8)
    BF = np.zeros(n, np.bool_)
    RF = np.zeros(n, np.bool_)
    nxt = np.zeros(n + 1, np.int64)
    tables = list(table) if isinstance(table, (list, tuple)) else [table]
    if len(tables) > 2:
        raise ValueError("at most two leaf tables")
    tables += [None] * (2 - len(tables))
    tab, geom, tab_k = _table_args(tables[0])
    tab2, geom2, tab2_k = _table_args(tables[1])
    nodes = 0
    limits = []
    win = None
    for limit in range(lb, target):
        cp = time.process_time()
        code, used, depth = _dfs(S, BO, RO, T, OC, BF, RF, nxt, limit, params, closing,
                                 turn_max, mode, max(1, budget - nodes), tab, geom, tab_k,
                                 tab2, geom2, tab2_k)
        nodes += int(used)
        limits.append((limit, int(code), int(used), time.process_time() - cp))
        if code == 0:
            lb = limit + 1
            continue
        if code == 1:
            win = Plan(int(depth), [int(x) - 1 for x in nxt[1:depth + 1]], int(used), 0.0)
            lb = int(depth)
        break
    return Certificate(lb, win, lb >= target or win is not None, nodes,
                       time.perf_counter() - t0, limits, time.process_time() - c0)


# --------------------------------------------------------------------------- replay
def replay(start, actions, config: EngagementConfig | str = "reference") -> tuple[int, int]:
    """Play ``actions`` from ``start`` with the kernel: ``(outcome, steps)``."""
    cfg = make_config(config) if isinstance(config, str) else config
    S = _start(start)
    t = np.zeros(1, np.int64)
    oc = np.zeros(1, np.int8)
    bo, ro = kernel.observe(S)
    for a in actions:
        if oc[0] != _NONE:
            break
        kernel.step_actions_inplace(S, t, oc, np.array([a], np.int64), cfg, None, bo, ro)
    return int(oc[0]), int(t[0])


def canonical_starts() -> np.ndarray:
    from gs_marl import suites

    return suites.to_states(suites.canonical())


CSV_COLUMNS = ("preset", "case", "found_steps", "lower_bound", "certified", "actions")
#: The published table's grid: solve_deepening at 0.0075 m / 1.5 deg (sum 843 on the reference
#: cases, as good as 0.005 m / 1 deg, at half its cost).
TABLE_GRID = (0.0075, math.radians(1.5))
DEFAULT_GRIDS = (TABLE_GRID,)


def plan_case(start, config: EngagementConfig, grids=DEFAULT_GRIDS, budget: int = 10**7,
              log=None) -> dict:
    """Best :func:`solve_deepening` sequence over ``grids``, then :func:`certify` with
    ``budget`` nodes.

    Every sequence is replayed with the kernel before it is kept.
    """
    best = None
    for cell, ch in grids:
        p = solve_deepening(start, config, cell=cell, cell_heading=ch)
        if p.steps is None:
            continue
        if replay(start, p.actions, config) != (_BLUE, p.steps):
            raise AssertionError("a BFS sequence did not replay as a win")
        if best is None or p.steps < best.steps:
            best = p
    if best is None:
        return {"found_steps": None, "lower_bound": root_bound(start, config), "actions": []}
    cert = certify(start, best.steps, config, budget=budget)
    steps, actions = best.steps, best.actions
    if cert.win is not None:
        if replay(start, cert.win.actions, config) != (_BLUE, cert.win.steps):
            raise AssertionError("a certification win did not replay as a win")
        steps, actions = cert.win.steps, cert.win.actions
    return {"found_steps": steps, "lower_bound": min(cert.lower_bound, steps),
            "actions": actions, "cert_nodes": cert.nodes, "cert_seconds": cert.seconds}


def build_table(presets=("reference", "paper"), cases=None, grids=DEFAULT_GRIDS,
                budget: int = 10**7, log=print):
    """The rows of ``leaderboard/optimal_capture.csv`` for the canonical cases."""
    import pandas as pd

    starts = canonical_starts()
    cases = list(range(1, len(starts) + 1)) if cases is None else list(cases)
    rows = []
    for preset in presets:
        cfg = make_config(preset)
        for case in cases:
            t0 = time.perf_counter()
            r = plan_case(starts[case - 1], cfg, grids, budget)
            found, lb = r["found_steps"], r["lower_bound"]
            rows.append({"preset": preset, "case": case, "found_steps": found,
                         "lower_bound": lb, "certified": found is not None and lb == found,
                         "actions": " ".join(str(a) for a in r["actions"])})
            if log:
                log(f"{preset} case {case}: found {found} lower bound {lb} "
                    f"({time.perf_counter() - t0:.1f} s)")
    return pd.DataFrame(rows, columns=list(CSV_COLUMNS))


def merge_tables(old, new):
    """Per (preset, case) keep the shorter sequence and the larger proven lower bound."""
    import pandas as pd

    if old is None or len(old) == 0:
        return new
    out = {(r.preset, int(r.case)): r._asdict() for r in old.itertuples(index=False)}
    for r in new.itertuples(index=False):
        key = (r.preset, int(r.case))
        cur = out.get(key)
        if cur is None:
            out[key] = r._asdict()
            continue
        if r.found_steps < cur["found_steps"]:
            cur["found_steps"], cur["actions"] = r.found_steps, r.actions
        cur["lower_bound"] = min(max(cur["lower_bound"], r.lower_bound), cur["found_steps"])
        cur["certified"] = cur["lower_bound"] == cur["found_steps"]
    rows = sorted(out.values(), key=lambda d: (d["preset"] != "reference", d["preset"], d["case"]))
    return pd.DataFrame(rows, columns=list(CSV_COLUMNS))


def _load_table(table):
    """A :class:`LeafTable` (or a list of them) from a path, or comma-separated paths; each
    path is read once per process (the split certification asks for it once per child)."""
    if isinstance(table, str):
        tables = [_load_table_file(p) for p in table.split(",")]
        return tables[0] if len(tables) == 1 else tables
    return table


@functools.lru_cache(maxsize=4)
def _load_table_file(path: str) -> "LeafTable":
    return LeafTable.load(path)


def parse_cases(text: str) -> list[int]:
    """Case numbers from a ``--cases`` value such as ``"1-10,45"``."""
    cases = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        cases += list(range(int(a), int(b or a) + 1))
    return cases


def _certify_task(task, split_workers: int = 0):
    preset, case, found, proven, budget, bound, table = task
    starts = canonical_starts()
    cfg = make_config(preset)
    if split_workers:
        c = certify_split(starts[case - 1], found, cfg, budget=budget, bound=bound, proven=proven,
                          workers=split_workers, log=lambda m: print(f"{preset} case {case}:{m}", flush=True),
                          table=table)
    else:
        c = certify(starts[case - 1], found, cfg, budget=budget, bound=bound, proven=proven,
                    table=_load_table(table))
    win = None
    if c.win is not None:
        if replay(starts[case - 1], c.win.actions, cfg) != (_BLUE, c.win.steps):
            raise AssertionError("a certification win did not replay as a win")
        win = c.win.actions
    passes = ", ".join(("" if len(x) == 4 else f"first action {x[0]} ")
                       + f"L={x[-4]}: {'no win' if x[-3] == 0 else 'win' if x[-3] == 1 else 'budget out'}"
                       f" {x[-2]} nodes {x[-1]:.1f} s CPU" for x in c.limits)
    return preset, case, c.lower_bound, win, c.nodes, c.cpu_seconds, passes


def _certify_child(task):
    start, action, target, cfg, budget, bound, proven, table = task
    S = _start(start).copy()
    t = np.zeros(1, np.int64)
    oc = np.zeros(1, np.int8)
    kernel.step_actions_inplace(S, t, oc, np.array([action], np.int64), cfg)
    if oc[0] == _BLUE:
        return action, Certificate(1, Plan(0, [], 0, 0.0), True)
    if oc[0] != _NONE:
        return action, None  # red wins or the game is drawn: no win through this child
    return action, certify(S[0], target, cfg, budget=budget, bound=bound, proven=proven,
                           table=_load_table(table))


def certify_split(start, target: int, config: EngagementConfig | str = "reference",
                  budget: int = 10**8, bound: str = "fire", proven: int = 0,
                  workers: int = 2, log=None, table=None) -> Certificate:
    """:func:`certify`, split at the root over blue's 10 first actions (``workers`` processes).

    Every sequence from ``start`` begins with one of the 10 actions, so if no win exists in
    fewer than ``target - 1`` steps from any child, none exists in fewer than ``target`` steps
    from ``start``: the root's lower bound is 1 + the smallest child lower bound (a child that
    ends the game without a blue win contributes nothing). ``proven`` (the root's) gives each
    child ``proven - 1``. ``budget`` is per child. The same passes as :func:`certify`'s last
    ones, spread over processes (``workers`` <= 1: one after another in this process).
    ``table``: a :class:`LeafTable` or the path of one saved by :meth:`LeafTable.save` (each
    process loads it).
    """
    import multiprocessing as mp

    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    S0 = _start(start)
    tasks = [(S0[0], a, target - 1, cfg, budget, bound, max(0, int(proven) - 1), table)
             for a in range(10)]
    child_lb, wins, nodes, cpu, limits = [], [], 0, 0.0, []
    pool = mp.get_context("spawn").Pool(workers) if workers > 1 else None
    results = pool.imap_unordered(_certify_child, tasks) if pool else map(_certify_child, tasks)
    try:
        for a, c in results:
            if c is None:
                if log:
                    log(f"  first action {a}: the game ends without a blue win")
                continue
            child_lb.append(c.lower_bound)
            nodes += c.nodes
            cpu += c.cpu_seconds
            limits += [(a,) + tuple(x) for x in c.limits]
            if c.win is not None:
                wins.append(Plan(c.win.steps + 1, [a] + list(c.win.actions), c.win.nodes, 0.0))
            if log:
                log(f"  first action {a}: lower bound {c.lower_bound} from there, "
                    f"{c.nodes} nodes, {c.cpu_seconds:.1f} s CPU, passes {c.limits}")
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    lb = 1 + min(child_lb) if child_lb else target
    win = min(wins, key=lambda w: w.steps) if wins else None
    if win is not None and win.steps > lb:
        win = None  # a child's win that is not known to be a shortest one from the root
    if win is not None:
        lb = win.steps
    return Certificate(lb, win, lb >= target or win is not None, nodes,
                       time.perf_counter() - t0, limits, cpu)


def certify_table(table, budget: int, workers: int = 2, cases=None, log=print,
                  bound: str = "fire", split_root: bool = False, leaf=None):
    """Run :func:`certify` on the uncertified rows of ``table`` (in ``workers`` processes,
    easiest first: smallest gap, then fewest steps); returns the updated table. With
    ``split_root``, the cases run one after another, each split at the root over ``workers``
    processes (:func:`certify_split`; ``budget`` is then per first action). ``leaf``: the
    path of a saved :class:`LeafTable` of the rows' preset (see :func:`certify`)."""
    import multiprocessing as mp

    t = table.copy()
    todo = []
    for r in t.itertuples(index=False):
        if cases is not None and int(r.case) not in cases:
            continue
        if int(r.lower_bound) < int(r.found_steps):
            todo.append((r.preset, int(r.case), int(r.found_steps), int(r.lower_bound), budget,
                         bound, leaf))
    todo.sort(key=lambda x: (x[2] - x[3], x[2], x[0], x[1]))
    ctx = mp.get_context("spawn")
    if split_root:
        results = (_certify_task(task, workers) for task in todo)
    else:
        pool = ctx.Pool(workers)
        results = pool.imap_unordered(_certify_task, todo)
    try:
        for preset, case, lb, win, nodes, secs, passes in results:
            i = t.index[(t.preset == preset) & (t.case == case)][0]
            if win is not None:
                t.loc[i, "found_steps"] = len(win)
                t.loc[i, "actions"] = " ".join(map(str, win))
            t.loc[i, "lower_bound"] = max(int(t.loc[i, "lower_bound"]), min(lb, int(t.loc[i, "found_steps"])))
            t.loc[i, "certified"] = bool(t.loc[i, "lower_bound"] == t.loc[i, "found_steps"])
            if log:
                log(f"{preset} case {case}: lower bound {t.loc[i, 'lower_bound']} / found "
                    f"{t.loc[i, 'found_steps']}{' (shorter win: ' + ' '.join(map(str, win)) + ')' if win else ''} "
                    f"({nodes} nodes, {secs:.1f} s CPU; bound {bound}; {passes})")
    finally:
        if not split_root:
            pool.close()
            pool.join()
    return t


def main(argv=None) -> int:
    import argparse
    from pathlib import Path

    import pandas as pd

    ap = argparse.ArgumentParser(description="optimal capture times of the canonical cases")
    ap.add_argument("--preset", action="append", choices=["reference", "paper"])
    ap.add_argument("--cases", type=str, default=None, help="e.g. 1-10,45")
    ap.add_argument("--budget", type=int, default=10**7, help="certification nodes per case")
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parents[2] / "leaderboard" / "optimal_capture.csv")
    ap.add_argument("--merge", action="store_true", help="merge into an existing --out")
    ap.add_argument("--certify-only", action="store_true",
                    help="no BFS: certify the uncertified rows of --out (in place)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--split-root", action="store_true",
                    help="with --certify-only: one case at a time, its search split over --workers processes by blue's first action")
    ap.add_argument("--bound", choices=list(BOUNDS), default="fire",
                    help="admissible bounds of the certification search (default fire)")
    ap.add_argument("--leaf-table", type=str, default=None, metavar="NPZ",
                    help="with --certify-only: also prune by this saved leaf table, or two (comma-separated paths) (its preset's rows only: give --preset)")
    ap.add_argument("--build-leaf-table", type=str, default=None, metavar="K,CELL,CELL_DEG,NPZ[,RHO0]",
                    help="build a leaf table for --preset (one) and save it, e.g. 8,0.01,1.5,runs/leaf.npz "
                         "(separation cells of 0.01 m) or 8,0.01,1.5,runs/leaf.npz,0.05 (log cells: 1 %% of 0.05 m + rho)")
    ap.add_argument("--base-leaf-table", type=str, default=None, metavar="NPZ",
                    help="with --build-leaf-table: keep this saved table's levels (same geometry, fewer steps) and sweep only the rest")
    args = ap.parse_args(argv)
    cases = parse_cases(args.cases) if args.cases else None
    if args.build_leaf_table:
        k, cell, deg, path, *rest = args.build_leaf_table.split(",")
        preset = (args.preset or ["reference"])[0]
        t = leaf_table(preset, int(k), float(cell), math.radians(float(deg)), log=print,
                       rho0=float(rest[0]) if rest else 0.0,
                       base=LeafTable.load(args.base_leaf_table) if args.base_leaf_table else None)
        t.save(path)
        print(f"{preset} leaf table {t.values.shape} K={t.K} saved to {path} ({t.seconds:.1f} s)")
        return 0
    if args.leaf_table and (not args.preset or len(args.preset) != 1):
        ap.error("--leaf-table needs one --preset (a table is built for one configuration)")
    if args.certify_only:
        table = pd.read_csv(args.out, keep_default_na=False)
        if args.preset:
            keep = table[table.preset.isin(args.preset)]
        else:
            keep = table

        def save(msg):
            print(msg, flush=True)

        done = certify_table(keep, args.budget, args.workers, set(cases) if cases else None, save,
                             args.bound, args.split_root, args.leaf_table)
        table = merge_tables(table, done)
    else:
        table = build_table(tuple(args.preset or ("reference", "paper")), cases, budget=args.budget)
    if args.merge and args.out.exists():
        table = merge_tables(pd.read_csv(args.out, keep_default_na=False), table)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    for preset, g in table.groupby("preset"):
        print(f"{preset}: mean {g.found_steps.mean():.4f} max {g.found_steps.max()} "
              f"certified {int(g.certified.sum())}/{len(g)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
