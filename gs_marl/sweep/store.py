"""A sweep directory: one result file per finished cell, one failure file per failed cell.

::

    SWEEP/
      grid.json           the grid last run here (``gs-marl sweep SWEEP`` alone runs it again)
      cells/CELL.csv      a finished cell's rows, written atomically (temp file, os.replace)
      failures/CELL.json  a cell that failed every attempt: its definition and each
                          attempt's traceback (removed when the cell later succeeds)
      runs/CELL/          what a train cell's trainer wrote (log, checkpoints, submission)

A cell is finished exactly when its ``cells/CELL.csv`` exists; nothing else marks it, so a
sweep stopped at any moment (Ctrl-C, a killed worker, a lost node) and started again runs
only the cells without one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from gs_marl.io import atomic_write, typed_columns
from gs_marl.scoring.evaluate import FINAL_COLUMNS
from gs_marl.sweep.cells import COLUMNS, TIMING_COLUMNS

GRID = "grid.json"
CELLS = "cells"
FAILURES = "failures"
INT_COLUMNS = ("case", "steps", "seed")
FLOAT_COLUMNS = (*FINAL_COLUMNS, *TIMING_COLUMNS)


def cell_path(sweep_dir: str | Path, cell_id: str) -> Path:
    return Path(sweep_dir) / CELLS / f"{cell_id}.csv"


def failure_path(sweep_dir: str | Path, cell_id: str) -> Path:
    return Path(sweep_dir) / FAILURES / f"{cell_id}.json"


def is_done(sweep_dir: str | Path, cell_id: str) -> bool:
    return cell_path(sweep_dir, cell_id).is_file()


def write_cell(sweep_dir: str | Path, cell_id: str, csv_text: str) -> Path:
    """Store a finished cell's rows (atomically) and forget any earlier failure of it."""
    path = cell_path(sweep_dir, cell_id)
    atomic_write(path, csv_text)
    failure_path(sweep_dir, cell_id).unlink(missing_ok=True)
    return path


def write_failure(sweep_dir: str | Path, cell: dict[str, Any], attempts: list[dict[str, Any]]) -> Path:
    path = failure_path(sweep_dir, cell["id"])
    atomic_write(path, json.dumps({"cell": cell, "attempts": attempts}, indent=1) + "\n")
    return path


def read_failures(sweep_dir: str | Path) -> list[dict[str, Any]]:
    folder = Path(sweep_dir) / FAILURES
    return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))] if folder.is_dir() else []


def write_grid(sweep_dir: str | Path, grid_dict: dict[str, Any]) -> None:
    atomic_write(Path(sweep_dir) / GRID, json.dumps(grid_dict, indent=1) + "\n")


def read_cell(path: str | Path) -> pd.DataFrame:
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    return typed_columns(frame, path, COLUMNS, INT_COLUMNS, FLOAT_COLUMNS, coerce_floats=True)


def read_rows(sweep_dir: str | Path, cell_ids=None) -> pd.DataFrame:
    """Every finished cell's rows (of ``cell_ids`` only, if given), in cell-id order."""
    folder = Path(sweep_dir) / CELLS
    paths = sorted(folder.glob("*.csv")) if folder.is_dir() else []
    if cell_ids is not None:
        wanted = set(cell_ids)
        paths = [p for p in paths if p.stem in wanted]
    if not paths:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in COLUMNS})
    return pd.concat([read_cell(p) for p in paths], ignore_index=True)
