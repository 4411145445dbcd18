"""Benchmark the optimal planner: BFS time per case, totals, capture times, certificates.

    python benchmarks/planner.py                       # both presets, default grid
    python benchmarks/planner.py --method bfs --cell 0.01 --cell-heading 2
    python benchmarks/planner.py --certify 3000000     # also run certification per case
    python benchmarks/planner.py --preset reference --cases 76,77 --certify 100000000 --verbose

Prints the machine load (``uptime``) beside the timings: the machines are shared.
With --certify, each case is certified from scratch (deepening from the root bound) with that
node budget and the given --bound; its CPU time and nodes are printed per case (--verbose) and
the count of cases certified optimal per preset. The certificate count of the published table
(leaderboard/optimal_capture.csv) is printed too.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "gs_marl_baselines_planner_certify", ROOT / "baselines" / "planner" / "certify.py"
)
certify = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = certify
_spec.loader.exec_module(certify)
planner = certify.planner  # the search library, as the certification tool loads it

from gs_marl.config import make_config  # noqa: E402


def _load() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", action="append", choices=["reference", "paper"])
    ap.add_argument(
        "--method",
        choices=["deepening", "bfs"],
        default="deepening",
        help="solve_deepening (bound-pruned BFS passes, the table's) or plain solve",
    )
    ap.add_argument("--cell", type=float, default=certify.TABLE_GRID[0])
    ap.add_argument("--cell-heading", type=float, default=math.degrees(certify.TABLE_GRID[1]), help="degrees")
    ap.add_argument(
        "--certify", type=int, default=0, metavar="NODES", help="also certify each case with this node budget"
    )
    ap.add_argument(
        "--bound", choices=list(planner.BOUNDS), default="fire", help="certification bounds (default fire)"
    )
    ap.add_argument("--cases", type=str, default=None, help="e.g. 1-10,45 (default all 80)")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    starts = planner.canonical_starts()
    cases = certify.parse_cases(args.cases) if args.cases else list(range(1, 81))
    planner.solve(starts[0], make_config("reference"), max_depth=2)  # compile outside timing
    for bound in planner.BOUNDS:
        certify.certify(starts[10], 3, make_config("reference"), bound=bound)
    print(
        f"{args.method}, grid {args.cell} m / {args.cell_heading} deg; "
        f"cpu count {os.cpu_count()}, one process"
    )
    for preset in args.preset or ("reference", "paper"):
        cfg = make_config(preset)
        print(f"[{preset}] before: {_load()}")
        steps, times, certs, cert_cpu, cert_nodes = [], [], 0, 0.0, 0
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        for case in cases:
            search = planner.solve_deepening if args.method == "deepening" else planner.solve
            p = search(starts[case - 1], cfg, cell=args.cell, cell_heading=math.radians(args.cell_heading))
            assert planner.replay(starts[case - 1], p.actions, cfg) == (1, p.steps)
            steps.append(p.steps)
            times.append(p.seconds)
            line = f"  case {case:2d}: {p.steps:2d} steps, {p.seconds:6.2f} s, {p.nodes} nodes"
            if args.certify:
                c = certify.certify(starts[case - 1], p.steps, cfg, budget=args.certify, bound=args.bound)
                certs += c.complete and c.win is None
                cert_cpu += c.cpu_seconds
                cert_nodes += c.nodes
                line += (
                    f"; lower bound {c.lower_bound}"
                    f"{' CERTIFIED' if c.complete and c.win is None else ''}"
                    f" ({c.cpu_seconds:.1f} s CPU, {c.nodes} nodes)"
                )
            if args.verbose:
                print(line, flush=True)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
        times = np.array(times)
        print(
            f"[{preset}] {len(cases)} cases: BFS {times.sum():.1f} s (per case mean {times.mean():.2f} s, "
            f"max {times.max():.2f} s), wall {wall:.1f} s, cpu {cpu:.1f} s; "
            f"capture mean {np.mean(steps):.4f} max {max(steps)}"
        )
        if args.certify:
            print(
                f"[{preset}] certified optimal with {args.certify} nodes per case, bound "
                f"{args.bound}: {certs}/{len(cases)} ({cert_cpu:.1f} s CPU, {cert_nodes} nodes)"
            )
        print(f"[{preset}] after: {_load()}")
    table = ROOT / "leaderboard" / "optimal_capture.csv"
    if table.exists():
        import pandas as pd

        t = pd.read_csv(table, keep_default_na=False)
        for preset, g in t.groupby("preset", sort=False):
            cert = g["certified"].astype(str).str.lower().eq("true").sum()
            print(
                f"published {preset}: mean {g.found_steps.mean():.4f} max {g.found_steps.max()}, "
                f"certified {cert}/{len(g)}, mean gap found - lower bound "
                f"{(g.found_steps - g.lower_bound).mean():.3f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
