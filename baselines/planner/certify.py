"""The planner's certification tool: proven lower bounds, leaf tables, the published table.

``python baselines/planner/certify.py --help``; the commands that wrote
``leaderboard/optimal_capture.csv`` and ``leaderboard/certificates/`` are in docs/planner.md.

* :func:`certify` -- the **lower bound**: depth-first search over *every* action sequence
  (no de-duplication) by iterative deepening, pruned only by the admissible bounds of the
  search library (``planner.py``; docs/planner.md proves each) and optionally by leaf tables.
  If no win exists in fewer than ``target`` steps the search says so, and ``target`` is
  proven optimal; if it meets a shorter win it returns it (a shortest one).
* :func:`certify_split` -- the same proof split at the root over blue's 10 first actions,
  one process each.
* :func:`leaf_table` -- builds a :class:`planner.LeafTable` by backward reachability over
  cells of the relative state, with sound interval images of one step.
* :func:`build_table`, :func:`certify_table`, :func:`merge_tables` and :func:`main` -- the
  rows of ``leaderboard/optimal_capture.csv``: per case the best :func:`planner.solve_deepening`
  sequence, replayed by the kernel, then certified.

Every state is stepped by the library's :func:`planner.step_greedy` (the kernel's rules).
This module imports the library; the library imports nothing of it. Deterministic.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config
from gs_marl.suites import parse_cases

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

CSV_COLUMNS = ("preset", "case", "found_steps", "lower_bound", "certified", "actions")
#: The published table's grid: planner.solve_deepening at 0.0075 m / 1.5 deg (sum 843 on the
#: reference cases, as good as 0.005 m / 1 deg, at half its cost).
TABLE_GRID = (0.0075, math.radians(1.5))
DEFAULT_GRIDS = (TABLE_GRID,)


# --------------------------------------------------------------------------- exhaustive search
@dataclass
class Certificate:
    """What the exhaustive search proved for one start."""

    lower_bound: int  #: no win exists in fewer steps (proven)
    win: planner.Plan | None  #: a win shorter than the target, if the search met one
    complete: bool  #: True iff the lower bound reached the target (target proven optimal)
    nodes: int = 0
    seconds: float = 0.0
    limits: list = field(default_factory=list)  #: (limit, code, nodes, cpu s) per pass
    cpu_seconds: float = 0.0  #: process CPU time of the call


def certify(
    start,
    target: int,
    config: EngagementConfig | str = "reference",
    budget: int = 10**8,
    bound: str = "fire",
    proven: int = 0,
    table: planner.LeafTable | None = None,
) -> Certificate:
    """Prove that no win exists in fewer than ``target`` steps, by iterative deepening.

    Pass ``limit`` (from the root bound up to ``target - 1``) searches every sequence of at
    most ``limit`` steps; each completed pass without a win proves ``lower_bound = limit + 1``.
    A win met on the way is returned (deepening makes it a shortest one, so it is optimal)
    and ends the search. ``budget`` caps the nodes of the whole call. ``proven``: a lower
    bound already proven (an earlier run's), so the passes below it are skipped. ``bound``:
    which admissible bounds prune (one of :data:`planner.BOUNDS`; "distance" is the plain
    search). ``table``: a :class:`planner.LeafTable` of this configuration (:func:`leaf_table`)
    that also prunes every node with at most ``table.K`` steps left whose cell cannot win
    within them; or a list of two (e.g. a fine table of few steps beside a coarse deep one),
    each pruning alike.
    """
    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    c0 = time.process_time()
    S0 = planner.as_start(start)
    BO0, RO0 = kernel.observe(S0)
    params = planner.engagement_params(cfg)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    turn_max = 2 * cfg.blue_turn_step
    mode = planner.BOUNDS.index(bound)
    lb = max(planner.root_bound(S0, cfg, bound), int(proven))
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
    tab, geom, tab_k = planner.table_args(tables[0])
    tab2, geom2, tab2_k = planner.table_args(tables[1])
    nodes = 0
    limits = []
    win = None
    for limit in range(lb, target):
        cp = time.process_time()
        code, used, depth = _dfs(
            S,
            BO,
            RO,
            T,
            OC,
            BF,
            RF,
            nxt,
            limit,
            params,
            closing,
            turn_max,
            mode,
            max(1, budget - nodes),
            tab,
            geom,
            tab_k,
            tab2,
            geom2,
            tab2_k,
        )
        nodes += int(used)
        limits.append((limit, int(code), int(used), time.process_time() - cp))
        if code == 0:
            lb = limit + 1
            continue
        if code == 1:
            win = planner.Plan(int(depth), [int(x) - 1 for x in nxt[1 : depth + 1]], int(used), 0.0)
            lb = int(depth)
        break
    return Certificate(
        lb,
        win,
        lb >= target or win is not None,
        nodes,
        time.perf_counter() - t0,
        limits,
        time.process_time() - c0,
    )


@_njit
def _dfs(
    S,
    BO,
    RO,
    T,
    OC,
    BF,
    RF,
    nxt,
    limit,
    params,
    closing,
    turn_max,
    mode,
    budget,
    tab,
    geom,
    tab_k,
    tab2,
    geom2,
    tab2_k,
):
    """Every action sequence of at most ``limit`` steps from row 0, admissible pruning only.

    Returns (code, nodes, win depth): code 0 = no win within ``limit`` (proof), 1 = a win
    (its actions are ``nxt[1..depth] - 1``), 2 = the node budget ran out (no conclusion).
    ``tab``/``geom``/``tab_k``: a leaf table (:class:`planner.LeafTable`) pruning nodes with at
    most ``tab_k`` steps left (``tab_k`` = 0: none); ``tab2``/``geom2``/``tab2_k``: a second one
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
        OC[d] = planner.RUNNING
        planner.step_greedy(
            S, BO, RO, T, OC, BF, RF, d, a, turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps
        )
        nodes += 1
        if OC[d] == planner.BLUE_WIN:
            return 1, nodes, d
        if OC[d] != planner.RUNNING or d >= limit:
            continue
        left = limit - d
        if planner.distance_steps(BO[d, 0], BO[d, 1], closing, rng) > left:
            continue
        if left <= tab_k and planner.table_value(tab, geom, BO[d, 0], BO[d, 1], BO[d, 2]) > left:
            continue
        if left <= tab2_k and planner.table_value(tab2, geom2, BO[d, 0], BO[d, 1], BO[d, 2]) > left:
            continue
        if (
            mode == 1
            and planner.joint_steps(
                BO[d, 0],
                BO[d, 1],
                BO[d, 2],
                closing,
                turn_max,
                rng,
                half,
                red_speed,
                slow,
                fast,
                red_limit,
                left,
            )
            > left
        ):
            continue
        if (
            mode == 2
            and planner.fire_steps(
                BO[d, 0],
                BO[d, 1],
                BO[d, 2],
                closing,
                turn_max,
                rng,
                half,
                red_speed,
                slow,
                fast,
                red_limit,
                left,
            )
            > left
        ):
            continue
        if nodes >= budget:
            return 2, nodes, d
        d += 1
        nxt[d] = 0
    return 0, nodes, 0


# --------------------------------------------------------------------------- split at the root
def certify_split(
    start,
    target: int,
    config: EngagementConfig | str = "reference",
    budget: int = 10**8,
    bound: str = "fire",
    proven: int = 0,
    workers: int = 2,
    log=None,
    table=None,
) -> Certificate:
    """:func:`certify`, split at the root over blue's 10 first actions (``workers`` processes).

    Every sequence from ``start`` begins with one of the 10 actions, so if no win exists in
    fewer than ``target - 1`` steps from any child, none exists in fewer than ``target`` steps
    from ``start``: the root's lower bound is 1 + the smallest child lower bound (a child that
    ends the game without a blue win contributes nothing). ``proven`` (the root's) gives each
    child ``proven - 1``. ``budget`` is per child. The same passes as :func:`certify`'s last
    ones, spread over processes (``workers`` <= 1: one after another in this process).
    ``table``: a :class:`planner.LeafTable` or the path of one saved by
    :meth:`planner.LeafTable.save` (each process loads it).
    """
    import multiprocessing as mp

    cfg = make_config(config) if isinstance(config, str) else config
    t0 = time.perf_counter()
    S0 = planner.as_start(start)
    tasks = [(S0[0], a, target - 1, cfg, budget, bound, max(0, int(proven) - 1), table) for a in range(10)]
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
                wins.append(planner.Plan(c.win.steps + 1, [a] + list(c.win.actions), c.win.nodes, 0.0))
            if log:
                log(
                    f"  first action {a}: lower bound {c.lower_bound} from there, "
                    f"{c.nodes} nodes, {c.cpu_seconds:.1f} s CPU, passes {c.limits}"
                )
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
    return Certificate(lb, win, lb >= target or win is not None, nodes, time.perf_counter() - t0, limits, cpu)


def _certify_child(task):
    start, action, target, cfg, budget, bound, proven, table = task
    S = planner.as_start(start).copy()
    t = np.zeros(1, np.int64)
    oc = np.zeros(1, np.int8)
    kernel.step_actions_inplace(S, t, oc, np.array([action], np.int64), cfg)
    if oc[0] == planner.BLUE_WIN:
        return action, Certificate(1, planner.Plan(0, [], 0, 0.0), True)
    if oc[0] != planner.RUNNING:
        return action, None  # red wins or the game is drawn: no win through this child
    return action, certify(
        S[0], target, cfg, budget=budget, bound=bound, proven=proven, table=_load_table(table)
    )


# --------------------------------------------------------------------------- leaf tables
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


# --------------------------------------------------------------------------- the published table
def plan_case(start, config: EngagementConfig, grids=DEFAULT_GRIDS, budget: int = 10**7, log=None) -> dict:
    """Best :func:`planner.solve_deepening` sequence over ``grids``, then :func:`certify` with
    ``budget`` nodes.

    Every sequence is replayed with the kernel before it is kept.
    """
    best = None
    for cell, ch in grids:
        p = planner.solve_deepening(start, config, cell=cell, cell_heading=ch)
        if p.steps is None:
            continue
        if planner.replay(start, p.actions, config) != (planner.BLUE_WIN, p.steps):
            raise AssertionError("a BFS sequence did not replay as a win")
        if best is None or p.steps < best.steps:
            best = p
    if best is None:
        return {"found_steps": None, "lower_bound": planner.root_bound(start, config), "actions": []}
    cert = certify(start, best.steps, config, budget=budget)
    steps, actions = best.steps, best.actions
    if cert.win is not None:
        if planner.replay(start, cert.win.actions, config) != (planner.BLUE_WIN, cert.win.steps):
            raise AssertionError("a certification win did not replay as a win")
        steps, actions = cert.win.steps, cert.win.actions
    return {
        "found_steps": steps,
        "lower_bound": min(cert.lower_bound, steps),
        "actions": actions,
        "cert_nodes": cert.nodes,
        "cert_seconds": cert.seconds,
    }


def build_table(
    presets=("reference", "paper"), cases=None, grids=DEFAULT_GRIDS, budget: int = 10**7, log=print
):
    """The rows of ``leaderboard/optimal_capture.csv`` for the canonical cases."""
    import pandas as pd

    starts = planner.canonical_starts()
    cases = list(range(1, len(starts) + 1)) if cases is None else list(cases)
    rows = []
    for preset in presets:
        cfg = make_config(preset)
        for case in cases:
            t0 = time.perf_counter()
            r = plan_case(starts[case - 1], cfg, grids, budget)
            found, lb = r["found_steps"], r["lower_bound"]
            rows.append(
                {
                    "preset": preset,
                    "case": case,
                    "found_steps": found,
                    "lower_bound": lb,
                    "certified": found is not None and lb == found,
                    "actions": " ".join(str(a) for a in r["actions"]),
                }
            )
            if log:
                log(
                    f"{preset} case {case}: found {found} lower bound {lb} ({time.perf_counter() - t0:.1f} s)"
                )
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


def certify_table(
    table,
    budget: int,
    workers: int = 2,
    cases=None,
    log=print,
    bound: str = "fire",
    split_root: bool = False,
    leaf=None,
):
    """Run :func:`certify` on the uncertified rows of ``table`` (in ``workers`` processes,
    easiest first: smallest gap, then fewest steps); returns the updated table. With
    ``split_root``, the cases run one after another, each split at the root over ``workers``
    processes (:func:`certify_split`; ``budget`` is then per first action). ``leaf``: the
    path of a saved :class:`planner.LeafTable` of the rows' preset (see :func:`certify`)."""
    import multiprocessing as mp

    t = table.copy()
    todo = []
    for r in t.itertuples(index=False):
        if cases is not None and int(r.case) not in cases:
            continue
        if int(r.lower_bound) < int(r.found_steps):
            todo.append((r.preset, int(r.case), int(r.found_steps), int(r.lower_bound), budget, bound, leaf))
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
            found = int(t.loc[i, "found_steps"])
            t.loc[i, "lower_bound"] = max(int(t.loc[i, "lower_bound"]), min(lb, found))
            t.loc[i, "certified"] = bool(t.loc[i, "lower_bound"] == t.loc[i, "found_steps"])
            if log:
                shorter = f" (shorter win: {' '.join(map(str, win))})" if win else ""
                log(
                    f"{preset} case {case}: lower bound {t.loc[i, 'lower_bound']} / found "
                    f"{t.loc[i, 'found_steps']}{shorter} "
                    f"({nodes} nodes, {secs:.1f} s CPU; bound {bound}; {passes})"
                )
    finally:
        if not split_root:
            pool.close()
            pool.join()
    return t


def _certify_task(task, split_workers: int = 0):
    preset, case, found, proven, budget, bound, table = task
    starts = planner.canonical_starts()
    cfg = make_config(preset)
    if split_workers:
        c = certify_split(
            starts[case - 1],
            found,
            cfg,
            budget=budget,
            bound=bound,
            proven=proven,
            workers=split_workers,
            table=table,
            log=lambda m: print(f"{preset} case {case}:{m}", flush=True),
        )
    else:
        c = certify(
            starts[case - 1], found, cfg, budget=budget, bound=bound, proven=proven, table=_load_table(table)
        )
    win = None
    if c.win is not None:
        if planner.replay(starts[case - 1], c.win.actions, cfg) != (planner.BLUE_WIN, c.win.steps):
            raise AssertionError("a certification win did not replay as a win")
        win = c.win.actions
    verdict = {0: "no win", 1: "win", 2: "budget out"}
    passes = ", ".join(
        ("" if len(x) == 4 else f"first action {x[0]} ")
        + f"L={x[-4]}: {verdict[x[-3]]} {x[-2]} nodes {x[-1]:.1f} s CPU"
        for x in c.limits
    )
    return preset, case, c.lower_bound, win, c.nodes, c.cpu_seconds, passes


def _load_table(table):
    """A :class:`planner.LeafTable` (or a list of them) from a path, or comma-separated paths;
    each path is read once per process (the split certification asks for it once per child)."""
    if isinstance(table, str):
        tables = [_load_table_file(p) for p in table.split(",")]
        return tables[0] if len(tables) == 1 else tables
    return table


@functools.lru_cache(maxsize=4)
def _load_table_file(path: str) -> planner.LeafTable:
    return planner.LeafTable.load(path)


# --------------------------------------------------------------------------- command line
def main(argv=None) -> int:
    import argparse

    import pandas as pd

    ap = argparse.ArgumentParser(
        description="optimal capture times of the canonical cases: the BFS (planner.py) and "
        "the certification search; writes leaderboard/optimal_capture.csv"
    )
    ap.add_argument("--preset", action="append", choices=["reference", "paper"])
    ap.add_argument("--cases", type=str, default=None, help="e.g. 1-10,45")
    ap.add_argument("--budget", type=int, default=10**7, help="certification nodes per case")
    ap.add_argument("--out", type=Path, default=HERE.parents[1] / "leaderboard" / "optimal_capture.csv")
    ap.add_argument("--merge", action="store_true", help="merge into an existing --out")
    ap.add_argument(
        "--certify-only", action="store_true", help="no BFS: certify the uncertified rows of --out (in place)"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--split-root",
        action="store_true",
        help="with --certify-only: one case at a time, its search split over "
        "--workers processes by blue's first action",
    )
    ap.add_argument(
        "--bound",
        choices=list(planner.BOUNDS),
        default="fire",
        help="admissible bounds of the certification search (default fire)",
    )
    ap.add_argument(
        "--leaf-table",
        type=str,
        default=None,
        metavar="NPZ",
        help="with --certify-only: also prune by this saved leaf table, or two "
        "(comma-separated paths) (its preset's rows only: give --preset)",
    )
    ap.add_argument(
        "--build-leaf-table",
        type=str,
        default=None,
        metavar="K,CELL,CELL_DEG,NPZ[,RHO0]",
        help="build a leaf table for --preset (one) and save it, e.g. "
        "8,0.01,1.5,runs/leaf.npz (separation cells of 0.01 m) or "
        "8,0.01,1.5,runs/leaf.npz,0.05 (log cells: 1 %% of 0.05 m + rho)",
    )
    ap.add_argument(
        "--base-leaf-table",
        type=str,
        default=None,
        metavar="NPZ",
        help="with --build-leaf-table: keep this saved table's levels (same "
        "geometry, fewer steps) and sweep only the rest",
    )
    ap.add_argument(
        "--no-terminal-cells",
        action="store_true",
        help="with --build-leaf-table: terminal cells count as continuations too "
        "(leaf_table(terminal=False), as reference_leaf11.npz was built)",
    )
    args = ap.parse_args(argv)
    cases = parse_cases(args.cases) if args.cases else None
    if args.build_leaf_table:
        k, cell, deg, path, *rest = args.build_leaf_table.split(",")
        preset = (args.preset or ["reference"])[0]
        base = planner.LeafTable.load(args.base_leaf_table) if args.base_leaf_table else None
        t = leaf_table(
            preset,
            int(k),
            float(cell),
            math.radians(float(deg)),
            log=print,
            rho0=float(rest[0]) if rest else 0.0,
            base=base,
            terminal=not args.no_terminal_cells,
        )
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

        done = certify_table(
            keep,
            args.budget,
            args.workers,
            set(cases) if cases else None,
            save,
            args.bound,
            args.split_root,
            args.leaf_table,
        )
        table = merge_tables(table, done)
    else:
        table = build_table(tuple(args.preset or ("reference", "paper")), cases, budget=args.budget)
    if args.merge and args.out.exists():
        table = merge_tables(pd.read_csv(args.out, keep_default_na=False), table)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    for preset, g in table.groupby("preset"):
        print(
            f"{preset}: mean {g.found_steps.mean():.4f} max {g.found_steps.max()} "
            f"certified {int(g.certified.sum())}/{len(g)}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
