"""Where cells run: local worker processes (the default) or Ray core tasks; and the loop
that hands them out, retries them and stores their results.

Both backends run :func:`gs_marl.sweep.cells.execute` on plain data and hand its result back
to the driver, which alone writes the sweep directory (so a Ray cluster's nodes need no
shared disk for the results, and a result is stored once). The loop keeps at most one cell
per slot in flight, so "running" in the progress bar is what runs.

Failures: a cell that raises is retried up to ``retries`` times, then stored in
``failures/CELL.json`` with every attempt's traceback. A worker process that dies (killed,
out of memory) is a crash: under Ray only its task is affected; a local pool that loses a
worker is broken as a whole, so every cell then in flight counts one crash and is retried on
a fresh pool. Ctrl-C stops the workers, keeps every finished cell and exits; running the
sweep again runs what is left.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Iterable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gs_marl.sweep import store
from gs_marl.sweep.cells import execute
from gs_marl.sweep.grid import Cell, Grid

BACKENDS = ("local", "ray")


@dataclass
class CellReport:
    """What a backend says of one cell: its result dict, or a crash message."""

    cell: Cell
    result: dict[str, Any] | None = None
    crash: str = ""


@dataclass
class SweepSummary:
    cells: int = 0
    skipped: int = 0  #: finished before this run
    done: int = 0  #: finished in this run
    failed: int = 0
    retried: int = 0
    interrupted: bool = False
    seconds: float = 0.0
    cell_seconds: list[float] = field(default_factory=list)
    cell_cpu_seconds: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)  #: failure files written

    @property
    def ok(self) -> bool:
        return not self.failed and not self.interrupted


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: the driver alone decides what stops
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


class LocalBackend:
    """A ``ProcessPoolExecutor`` of spawned worker processes, rebuilt if a worker dies."""

    name = "local"

    def __init__(self, workers: int) -> None:
        self.slots = max(1, int(workers))
        self.before = {p.pid for p in multiprocessing.active_children()}
        #: which pool a future belongs to: a broken pool fails all of its own futures only
        self.generation = 0
        self.pool = self._new_pool()
        self.futures: dict[cf.Future, tuple[Cell, int]] = {}

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=self.slots,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_ignore_sigint,
        )

    def _replace_pool(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.generation += 1
        self.pool = self._new_pool()

    def submit(self, cell: Cell, sweep_dir: str, root: str) -> None:
        try:
            future = self.pool.submit(execute, cell.to_dict(), sweep_dir, root)
        except BrokenProcessPool:  # it broke since the last wait: its futures say so there
            self._replace_pool()
            future = self.pool.submit(execute, cell.to_dict(), sweep_dir, root)
        self.futures[future] = (cell, self.generation)

    def in_flight(self) -> int:
        return len(self.futures)

    def wait(self) -> list[CellReport]:
        done, _ = cf.wait(list(self.futures), timeout=0.5, return_when=cf.FIRST_COMPLETED)
        out, broken = [], set()
        for future in done:
            cell, generation = self.futures.pop(future)
            try:
                out.append(CellReport(cell, result=future.result()))
            except BrokenProcessPool as exc:
                broken.add(generation)
                out.append(CellReport(cell, crash=f"a worker process died ({exc})"))
            except Exception as exc:  # the cell could not be sent or its result not received
                out.append(CellReport(cell, crash=f"{type(exc).__name__}: {exc}"))
        for generation in sorted(broken):
            for future, (cell, g) in list(self.futures.items()):
                if g == generation:
                    del self.futures[future]
                    out.append(
                        CellReport(cell, crash="the local pool broke while this cell ran (a worker died)")
                    )
            if generation == self.generation:
                self._replace_pool()
        return out

    def close(self, abort: bool = False) -> None:
        if abort:
            # the pool's own shutdown waits for running cells; stop its workers instead
            for proc in multiprocessing.active_children():
                if proc.pid not in self.before:
                    proc.kill()
        self.pool.shutdown(wait=not abort, cancel_futures=True)


class RayBackend:
    """Ray core tasks, one CPU each, on a local instance or the cluster at ``address``."""

    name = "ray"

    def __init__(self, workers: int, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise SystemExit('gs-marl sweep --backend ray needs Ray: pip install "gs-marl[ray]"') from None
        self.ray = ray
        address = address or os.environ.get("RAY_ADDRESS") or None
        self.started = not ray.is_initialized()
        if self.started:
            if address:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
            else:
                ray.init(
                    num_cpus=max(1, int(workers)),
                    include_dashboard=False,
                    log_to_driver=False,
                    configure_logging=False,
                )
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = max(1, cpus if address else min(cpus, int(workers)))
        # no Ray-level retries: the sweep's loop counts attempts the same way for both backends
        self.task = ray.remote(num_cpus=1, max_retries=0)(execute)
        self.refs: dict[Any, Cell] = {}

    def submit(self, cell: Cell, sweep_dir: str, root: str) -> None:
        self.refs[self.task.remote(cell.to_dict(), sweep_dir, root)] = cell

    def in_flight(self) -> int:
        return len(self.refs)

    def wait(self) -> list[CellReport]:
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=0.5)
        out = []
        for ref in ready:
            cell = self.refs.pop(ref)
            try:
                out.append(CellReport(cell, result=self.ray.get(ref)))
            except self.ray.exceptions.RayError as exc:  # the worker died, the node was lost
                out.append(CellReport(cell, crash=f"{type(exc).__name__}: {str(exc)[:2000]}"))
        return out

    def close(self, abort: bool = False) -> None:
        if abort:
            for ref in self.refs:
                try:
                    self.ray.cancel(ref, force=True)
                except Exception:  # already finished or gone
                    pass
        if self.started:
            self.ray.shutdown()


def make_backend(name: str, workers: int, address: str | None = None):
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(workers, address)
    raise ValueError(f"unknown backend {name!r} (known: {', '.join(BACKENDS)})")


def run_grid(
    grid: Grid,
    sweep_dir: str | Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    root: str | Path | None = None,
    cells: Iterable[Cell] | None = None,
) -> SweepSummary:
    """Run every cell of ``grid`` without a result in ``sweep_dir``; see the module docstring."""
    start = time.perf_counter()
    root = str(Path(root or os.getcwd()).resolve())
    sweep_dir = Path(sweep_dir).resolve()
    all_cells = list(cells) if cells is not None else grid.cells(root)
    store.write_grid(sweep_dir, grid.to_dict())
    pending = deque(run_order(c for c in all_cells if not store.is_done(sweep_dir, c.id)))
    summary = SweepSummary(cells=len(all_cells), skipped=len(all_cells) - len(pending))
    if not pending:
        summary.seconds = time.perf_counter() - start
        return summary
    workers = workers or os.cpu_count() or 1
    runner = make_backend(backend, min(workers, len(pending)) if backend == "local" else workers, address)
    attempts: dict[str, list[dict[str, Any]]] = {}
    bar = _progress_bar(len(all_cells), summary.skipped, disable=not progress, backend=runner.name)
    aborted = False
    try:
        while pending or runner.in_flight():
            while pending and runner.in_flight() < runner.slots:
                runner.submit(pending.popleft(), str(sweep_dir), root)
            for outcome in runner.wait():
                _settle(outcome, grid, sweep_dir, attempts, pending, summary, bar)
            bar.set_postfix(
                done=summary.done + summary.skipped, failed=summary.failed, running=runner.in_flight()
            )
    except KeyboardInterrupt:
        aborted = summary.interrupted = True
    finally:
        runner.close(abort=aborted)
        bar.close()
    summary.seconds = time.perf_counter() - start
    return summary


def run_order(cells: Iterable[Cell]) -> list[Cell]:
    """Variant-major, then track, entry and seed: cells run side by side then belong to
    different seeds, so that none waits for a training run another cell is making."""
    cells = list(cells)
    rank = {}
    for key in ("variant", "track", "entry"):
        values = [getattr(c, key) if key != "entry" else c.entry.name for c in cells]
        rank[key] = {v: i for i, v in enumerate(dict.fromkeys(values))}
    return sorted(
        cells,
        key=lambda c: (
            rank["variant"][c.variant],
            rank["track"][c.track],
            rank["entry"][c.entry.name],
            c.seed,
        ),
    )


def _settle(outcome: CellReport, grid, sweep_dir, attempts, pending, summary, bar) -> None:
    cell, result = outcome.cell, outcome.result
    if result is not None and result.get("status") == "ok":
        store.write_cell(sweep_dir, cell.id, result["csv"])
        summary.done += 1
        summary.cell_seconds.append(float(result["seconds"]))
        summary.cell_cpu_seconds.append(float(result["cpu_seconds"]))
        bar.update(1)
        return
    record = {
        "attempt": len(attempts.get(cell.id, ())) + 1,
        "kind": "error" if result is not None else "crash",
        "traceback": result.get("traceback", "") if result is not None else outcome.crash,
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    attempts.setdefault(cell.id, []).append(record)
    if len(attempts[cell.id]) <= grid.retries:
        summary.retried += 1
        pending.append(cell)
        return
    path = store.write_failure(sweep_dir, cell.to_dict(), attempts[cell.id])
    summary.failed += 1
    summary.failures.append(str(path))
    bar.update(1)
    last = record["traceback"].strip().splitlines()
    print(
        f"cell {cell.id} ({cell.entry.name}, seed {cell.seed}, variant {cell.variant or '-'}, "
        f"track {cell.track}) failed {len(attempts[cell.id])} time(s): {last[-1] if last else '?'} "
        f"(tracebacks in {path})",
        file=sys.stderr,
    )


def _progress_bar(total: int, initial: int, disable: bool, backend: str):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        initial=initial,
        disable=disable,
        desc=f"sweep ({backend})",
        unit="cell",
        dynamic_ncols=True,
        file=sys.stderr,
        mininterval=0.5,
    )
