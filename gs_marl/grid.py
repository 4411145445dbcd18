"""The pose grid that de-duplicates breadth-first searches over engagements.

A relative pose ``(x, y, heading)`` (blue's observation) falls in one cell of a square grid
``2 * half_n`` cells across (``1 / inv_cell`` m on a side, centred on red) times ``n_h``
heading bins (``1 / inv_cell_h`` rad each); a search keeps the first state it reaches in each
cell. The planner (``baselines/planner``) and the best-response search
(:mod:`gs_marl.exploit.search`) share these two functions, so their grids are the same.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def cell_bit(x, y, heading, inv_cell, inv_cell_h, half_n, n_h):
    """The bit of the cell holding the pose ``(x, y, heading)``, or -1 beyond the grid."""
    width = 2 * half_n
    ix = int(math.floor(x * inv_cell)) + half_n
    iy = int(math.floor(y * inv_cell)) + half_n
    if ix < 0 or iy < 0 or ix >= width or iy >= width:
        return -1
    ih = int(math.floor(heading * inv_cell_h))
    if ih >= n_h:
        ih = n_h - 1
    return (ix * width + iy) * n_h + ih


@numba.njit(cache=True, nogil=True)
def claim(seen, bit) -> bool:
    """Set ``bit`` of the bitset ``seen`` (uint64 words); False if it was set already."""
    word = bit >> 6
    mask = np.uint64(1) << np.uint64(bit & 63)
    if seen[word] & mask:
        return False
    seen[word] |= mask
    return True
