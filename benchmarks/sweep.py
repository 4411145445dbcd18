"""How well ``gs-marl sweep`` keeps the cores busy, with each backend.

A grid of ``--cells`` short cells (the DQN trainer at smoke size, one seed per cell, each
played on the canonical cases) runs in a fresh sweep directory with each backend. Reported
per backend:

- ``wall``: seconds from the call to the last result stored (pool or Ray start-up included);
- ``cell CPU``: the cells' CPU seconds, summed (each cell's process and the children it
  waited for);
- ``ideal``: ``cell CPU / workers``, the wall time if every core did nothing but cells;
- ``wall / ideal``: the goal is at most 1.1;
- ``wall / (cell wall / workers)``: the same against the cells' own wall seconds, which
  holds on a machine shared with other work (where a cell's wall time exceeds its CPU time);
- ``overhead per cell``: ``(workers x wall - sum of cell wall seconds) / cells``, the slot
  seconds spent outside any cell (start-up, dispatch, storing), per cell;
- ``cell wall / CPU``: above 1 when a cell waited for the CPU (other load on the machine).

``--grid FILE`` instead runs that grid (``examples/sweep.toml``: 3 entries x 5 seeds x 3
variants) with each backend in a fresh directory, reports the same figures and whether the
backends' rows are identical (``pandas.testing.assert_frame_equal`` after dropping the
timing columns).

Usage::

    python benchmarks/sweep.py            # 10 cells of 2,048 training steps
    python benchmarks/sweep.py --quick    # 10 cells of 512 steps
    python benchmarks/sweep.py --backends local --workers 2
    python benchmarks/sweep.py --grid examples/sweep.toml
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]


def dqn_args(steps: int) -> list[str]:
    small = {
        "num_games": 16,
        "hidden": 16,
        "learning_starts": min(256, steps // 4),
        "batch_size": 32,
        "exploration_steps": steps // 2,
        "eval_every": steps,
        "validation_size": 20,
        "hard_probe": 64,
    }
    out = ["--steps", str(steps)]
    for key, value in small.items():
        out += ["--set", f"{key}={value}"]
    return out


def short_grid(cells: int, steps: int):
    from gs_marl.sweep.grid import grid_from_dict

    return grid_from_dict(
        {
            "entry": [{"name": "dqn", "train": "dqn", "args": dqn_args(steps)}],
            "seeds": f"0-{cells - 1}",
            "tracks": ["canonical"],
        }
    )


def measure(backend: str, grid, workers: int, rows: dict | None = None) -> dict:
    """Run ``grid`` with ``backend`` in a fresh directory; its figures (and, into ``rows``,
    its rows less the timing columns)."""
    from gs_marl.sweep import store
    from gs_marl.sweep.backends import run_grid
    from gs_marl.sweep.cells import TIMING_COLUMNS

    cells = len(grid.cells(REPO))
    sweep_dir = Path(tempfile.mkdtemp(prefix=f"gs-marl-sweep-bench-{backend}-"))
    try:
        start = time.perf_counter()
        summary = run_grid(grid, sweep_dir, backend=backend, workers=workers, progress=False, root=REPO)
        wall = time.perf_counter() - start
        if rows is not None:
            rows[backend] = store.read_rows(sweep_dir).drop(columns=list(TIMING_COLUMNS))
    finally:
        shutil.rmtree(sweep_dir, ignore_errors=True)
    if summary.failed or summary.done != cells:
        raise SystemExit(f"{backend}: {summary.failed} cells failed ({summary.failures})")
    cpu = sum(summary.cell_cpu_seconds)
    cell_wall = sum(summary.cell_seconds)
    ideal = cpu / workers
    return {
        "backend": backend,
        "cells": cells,
        "workers": workers,
        "wall s": wall,
        "cell CPU s": cpu,
        "ideal s": ideal,
        "wall / ideal": wall / ideal,
        "wall / (cell wall / workers)": wall / (cell_wall / workers),
        "overhead per cell s": (workers * wall - cell_wall) / cells,
        "cell wall / CPU": cell_wall / cpu,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="512 training steps per cell")
    parser.add_argument("--cells", type=int, default=10, help="cells of the short grid")
    parser.add_argument("--steps", type=int, default=None, help="training steps per cell (default 2048)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--backends", default="local,ray", help="comma-separated: local, ray")
    parser.add_argument("--grid", help="run this grid file instead, and compare the backends' rows")
    args = parser.parse_args(argv)
    steps = args.steps or (512 if args.quick else 2048)
    import pandas as pd

    from gs_marl.sweep.grid import read_grid

    grid = read_grid(args.grid) if args.grid else short_grid(args.cells, steps)
    cells = len(grid.cells(REPO))
    rows, frames = [], {}
    for backend in [b.strip() for b in args.backends.split(",") if b.strip()]:
        if backend == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                print('skipping ray: not installed (pip install "gs-marl[ray]")', file=sys.stderr)
                continue
        rows.append(measure(backend, grid, args.workers, frames))
    table = pd.DataFrame(rows)
    what = args.grid or f"dqn training ({steps} steps) + canonical play"
    print(f"{cells} cells of {what}, {args.workers} workers, {os.cpu_count()} CPUs")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    if len(frames) == 2:
        first, second = frames.values()
        try:
            pd.testing.assert_frame_equal(first, second)
            print(
                f"rows: identical across {' and '.join(frames)} ({len(first)} rows, timing columns dropped)"
            )
        except AssertionError as exc:
            print(f"rows: DIFFER across {' and '.join(frames)}: {exc}")
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
