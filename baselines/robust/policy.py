"""The robust blue: the value-iteration blue, shielded by the safety certificate.

Each step the nominal blue (``value_iteration.py``, a copy of ``baselines/value_iteration``,
which beats the greedy shooter on all 80 canonical cases) ranks its 10 actions; the shield
(``gs_marl.certify.shield``) plays the first of them whose every successor, under every red
turn in ``[-R, R]``, stays inside the certificate's claims one level lower, and the
certificate's own action where none does. From a start the certificate holds for
``max_steps`` steps (``safe`` in ``leaderboard/game_values.csv``) no red can ever fire; from
any other start the nominal blue plays to beat the greedy shooter, shielded wherever a claim
holds. Deterministic, batched, a function of the observation only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gs_marl import import_file, kernel
from gs_marl.certify import certificate
from gs_marl.certify.shield import Shield

HERE = Path(__file__).resolve().parent
CERTIFICATE = HERE / "certificate_reference.npz"


class RobustBlue:
    side = "blue"

    def __init__(self, cert_path: str | Path = CERTIFICATE):
        self.vi = import_file(HERE / "value_iteration.py")
        self.nominal = self.vi.ValueIterationPolicy("reference")
        self.shield = Shield(certificate.load(cert_path), self.nominal.config)
        with np.load(HERE / "guide_reference.npz") as f:
            self.guide = (
                np.asarray(f["values"]),
                float(f["cell"]),
                float(f["cell_heading"]),
                float(f["extent"]),
            )

    def reset(self) -> None:
        pass

    def ranking(self, obs: np.ndarray) -> np.ndarray:
        """The actions, best first: by the guide's steps to a win through shielded moves
        (``guide_reference.npz``, :mod:`nominal`), then by the value-iteration blue's own
        one-step lookahead, then by index; an immediate win first, a loss or draw last."""
        nom, n = self.nominal, obs.shape[0]
        states = np.concatenate([np.repeat(obs, 10, axis=0), np.zeros((10 * n, 3))], axis=1)
        t, oc = np.zeros(10 * n, np.int64), np.zeros(10 * n, np.int8)
        kernel.step_actions_inplace(states, t, oc, np.tile(np.arange(10, dtype=np.int64), n), nom.config)
        after = kernel.observe(states)[0]
        keys = []
        for table, cell, heading, extent in (
            self.guide,
            (nom.values, nom.cell, nom.cell_heading, nom.extent),
        ):
            cells = self.vi._cells(after, table.shape[0], table.shape[2], cell, heading, extent)
            q = np.where(cells >= 0, table.reshape(-1)[np.clip(cells, 0, None)], self.vi.UNSOLVED).astype(
                np.int64
            )
            q[oc == kernel.Outcome.BLUE_WIN] = 0
            q[(oc == kernel.Outcome.RED_WIN) | (oc == kernel.Outcome.DRAW)] = self.vi.UNSOLVED + 1
            keys.append(q.reshape(n, 10))
        order = np.lexsort((np.broadcast_to(np.arange(10), (n, 10)), keys[1], keys[0]), axis=1)
        return order

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float64).reshape(-1, 3)
        actions, _, _ = self.shield.actions(obs, self.ranking(obs))
        return actions.astype(np.int64)


def make_policy() -> RobustBlue:
    return RobustBlue()
