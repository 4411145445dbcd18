"""The planner's search library: shortest winning action sequences against the greedy shooter.

Red's policy is known and the rules are deterministic, so blue's game against the greedy
shooter is a deterministic shortest-path problem over blue's 10 actions per step. Every step
of every search is simulated by :func:`step_greedy`, which calls the kernel's own element
rules (``gs_marl.kernel``: ``blue_controls_one``, ``pursuit_turn_one``, ``advance_row``;
docs/rules.md, "One time step"): nothing here steps a state by other code.

Read top to bottom:

* :func:`solve` -- the **upper bound**: breadth-first search over blue's 10 actions per step.
  Every kept state is an exact float64 world state simulated from the real start, so the
  returned sequence replays bit for bit in any env that uses the kernel. States are
  de-duplicated on a grid of the relative state (blue's observation: x, y in red's frame and
  the relative heading), first come first kept; the grid makes the search fast and may make
  it miss the optimum, never return a non-winning sequence. The board policy (``policy.py``)
  plans with it online.
* :func:`solve_deepening` -- the same BFS in passes with a target depth D, every state that
  the admissible bounds prove unable to win within D dropped: the search that found the
  published sequences (``leaderboard/optimal_capture.csv``).
* the admissible bounds (:func:`distance_steps`, :func:`joint_steps`, :func:`fire_steps`,
  :func:`root_bound`): lower bounds on the steps to a blue win from a relative state, proved
  in docs/planner.md; they prune the BFS here and the exhaustive search of ``certify.py``.
* :class:`LeafTable` and :func:`table_value`: a precomputed lower bound per cell of the
  relative state, read by both searches (``certify.py`` builds the tables).
* :func:`replay` and :func:`canonical_starts`.

The certification tool ``certify.py`` (lower bounds, leaf-table construction, the command
that writes ``leaderboard/optimal_capture.csv``) imports this module; this module imports
nothing of it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config
from gs_marl.grid import cell_bit, claim

#: Default de-duplication grid of the BFS: relative position (m) and relative heading (rad).
DEFAULT_CELL = 0.01
DEFAULT_CELL_HEADING = math.radians(2.0)
#: The BFS grid covers relative positions within this many metres of red (per axis).
DEFAULT_RADIUS = 3.0

#: Outcome codes as the numba loops compare them (:class:`gs_marl.kernel.Outcome`).
RUNNING = int(kernel.Outcome.NONE)
BLUE_WIN = int(kernel.Outcome.BLUE_WIN)

#: Not cached on disk: this file is loaded under several module names (a script, the board,
#: the tests), and numba's cache pickles the module name, so a cached entry can poison another.
_njit = numba.njit(cache=False)


# --------------------------------------------------------------------------- the step
def engagement_params(cfg: EngagementConfig) -> tuple:
    """The rule parameters the numba loops take, in their order: ``(turn_step, slow, fast,
    red_speed, red_limit, targeting_range, half_angle, max_steps)``."""
    if cfg.ties != "red" or cfg.red_actions != "turn":
        raise ValueError(
            "the planner's step plays the spec's tie rule and red's continuous "
            f"turn: ties={cfg.ties!r}, red_actions={cfg.red_actions!r} is not supported"
        )
    slow, fast = cfg.blue_speeds
    return (
        cfg.blue_turn_step,
        slow,
        fast,
        cfg.red_speed,
        cfg.red_turn_limit,
        cfg.targeting_range,
        cfg.targeting_half_angle,
        cfg.max_steps,
    )


@_njit
def step_greedy(
    S, BO, RO, T, OC, BF, RF, i, action, turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps
):
    """One step of row i, in place, blue playing ``action`` against the greedy shooter.

    The kernel's fused greedy step (``kernel.step_actions_inplace``) for one row, from the
    kernel's own element rules: ``RO[i]`` must hold red's observation of the row's poses, and
    ``BO[i]``/``RO[i]`` become the observations of the new ones.
    """
    bt, bv = kernel.blue_controls_one(action, turn_step, slow, fast)
    rt = kernel.pursuit_turn_one(RO[i, 0], RO[i, 1], RO[i, 2], red_limit)
    kernel.advance_row(
        S, T, OC, i, bt, bv, rt, red_speed, rng, half, max_steps, BF, RF, BO, RO, False
    )  # ties go to red: the planner plays the spec's tie rule


@dataclass
class Plan:
    """A search's answer for one start."""

    steps: int | None  #: capture time of ``actions`` (None: no win found within max_depth)
    actions: list[int] = field(default_factory=list)  #: blue's action indices, one per step
    nodes: int = 0  #: states simulated
    seconds: float = 0.0


def as_start(start) -> np.ndarray:
    """One world state ``(6,)`` as the (1, 6) float64 array the searches take."""
    s = kernel.as_states(start)
    if s.shape[0] != 1:
        raise ValueError(f"one start at a time, got {s.shape[0]}")
    return s


# --------------------------------------------------------------------------- the BFS
def solve(
    start,
    config: EngagementConfig | str = "reference",
    cell: float = DEFAULT_CELL,
    cell_heading: float = DEFAULT_CELL_HEADING,
    max_depth: int | None = None,
    limit_depth: int = 0,
    closed: bool = True,
    radius: float = DEFAULT_RADIUS,
    max_nodes: int | None = None,
    bound: str = "joint",
    table=None,
) -> Plan:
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
    S = as_start(start)
    bf, rf = kernel.can_fire(S, cfg)
    if bf[0] or rf[0]:
        raise ValueError("the start is a firing state")
    BO, RO = kernel.observe(S)
    params = engagement_params(cfg)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    max_depth = cfg.max_steps if max_depth is None else min(max_depth, cfg.max_steps)
    half_n = int(math.ceil(radius / cell))
    n_h = int(math.ceil(kernel.TWO_PI / cell_heading))
    seen = np.zeros(((2 * half_n) ** 2 * n_h + 63) // 64, np.uint64)
    mode = BOUNDS.index(bound)
    if mode < 1:
        raise ValueError("the BFS prunes by the joint or the fire bound")
    tab, geom, tab_k = table_args(table)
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
        m, win = _bfs_layer(
            S,
            BO,
            RO,
            depth,
            params,
            1.0 / cell,
            1.0 / cell_heading,
            limit_depth,
            closing,
            nS,
            nBO,
            nRO,
            parent,
            act,
            T,
            OC,
            BF,
            RF,
            seen,
            half_n,
            n_h,
            mode,
            tab,
            geom,
            tab_k,
        )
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


@_njit
def _bfs_layer(
    S,
    BO,
    RO,
    depth,
    params,
    inv_cell,
    inv_cell_h,
    limit_depth,
    closing,
    nS,
    nBO,
    nRO,
    parent,
    act,
    T,
    OC,
    BF,
    RF,
    seen,
    half_n,
    n_h,
    mode,
    tab,
    geom,
    tab_k,
):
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
            OC[m] = RUNNING
            step_greedy(
                nS,
                nBO,
                nRO,
                T,
                OC,
                BF,
                RF,
                m,
                a,
                turn_step,
                slow,
                fast,
                red_speed,
                red_limit,
                rng,
                half,
                max_steps,
            )
            if OC[m] == BLUE_WIN:
                parent[m] = i
                act[m] = a
                return m, m
            if OC[m] != RUNNING:
                continue
            if limit_depth > 0:
                left = limit_depth - depth
                if distance_steps(nBO[m, 0], nBO[m, 1], closing, rng) > left:
                    continue
                if left <= tab_k and table_value(tab, geom, nBO[m, 0], nBO[m, 1], nBO[m, 2]) > left:
                    continue
                if (
                    mode == 1
                    and joint_steps(
                        nBO[m, 0],
                        nBO[m, 1],
                        nBO[m, 2],
                        closing,
                        2.0 * turn_step,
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
                    and fire_steps(
                        nBO[m, 0],
                        nBO[m, 1],
                        nBO[m, 2],
                        closing,
                        2.0 * turn_step,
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
            bit = cell_bit(nBO[m, 0], nBO[m, 1], nBO[m, 2], inv_cell, inv_cell_h, half_n, n_h)
            # beyond the grid (-1): farther than any win within max_depth needs
            if bit < 0 or not claim(seen, bit):
                continue
            parent[m] = i
            act[m] = a
            m += 1
    return m, -1


def solve_deepening(
    start,
    config: EngagementConfig | str = "reference",
    cell: float = DEFAULT_CELL,
    cell_heading: float = DEFAULT_CELL_HEADING,
    max_depth: int | None = None,
    radius: float = DEFAULT_RADIUS,
    bound: str = "joint",
    table=None,
    first_depth: int = 0,
) -> Plan:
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
        p = solve(
            start,
            cfg,
            cell=cell,
            cell_heading=cell_heading,
            max_depth=D,
            limit_depth=D,
            radius=radius,
            bound=bound,
            table=table,
        )
        nodes += p.nodes
        if p.steps is not None:
            return Plan(p.steps, p.actions, nodes, time.perf_counter() - t0)
    return Plan(None, [], nodes, time.perf_counter() - t0)


# --------------------------------------------------------------------------- admissible bounds
#: The admissible bounds, weakest first: the distance bound alone; with the joint bound; with
#: the pursuit-and-fire bound (each includes the previous). The BFS prunes by "joint" or
#: "fire"; the certification search (``certify.py``) by any, "fire" by default.
#: Each threshold carries a slack of 1e-9, far above the kernel's rounding, so float error
#: never prunes a win.
BOUNDS = ("distance", "joint", "fire")


def root_bound(start, config: EngagementConfig | str = "reference", bound: str = "fire") -> int:
    """The admissible bound at the start itself: a proven lower bound on its capture time.

    ``bound``: one of :data:`BOUNDS`."""
    cfg = make_config(config) if isinstance(config, str) else config
    S = as_start(start)
    BO, _ = kernel.observe(S)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    slow, fast = cfg.blue_speeds
    return int(
        bound_steps(
            BO[0, 0],
            BO[0, 1],
            BO[0, 2],
            closing,
            2 * cfg.blue_turn_step,
            cfg.targeting_range,
            cfg.targeting_half_angle,
            BOUNDS.index(bound),
            cfg.red_speed,
            slow,
            fast,
            cfg.red_turn_limit,
        )
    )


@_njit
def bound_steps(bx, by, bh, closing, turn_max, rng, half, mode, red_speed, slow, fast, red_limit):
    """The bound of index ``mode`` in :data:`BOUNDS` (0 distance, 1 joint, 2 fire) at the
    relative state (bx, by, bh), blue's pose in red's frame: a lower bound on the steps to a
    blue win from there."""
    k = distance_steps(bx, by, closing, rng)
    if mode >= 1:
        kh = heading_steps(bx, by, bh, closing, turn_max, rng, half)
        if kh > k:
            k = kh
        kj = joint_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast, red_limit)
        if kj > k:
            k = kj
    if mode >= 2:
        kf = fire_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast, red_limit)
        if kf > k:
            k = kf
    return k


@_njit
def distance_steps(bx, by, closing, rng):
    """Fewest steps from relative position (bx, by) to any separation below ``rng`` (the
    distance bound: the separation changes by at most ``closing`` per step)."""
    d = math.sqrt(bx * bx + by * by)
    if d < rng:
        return 1
    return int(math.floor((d - rng - 1e-9) / closing)) + 1


@_njit
def heading_steps(bx, by, bh, closing, turn_max, rng, half):
    """Fewest steps before blue's nose can be within ``half`` of the line of sight to red.

    Blue's angle-off e = wrap(h_blue - bearing(blue -> red)), in red's frame (bx, by, bh),
    changes per step by at most blue's largest turn plus the rotation of the line of sight,
    which is at most asin(closing / rho) while the separation rho exceeds ``closing`` (else
    pi), with rho at least d - closing * j after j steps. Proof: docs/planner.md.
    """
    d = math.sqrt(bx * bx + by * by)
    e = abs(kernel.wrap_angle(bh - math.atan2(-by, -bx)))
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
def joint_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast, red_limit, max_j=1000):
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
    L = abs(kernel.wrap_angle(bh - math.atan2(-by, -bx)))
    M = abs(kernel.wrap_angle(math.atan2(by, bx)))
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
        perp = (red_speed * math.sin(B) if B >= half_pi else red_speed) + (
            fast * math.sin(A) if A >= half_pi else fast
        )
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
def final_step_reach(b_up, rng, half, red_speed, fast):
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
def fire_steps(bx, by, bh, closing, turn_max, rng, half, red_speed, slow, fast, red_limit, max_j=1000):
    """The joint bound sharpened by red's pursuit and red's fire rule.

    On top of the lower bounds of :func:`joint_steps` (rho, L, M) it tracks UPPER bounds on
    both angle-offs: U on red's (red turns toward blue by exactly min(|phi|, R), so its new
    heading is at most BU = max(0, U - R) off the old line of sight, and then
    U' = BU + theta) and E on blue's (E' = E + turn_max + theta). They bound each side's
    crossing speed by v*sin(upper) while the upper angle is below pi/2, which shrinks theta.
    Each side's own crossing turns the line of sight away from its own nose, so blue's
    angle-off falls by at most the rotation that red's crossing can make (th_r) and red's by
    at most blue's (th_b): L' = min(A - th_r, pi - theta), M' = min(B - th_b, pi - theta).
    A win in step j also needs red unable to fire: U_j >= half, and (final-step lemma,
    :func:`final_step_reach`) rho_{j-1} < the largest separation from which one step can
    put blue in front of red's sector with BU_j. Proof: docs/planner.md.
    Returns at most ``max_j + 1``.
    """
    rho = math.sqrt(bx * bx + by * by)
    L = abs(kernel.wrap_angle(bh - math.atan2(-by, -bx)))
    E = L
    M = abs(kernel.wrap_angle(math.atan2(by, bx)))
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
        if (
            L < half + 1e-9
            and rho < rng + 1e-9
            and U > half - 1e-9
            and rho_prev < final_step_reach(BU, rng, half, red_speed, fast) + 1e-9
        ):
            return j
        if L < 0.0:
            L = 0.0
        if M < 0.0:
            M = 0.0
    return max_j + 1


# --------------------------------------------------------------------------- leaf table lookup
@dataclass
class LeafTable:
    """Lower bounds on the steps to a blue win over cells of the relative state in polar
    form (the leaf table).

    Built by ``certify.leaf_table``, read by :func:`table_value`. A cell (ir, ip, iq) holds the
    states with separation rho in [rho_edge(ir), rho_edge(ir + 1)] (:func:`rho_edge`), red's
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
        """``(cell, cell_phi, cell_psi, rho0)``, as :func:`table_value` takes them."""
        return np.array([self.cell, self.cell_phi, self.cell_psi, self.rho0])

    def save(self, path) -> None:
        np.savez_compressed(
            path,
            values=self.values,
            K=self.K,
            cell=self.cell,
            cell_phi=self.cell_phi,
            cell_psi=self.cell_psi,
            seconds=self.seconds,
            rho0=self.rho0,
        )

    @classmethod
    def load(cls, path) -> LeafTable:
        z = np.load(path)
        return cls(
            z["values"],
            int(z["K"]),
            float(z["cell"]),
            float(z["cell_phi"]),
            float(z["cell_psi"]),
            float(z["seconds"]),
            float(z["rho0"]) if "rho0" in z else 0.0,
        )


@_njit
def table_value(tab, geom, bx, by, bh):
    """The leaf table's lower bound at relative state (bx, by, bh) (blue in red's frame);
    0 (no information) beyond the table or within 1e-5 of red."""
    rho = math.sqrt(bx * bx + by * by)
    ir = rho_index(rho, geom[0], geom[3])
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


@_njit
def rho_index(rho, wr, rho0):
    """The separation cell of rho (floor; may be out of range)."""
    if rho < 0.0:
        return -1
    if rho0 > 0.0:
        return int(math.floor(math.log1p(rho / rho0) / wr))
    return int(math.floor(rho / wr))


@_njit
def rho_edge(i, wr, rho0):
    """Inner edge of separation cell i: i*wr (rho0 = 0), else rho0*(exp(i*wr) - 1) (cells
    of width about (rho0 + rho)*wr, finer near red)."""
    if rho0 > 0.0:
        return rho0 * math.expm1(i * wr)
    return i * wr


def table_args(table):
    """(values, geometry, K) of a :class:`LeafTable` for the numba searches; K = 0: none."""
    if table is None:
        return np.full((1, 1, 1), 0, np.uint8), np.array([1.0, 1.0, 1.0, 0.0]), 0
    return table.values, table.geometry(), int(table.K)


# --------------------------------------------------------------------------- replay and starts
def replay(start, actions, config: EngagementConfig | str = "reference") -> tuple[int, int]:
    """Play ``actions`` from ``start`` with the kernel: ``(outcome, steps)``."""
    cfg = make_config(config) if isinstance(config, str) else config
    S = as_start(start)
    t = np.zeros(1, np.int64)
    oc = np.zeros(1, np.int8)
    bo, ro = kernel.observe(S)
    for a in actions:
        if oc[0] != RUNNING:
            break
        kernel.step_actions_inplace(S, t, oc, np.array([a], np.int64), cfg, None, bo, ro)
    return int(oc[0]), int(t[0])


def canonical_starts() -> np.ndarray:
    """The world states (80, 6) of the canonical cases, case 1 first."""
    from gs_marl import suites

    return suites.to_states(suites.canonical())
