"""Value iteration on a discretised relative state: a tabular baseline from the planner's tools.

The relative state (blue's observation: x, y in red's frame, relative heading) is cut into
cells (``CELL`` m by ``CELL_HEADING_DEG`` deg over ``[-EXTENT, EXTENT]^2``). Each cell's
centre, as the world state ``(x, y, h, 0, 0, 0)``, is stepped by all 10 actions with one
batched kernel call per action (red plays the greedy shooter); the successor's cell, or "blue
wins" / "game over", is the transition. Value iteration on that deterministic graph gives
``V[cell]`` = steps to a win in the cell game (255: none found).

The policy looks one step ahead exactly: it steps the current observation's state by all 10
actions with the kernel, takes 0 for an immediate win, never a step that loses, and the
successor cell's value otherwise (lowest action index on ties). The cell game is not the real
game, so ``V`` is a heuristic, not a bound; the planner (``baselines/planner``) is the exact
reference.

    python baselines/value_iteration/policy.py          # rebuild values_reference.npz
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from gs_marl import kernel
from gs_marl.config import EngagementConfig, make_config

HERE = Path(__file__).resolve().parent
CELL = 0.03
CELL_HEADING_DEG = 5.0
EXTENT = 1.5
UNSOLVED = 255


def build(
    config: EngagementConfig,
    cell: float = CELL,
    cell_heading_deg: float = CELL_HEADING_DEG,
    extent: float = EXTENT,
    max_iterations: int = 254,
) -> dict:
    """Transitions of every cell centre under the 10 actions, then value iteration."""
    n = int(round(2 * extent / cell))
    nh = int(round(360.0 / cell_heading_deg))
    ch = 2 * math.pi / nh
    ix, iy, ih = np.meshgrid(np.arange(n), np.arange(n), np.arange(nh), indexing="ij")
    N = ix.size
    start = np.zeros((N, 6))
    start[:, 0] = -extent + (ix.ravel() + 0.5) * cell
    start[:, 1] = -extent + (iy.ravel() + 0.5) * cell
    start[:, 2] = (ih.ravel() + 0.5) * ch
    WIN, OVER = -1, -2
    succ = np.empty((N, 10), np.int64)
    for a in range(10):
        s = start.copy()
        t = np.zeros(N, np.int64)
        oc = np.zeros(N, np.int8)
        kernel.step_actions_inplace(s, t, oc, np.full(N, a, np.int64), config)
        bo, _ = kernel.observe(s)
        c = _cells(bo, n, nh, cell, ch, extent)
        c[oc == kernel.Outcome.BLUE_WIN] = WIN
        c[(oc == kernel.Outcome.RED_WIN) | (oc == kernel.Outcome.DRAW)] = OVER
        succ[:, a] = c
    V = np.full(N, UNSOLVED, np.int64)
    V[(succ == WIN).any(axis=1)] = 1
    for _ in range(max_iterations):
        vs = np.where(succ >= 0, V[np.clip(succ, 0, None)], UNSOLVED)
        new = np.minimum(V, np.minimum(vs.min(axis=1) + 1, UNSOLVED))
        if np.array_equal(new, V):
            break
        V = new
    return {
        "values": V.astype(np.uint8).reshape(n, n, nh),
        "cell": cell,
        "cell_heading": ch,
        "extent": extent,
    }


def _cells(obs, n, nh, cell, ch, extent) -> np.ndarray:
    jx = np.floor((obs[:, 0] + extent) / cell).astype(np.int64)
    jy = np.floor((obs[:, 1] + extent) / cell).astype(np.int64)
    jh = np.floor(obs[:, 2] / ch).astype(np.int64) % nh
    c = (jx * n + jy) * nh + jh
    c[(jx < 0) | (jy < 0) | (jx >= n) | (jy >= n)] = -3  # outside the grid
    return c


class ValueIterationPolicy:
    side = "blue"

    def __init__(self, config: EngagementConfig | str = "reference", table: dict | None = None):
        self.config = make_config(config) if isinstance(config, str) else config
        if table is None:
            with np.load(HERE / f"values_{self.config.name}.npz") as f:
                table = {k: f[k] for k in f.files}
        self.values = np.asarray(table["values"])
        self.cell = float(table["cell"])
        self.cell_heading = float(table["cell_heading"])
        self.extent = float(table["extent"])

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float64).reshape(-1, 3)
        N = obs.shape[0]
        s = np.zeros((10 * N, 6))
        s[:, :3] = np.repeat(obs, 10, axis=0)
        t = np.zeros(10 * N, np.int64)
        oc = np.zeros(10 * N, np.int8)
        kernel.step_actions_inplace(s, t, oc, np.tile(np.arange(10, dtype=np.int64), N), self.config)
        bo, _ = kernel.observe(s)
        n, _, nh = self.values.shape
        c = _cells(bo, n, nh, self.cell, self.cell_heading, self.extent)
        q = np.where(c >= 0, self.values.reshape(-1)[np.clip(c, 0, None)], UNSOLVED).astype(np.int64)
        q[oc == kernel.Outcome.BLUE_WIN] = 0
        q[(oc == kernel.Outcome.RED_WIN) | (oc == kernel.Outcome.DRAW)] = UNSOLVED + 1
        return q.reshape(N, 10).argmin(axis=1).astype(np.int64)


def make_policy() -> ValueIterationPolicy:
    return ValueIterationPolicy("reference")


if __name__ == "__main__":
    for preset in sys.argv[1:] or ["reference"]:
        t0 = time.perf_counter()
        table = build(make_config(preset))
        np.savez_compressed(HERE / f"values_{preset}.npz", **table)
        print(f"{preset}: {table['values'].size} cells in {time.perf_counter() - t0:.1f} s")
