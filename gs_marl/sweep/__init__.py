"""Sweeps: a grid of cells (entries x seeds x variants x tracks) run on local worker
processes or Ray, each cell's board rows stored once, resumable (``gs-marl sweep``).

See docs/sweeps.md. :mod:`~gs_marl.sweep.grid` defines and reads grids,
:mod:`~gs_marl.sweep.cells` runs one cell, :mod:`~gs_marl.sweep.store` is the sweep
directory and :mod:`~gs_marl.sweep.backends` the workers and the loop.
"""

from gs_marl.sweep.backends import run_grid
from gs_marl.sweep.grid import Cell, Entry, Grid, GridError, read_grid
from gs_marl.sweep.store import read_rows

__all__ = ["Cell", "Entry", "Grid", "GridError", "read_grid", "read_rows", "run_grid"]
