"""``gs-marl sweep SWEEP_DIR``: run a grid of cells, resumable, on local processes or Ray."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from gs_marl.cli.options import COUNT, NON_NEGATIVE_INT, existing_file, existing_spec, variant_name

HELP = "run a grid of entries x seeds x variants x tracks, resumable"


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep_dir", help="the sweep's directory (results, failures, training runs)")
    p.add_argument(
        "--grid",
        type=existing_file,
        help="a TOML grid (see examples/sweep.toml); default: SWEEP_DIR/grid.json",
    )
    p.add_argument(
        "--train",
        action="append",
        default=[],
        metavar='"NAME [OPTIONS]"',
        help="an entry training baselines/NAME with the trainer's OPTIONS (repeatable), e.g. "
        '--train "dqn --steps 2048 --set hidden=16"',
    )
    p.add_argument(
        "--submission",
        action="append",
        default=[],
        metavar="SPEC",
        type=existing_spec,
        help="a submission entry",
    )
    p.add_argument(
        "--factory",
        action="append",
        default=[],
        metavar="FILE.py:FN",
        help="an entry FN(seed=SEED) -> policy",
    )
    p.add_argument("--seeds", type=seeds, help="seeds: 0-4, 0,1,2 (default: the grid's, else 0)")
    p.add_argument(
        "--variants", type=variant_list, help="comma-separated variant names or ids ('' the track's own)"
    )
    p.add_argument("--tracks", help="comma-separated tracks: board tracks, or fair-N drawn per seed")
    p.add_argument(
        "--retries", type=NON_NEGATIVE_INT, help="attempts after the first before a cell fails (default 2)"
    )
    p.add_argument("--no-sandbox", action="store_true", help="score submission entries in the worker")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="where cells run")
    p.add_argument("--address", help="a Ray cluster's address (default: $RAY_ADDRESS, else a local Ray)")
    p.add_argument("--workers", type=COUNT, default=None, help="parallel cells (default: the CPU count)")
    p.add_argument("--dry-run", action="store_true", help="list the cells and their state; run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def seeds(text: str) -> str:
    """A ``type=`` for ``--seeds``: 0-4, 0,1,2 (non-negative seeds, at least one)."""
    from gs_marl.sweep.grid import GridError, parse_seeds

    try:
        parse_seeds(text)
    except GridError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def variant_list(text: str) -> str:
    """A ``type=`` for ``--variants``: comma-separated variant names or ids ('' the track's own)."""
    for name in text.split(","):
        if name.strip():
            variant_name(name.strip())
    return text


def grid_from_args(args: argparse.Namespace):
    """The grid: --grid's file (or SWEEP_DIR/grid.json), its entries joined by those given
    here, its seeds, variants, tracks and retries replaced by those given here."""
    from gs_marl.sweep.grid import GridError, grid_from_dict, parse_list, parse_seeds, read_grid

    data: dict = {}
    path = Path(args.grid) if args.grid else Path(args.sweep_dir) / "grid.json"
    given = args.train or args.submission or args.factory
    if args.grid or (not given and path.is_file()):
        data = read_grid(path).to_dict()
    entries = list(data.get("entry", []))
    for text in args.train:
        words = shlex.split(text)
        if not words:
            raise GridError("--train needs a baseline's name")
        entries.append({"name": words[0], "train": words[0], "args": words[1:]})
    entries += [{"submission": s} for s in args.submission]
    entries += [{"factory": f} for f in args.factory]
    if args.no_sandbox:
        for e in entries:
            if "submission" in e:
                e["sandbox"] = False
    data["entry"] = entries
    if args.seeds is not None:
        data["seeds"] = list(parse_seeds(args.seeds))
    if args.variants is not None:
        data["variants"] = list(parse_list(args.variants))
    if args.tracks is not None:
        data["tracks"] = list(parse_list(args.tracks))
    if args.retries is not None:
        data["retries"] = args.retries
    if not entries:
        raise GridError(f"no grid: give --grid FILE, --train/--submission/--factory, or a {path} to resume")
    return grid_from_dict(data)


def run(args: argparse.Namespace) -> int:
    from gs_marl.sweep import store
    from gs_marl.sweep.grid import GridError

    try:
        grid = grid_from_args(args)
        cells = grid.cells(os.getcwd())
    except GridError as exc:
        print(f"gs-marl sweep: {exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        for c in cells:
            state = (
                "done"
                if store.is_done(args.sweep_dir, c.id)
                else ("failed" if store.failure_path(args.sweep_dir, c.id).is_file() else "pending")
            )
            print(
                f"{c.id}  {state:7}  {c.entry.name}  seed={c.seed}  variant={c.variant or '-'}  track={c.track}"
            )
        return 0
    from gs_marl.sweep.backends import run_grid

    summary = run_grid(
        grid,
        args.sweep_dir,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.no_progress,
        cells=cells,
    )
    print(
        f"{summary.cells} cells: {summary.skipped} already done, {summary.done} run now, "
        f"{summary.failed} failed, {summary.retried} retried, in {summary.seconds:.1f} s "
        f"({args.backend}); rows in {Path(args.sweep_dir) / store.CELLS}"
    )
    if summary.interrupted:
        left = summary.cells - summary.skipped - summary.done - summary.failed
        print(f"interrupted: {left} cells left; run the same command again to finish them", file=sys.stderr)
        return 130
    return 0 if summary.ok else 1
