"""The robust blue's guide: steps to beat the greedy shooter using only shielded moves.

The value-iteration blue's method (``value_iteration.py``) on a grid twice as fine (0.015 m
by 2.5 deg cells of blue's observation over [-1.5, 1.5] m), but a cell's centre may take only the actions the shield's
point check allows there (:meth:`gs_marl.certify.shield.Shield.allowed`): value iteration
on that restricted graph gives ``values[cell]``, the steps to a win against the greedy
shooter without leaving the certificate's claims (255: none found). It only ranks moves;
the shield checks every move on the exact state.

    python baselines/robust/nominal.py [CERTIFICATE [OUT]]   # rebuild guide_reference.npz
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from gs_marl import import_file, kernel
from gs_marl.certify import certificate
from gs_marl.certify.shield import Shield
from gs_marl.config import make_config

HERE = Path(__file__).resolve().parent
UNSOLVED = 255
CELL = 0.015
CELL_HEADING_DEG = 2.5


def build(cert_path=HERE / "certificate_reference.npz", cell=CELL, heading_deg=CELL_HEADING_DEG) -> dict:
    vi = import_file(HERE / "value_iteration.py")
    config = make_config("reference")
    shield = Shield(certificate.load(cert_path), config)
    extent = vi.EXTENT
    n = int(round(2 * extent / cell))
    nh = int(round(360.0 / heading_deg))
    ch = 2 * math.pi / nh
    ix, iy, ih = np.meshgrid(np.arange(n), np.arange(n), np.arange(nh), indexing="ij")
    centres = np.stack(
        [-extent + (ix.ravel() + 0.5) * cell, -extent + (iy.ravel() + 0.5) * cell, (ih.ravel() + 0.5) * ch],
        axis=1,
    )
    N = len(centres)
    _, allowed = shield.allowed(centres)
    WIN, OVER = -1, -2
    succ = np.empty((N, 10), np.int64)
    for a in range(10):
        s = np.concatenate([centres, np.zeros((N, 3))], axis=1)
        t, oc = np.zeros(N, np.int64), np.zeros(N, np.int8)
        kernel.step_actions_inplace(s, t, oc, np.full(N, a, np.int64), config)
        c = vi._cells(kernel.observe(s)[0], n, nh, cell, ch, extent)
        c[oc == kernel.Outcome.BLUE_WIN] = WIN
        c[(oc == kernel.Outcome.RED_WIN) | (oc == kernel.Outcome.DRAW)] = OVER
        succ[:, a] = c
    succ[~allowed] = OVER
    V = np.full(N, UNSOLVED, np.int64)
    V[(succ == WIN).any(axis=1)] = 1
    for _ in range(UNSOLVED - 1):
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


if __name__ == "__main__":
    t0 = time.perf_counter()
    cert_path = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "certificate_reference.npz"
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else HERE / "guide_reference.npz"
    table = build(cert_path)
    np.savez_compressed(out, **table)
    solved = int((table["values"] < UNSOLVED).sum())
    print(
        f"{out.name}: {solved:,} of {table['values'].size:,} cells solved in {time.perf_counter() - t0:.1f} s"
    )
