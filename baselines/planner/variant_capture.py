"""The planner on each registered variant's held-out sample: ``leaderboard/variant_capture.csv``.

``python baselines/planner/variant_capture.py [--cases 50] [--variants fast-red,agile-red]``

For every registered variant (``gs_marl.variants``), the first ``--cases`` starts of its
held-out suite (the ``held-out@NAME`` board track: ``suites.fair(200, 2020)`` under the
variant's rules) are searched with the library's BFS (``planner.py``, the published table's
grid, passes of increasing target depth as in :func:`planner.solve_deepening`, at most
``--budget`` simulated states per start); every sequence found is replayed by the kernel, then
the certification search (``certify.certify``, ``--certify`` nodes) tries to prove it
shortest. One row per start: ``variant`` (id), ``name``, ``case``, ``found_steps`` (the
sequence's length, empty where none was found), ``lower_bound`` (proven: no win in fewer
steps), ``kind`` and ``note``, ``actions`` (blue's action indices, space separated):

* ``certified``: ``found_steps`` is the optimum (``lower_bound == found_steps``);
* ``upper bound``: a win in ``found_steps`` exists, a shorter one may;
* ``not found``: no win within the search's budget (the grid search is not exhaustive, so
  this proves nothing);
* ``n/a``: the planner's model is not the variant's game (``note`` says why): it steps red as
  the continuous greedy shooter with the spec's tie rule (``planner.engagement_params``), so
  a discrete red form or ``ties="draw"`` is another game, and under observation noise red's
  turns depend on random draws, so no plan is exact.

The board (``gs-marl board``) reads the file for the held-out table's "steps over planner"
column and its table of the planner's sample wins (the best known win rate on each variant).
Deterministic: node budgets, never the clock.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from gs_marl import import_file, suites
from gs_marl.config import EngagementConfig
from gs_marl.scoring.tracks import held_out_track
from gs_marl.variants import get_variant, list_variants

HERE = Path(__file__).resolve().parent
certify = import_file(HERE / "certify.py")  # it loads the search library, as policy.py does
planner = certify.planner
COLUMNS = ("variant", "name", "case", "found_steps", "lower_bound", "kind", "note", "actions")
DEFAULT_OUT = HERE.parents[1] / "leaderboard" / "variant_capture.csv"
SAMPLE_SIZE = 50
SEARCH_NODES = 20_000_000
CERTIFY_NODES = 2_000_000


def not_modelled(config: EngagementConfig) -> str:
    """Why the planner's model does not apply to ``config`` ("" when it does)."""
    reasons = []
    if config.red_actions != "turn":
        reasons.append(
            f"red_actions={config.red_actions!r}: red is not the continuous greedy shooter the planner steps"
        )
    if config.ties != "red":
        reasons.append(f"ties={config.ties!r}: the planner scores a mutual shot as red's win")
    if config.observation_noise:
        reasons.append("observation noise: red's turns depend on random draws, so no plan is exact")
    return "; ".join(reasons)


def search(start, config: EngagementConfig, budget: int = SEARCH_NODES, grid=certify.TABLE_GRID):
    """The BFS of :func:`planner.solve_deepening` (target depth from the root bound up),
    stopped after ``budget`` simulated states: a :class:`planner.Plan` (steps None if none)."""
    cell, cell_heading = grid
    nodes = 0
    first = planner.root_bound(start, config, "joint")
    for depth in range(first, config.max_steps + 1):
        left = budget - nodes
        if left <= 0:
            break
        p = planner.solve(
            start,
            config,
            cell=cell,
            cell_heading=cell_heading,
            max_depth=depth,
            limit_depth=depth,
            max_nodes=left,
        )
        nodes += p.nodes
        if p.steps is not None:
            return planner.Plan(p.steps, p.actions, nodes, 0.0)
    return planner.Plan(None, [], nodes, 0.0)


def capture_rows(
    variant,
    cases: int = SAMPLE_SIZE,
    budget: int = SEARCH_NODES,
    certify_budget: int = CERTIFY_NODES,
    log=None,
) -> list[dict]:
    """The rows of one variant (a name, an id or a :class:`~gs_marl.variants.Variant`)."""
    v = get_variant(variant) if isinstance(variant, str) else variant
    config = v.config()
    suite = held_out_track(v).load_suite().head(cases)
    starts = suites.to_states(suite)
    reason = not_modelled(config)
    rows = []
    for case, start in zip(suite["case"].tolist(), starts):
        row = {
            "variant": v.id,
            "name": v.name,
            "case": int(case),
            "found_steps": "",
            "lower_bound": "",
            "kind": "n/a",
            "note": reason,
            "actions": "",
        }
        if reason:
            rows.append(row)
            continue
        t0 = time.process_time()
        p = search(start, config, budget)
        lower = planner.root_bound(start, config, "fire")
        if p.steps is None:
            row.update(kind="not found", lower_bound=lower, note=f"no win within {budget} states")
        else:
            if planner.replay(start, p.actions, config) != (planner.BLUE_WIN, p.steps):
                raise AssertionError(f"{v.name} case {case}: a BFS sequence did not replay as a win")
            steps, actions = p.steps, p.actions
            cert = certify.certify(start, steps, config, budget=certify_budget)
            if cert.win is not None:
                if planner.replay(start, cert.win.actions, config) != (planner.BLUE_WIN, cert.win.steps):
                    raise AssertionError(f"{v.name} case {case}: a certification win did not replay as a win")
                steps, actions = cert.win.steps, cert.win.actions
            lower = min(max(lower, cert.lower_bound), steps)
            row.update(
                found_steps=steps,
                lower_bound=lower,
                note="",
                kind="certified" if lower == steps else "upper bound",
                actions=" ".join(map(str, actions)),
            )
        rows.append(row)
        if log:
            log(
                f"{v.name} case {case}: {row['kind']} {row['found_steps']} (lower bound "
                f"{row['lower_bound']}; {time.process_time() - t0:.1f} s CPU)"
            )
    return rows


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per variant: the sample, the planner's wins there and the mean found steps."""
    out = []
    for _, g in table.groupby("variant", sort=False):
        found = pd.to_numeric(g["found_steps"], errors="coerce").dropna()
        na = bool(g["kind"].eq("n/a").all())
        out.append(
            {
                "variant": g["name"].iloc[0],
                "cases": len(g),
                "wins": "n/a" if na else f"{len(found)}/{len(g)}",
                "win rate": "n/a" if na else f"{len(found) / len(g):.1%}",
                "mean found": "n/a" if na else f"{found.mean():.2f}",
                "certified": "n/a" if na else int(g["kind"].eq("certified").sum()),
                "note": g["note"].iloc[0] if na else "",
            }
        )
    return pd.DataFrame(out)


def _variant_task(task) -> tuple[str, list[dict]]:
    name, cases, budget, certify_budget, quiet = task
    log = None if quiet else (lambda m: print(m, flush=True))
    t0 = time.process_time()
    rows = capture_rows(name, cases, budget, certify_budget, log)
    print(f"{name}: {time.process_time() - t0:.1f} s CPU", flush=True)
    return name, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--cases",
        type=int,
        default=SAMPLE_SIZE,
        help=f"the first N starts of each variant's held-out suite (default {SAMPLE_SIZE})",
    )
    ap.add_argument(
        "--variants",
        default=None,
        help="comma-separated variant names or ids (default: every registered one)",
    )
    ap.add_argument(
        "--budget", type=int, default=SEARCH_NODES, help=f"BFS states per start (default {SEARCH_NODES})"
    )
    ap.add_argument(
        "--certify",
        type=int,
        default=CERTIFY_NODES,
        help=f"certification nodes per start (default {CERTIFY_NODES})",
    )
    ap.add_argument(
        "--workers", type=int, default=1, help="processes, one variant at a time each (default 1)"
    )
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    variants = (
        [get_variant(x.strip()).name for x in args.variants.split(",")]
        if args.variants
        else [v.name for v in list_variants()]
    )
    tasks = [(name, args.cases, args.budget, args.certify, args.quiet) for name in variants]
    if args.workers > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(args.workers) as pool:
            done = dict(pool.imap_unordered(_variant_task, tasks))
    else:
        done = dict(map(_variant_task, tasks))
    rows = [row for name in variants for row in done[name]]  # registration order
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False, lineterminator="\n")
    print(summary(table).to_string(index=False))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
