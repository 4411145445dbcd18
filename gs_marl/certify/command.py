"""What ``gs-marl certify`` runs (its options and printing are :mod:`gs_marl.cli.certify`'s):
build the safety certificate, check it, write and check the game-value table.

Plain functions of plain values; each returns what it made or found, and raises what it
refuses (:class:`~gs_marl.certify.certificate.CertificateError`,
:class:`~gs_marl.certify.check.CheckFailed`, :class:`~gs_marl.certify.values.TableError`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import pandas as pd

from gs_marl import suites
from gs_marl.certify import certificate as certmod
from gs_marl.certify.abstraction import Grid, build
from gs_marl.certify.check import CheckReport, check
from gs_marl.certify.values import LOSSES, TABLE, check_rows, read, table
from gs_marl.config import make_config

#: The certificate the board's robust baseline plays, and ``gs-marl certify`` reads and writes.
CERTIFICATE = Path("baselines") / "robust" / "certificate_reference.npz"


def build_command(preset: str, grid: Grid) -> str:
    """The command line that builds the certificate of ``preset`` on ``grid`` (recorded in it)."""
    return (
        f"gs-marl certify build --preset {preset} --n-theta {grid.n_theta} --n-phi {grid.n_phi} "
        f"--leaf {grid.leaf} --depth {grid.depth} --red-split {grid.red_split}"
    )


def build_certificate(
    preset: str, grid: Grid, out: str | Path = CERTIFICATE, progress: Callable | None = None
) -> certmod.Certificate:
    """Compute the certificate of ``preset`` on ``grid`` and save it to ``out``;
    ``progress(steps_left, ...)`` is :func:`~gs_marl.certify.abstraction.build`'s."""
    config = make_config(preset)
    thresholds, actions = build(config, grid, progress=progress)
    cert = certmod.make(thresholds, actions, config, asdict(grid), build_command(preset, grid))
    certmod.save(cert, out)
    return cert


def check_certificate(preset: str, certificate: str | Path, cases) -> CheckReport:
    """The independent checker on the canonical ``cases``' starts."""
    config = make_config(preset)
    suite = suites.canonical()
    keep = suite["case"].isin(cases).to_numpy()
    cert = certmod.load(certificate)
    return check(cert, config, suites.to_states(suite)[keep], [int(c) for c in suite["case"][keep]])


def write_table(
    preset: str, certificate: str | Path, losses: str | Path = LOSSES, out: str | Path = TABLE
) -> pd.DataFrame:
    """The game-value table (:func:`~gs_marl.certify.values.table`), written to ``out``."""
    df = table(make_config(preset), certificate, losses)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    return df


def check_table(preset: str, path: str | Path = TABLE, cases=None) -> dict:
    """Re-verify a game-value table's safe rows (those of ``cases``; None: all)."""
    return check_rows(read(path), make_config(preset), cases)
