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
  cells of the relative state, with sound interval images of one step (in ``leaf_table.py``).
* :func:`build_table`, :func:`certify_table`, :func:`merge_tables` and :func:`main` -- the
  rows of ``leaderboard/optimal_capture.csv``: per case the best :func:`planner.solve_deepening`
  sequence, replayed by the kernel, then certified.

Every state is stepped by the library's :func:`planner.step_greedy` (the kernel's rules).
This module imports the library; the library imports nothing of it. Deterministic.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config
from gs_marl.submissions.loading import import_file
from gs_marl.suites import parse_cases

HERE = Path(__file__).resolve().parent


#: The leaf tables (``leaf_table.py``), which load the search library as ``policy.py`` does.
leaf_tables = import_file(HERE / "leaf_table.py")
planner = leaf_tables.planner
leaf_table, terminal_cells, TABLE_SLACK = (
    leaf_tables.leaf_table,
    leaf_tables.terminal_cells,
    leaf_tables.TABLE_SLACK,
)
_njit = leaf_tables._njit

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
