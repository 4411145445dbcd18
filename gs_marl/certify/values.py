"""The game-value table: for each canonical case, ``lost``, ``safe`` or ``open``.

- ``lost``: red forces a win within ``depth`` steps against every blue, with turns from its
  finite set (``leaderboard/unavoidable_losses.csv``, the AND-OR search of
  :mod:`gs_marl.exploit.unavoidable`; its saved strategy tree re-checked by ``check``).
- ``safe``: the certificate's policy keeps red from firing for the whole game against every
  red, turns anywhere in ``[-R, R]``; the independent checker
  (:mod:`gs_marl.certify.check`) re-verified the start's claim and everything it rests on.
- ``open``: neither is proved.

``safe`` does not say blue wins (the certified policy may draw), nor anything about another
configuration, noise, or a red outside the spec's rules. ``lost`` does not say every red
beats blue: only that a red exists that does, whatever blue plays. A case both lost and safe
would be a contradiction: :func:`table` refuses it.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from gs_marl import suites
from gs_marl.certify import certificate as certmod
from gs_marl.certify.check import check
from gs_marl.config import EngagementConfig

TABLE = Path("leaderboard") / "game_values.csv"
LOSSES = Path("leaderboard") / "unavoidable_losses.csv"
COLUMNS = ("case", "value", "depth", "nodes", "level", "certificate", "made_by", "check")
LOST, SAFE, OPEN = "lost", "safe", "open"

# The lost rows name the loss proofs' command in its old form, deprecated (it runs
# `gs-marl certify losses`): leaderboard/game_values.csv holds these words; they change to
# "gs-marl certify losses" and "gs-marl certify losses --check {case}" when the table is next
# written after the old form is gone.
MADE_LOST = "python -m gs_marl.exploit.unavoidable"
CHECK_LOST = "python -m gs_marl.exploit.unavoidable --check {case}"
MADE_SAFE = "gs-marl certify build && gs-marl certify table"
CHECK_SAFE = "gs-marl certify check --cases {case}"


class TableError(ValueError):
    """A game-value table that disagrees with its proofs."""


def table(config: EngagementConfig, cert_path: str | Path, losses_path: str | Path = LOSSES) -> pd.DataFrame:
    """One row per canonical case (:data:`COLUMNS`); runs the checker on every start."""
    suite = suites.canonical()
    starts = suites.to_states(suite)
    cases = [int(c) for c in suite["case"]]
    cert = certmod.load(cert_path)
    report = check(cert, config, starts, cases)
    losses = pd.read_csv(losses_path).set_index("case") if Path(losses_path).exists() else None
    rows = []
    for c in cases:
        lost = losses is not None and c in losses.index and losses.loc[c, "status"] == LOST
        safe = report.safe.get(c) is True
        if lost and safe:
            raise TableError(f"case {c}: proved lost (depth {losses.loc[c, 'depth']}) and certified safe")
        if lost:
            rows.append(
                (
                    c,
                    LOST,
                    int(losses.loc[c, "depth"]),
                    int(losses.loc[c, "nodes"]),
                    "",
                    "",
                    MADE_LOST,
                    CHECK_LOST.format(case=c),
                )
            )
        elif safe:
            level = cert.thresholds.shape[0] - 1
            rows.append(
                (
                    c,
                    SAFE,
                    "",
                    "",
                    level,
                    f"{Path(cert_path).as_posix()}@{cert.digest}",
                    MADE_SAFE,
                    CHECK_SAFE.format(case=c),
                )
            )
        else:
            rows.append((c, OPEN, "", "", "", "", "", ""))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def read(path: str | Path = TABLE) -> pd.DataFrame:
    df = pd.read_csv(path, dtype={"certificate": str}, keep_default_na=False)
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise TableError(f"{path}: missing columns {missing}")
    bad = sorted(set(df["value"]) - {LOST, SAFE, OPEN})
    if bad:
        raise TableError(f"{path}: unknown values {bad}")
    return df


def check_rows(df: pd.DataFrame, config: EngagementConfig, cases=None) -> dict:
    """Re-verify the ``safe`` rows of a table (all, or ``cases``) with the checker, from the
    certificate each names; :class:`TableError` names the first row that does not hold."""
    suite = suites.canonical()
    starts = suites.to_states(suite)
    by_case = {int(c): s for c, s in zip(suite["case"], starts)}
    rows = df[df["value"] == SAFE]
    if cases is not None:
        rows = rows[rows["case"].isin(list(cases))]
    out = {}
    for ref, group in rows.groupby("certificate"):
        path, _, digest = str(ref).rpartition("@")
        cert = certmod.load(path)
        if cert.digest != digest:
            raise TableError(
                f"case {int(group['case'].iloc[0])}: row names certificate {digest}, {path} is {cert.digest}"
            )
        cs = [int(c) for c in group["case"]]
        report = check(cert, config, [by_case[c] for c in cs], cs)
        for c in cs:
            if report.safe[c] is not True:
                raise TableError(f"case {c}: row says safe, the checker says: {report.safe[c]}")
            out[c] = report
    return out
