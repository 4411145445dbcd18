"""Verdicts and results of contained runs: what a check decided, as plain data.

``VALID`` (every check passed), ``INVALID`` (the policy broke the contract), ``ERROR`` (it
could not be loaded, raised, ran out of memory or died), ``TIMEOUT`` (a limit of
:class:`Limits` was passed). A child's report travels as JSON (:func:`result_to_json`,
:func:`result_from_json`), never as a pickle.
"""

from __future__ import annotations

import dataclasses
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

VALID, INVALID, ERROR, TIMEOUT = "VALID", "INVALID", "ERROR", "TIMEOUT"
#: Seconds a fresh child may take to import gs_marl and report in.
STARTUP_S = 90.0
#: Extra seconds the parent grants a phase beyond its limit (kernel time, pickling, noise).
GRACE_S = 30.0


@dataclass(frozen=True)
class Limits:
    call_s: float = 30.0  #: one ``act`` call on the whole batch (up to 1,000 games)
    episode_s: float = 300.0  #: all ``act`` calls of one play of a suite
    memory_mb: float = 4096  #: memory (MiB) the child may add once started
    load_s: float = 120.0  #: importing and building the policy
    grace_s: float = GRACE_S  #: the parent's allowance beyond a phase's limit before it kills


@dataclass
class Verdict:
    status: str
    message: str = ""
    track: str | None = None
    case: int | None = None
    step: int | None = None
    #: which check decided: load, actions, time, memory, determinism, board, processes,
    #: isolation, process (the child died or stopped answering), or "" for VALID
    check: str = ""
    #: the protection the run had: ``isolated (Landlock ABI N)``, ``detected only``, or
    #: ``none`` (in-process, ``--no-sandbox``)
    protection: str = ""

    @property
    def ok(self) -> bool:
        return self.status == VALID

    def __str__(self) -> str:
        where = []
        if self.track:
            where.append(f"track {self.track}")
        if self.case is not None:
            where.append(f"case {self.case}")
        if self.step is not None:
            where.append(f"step {self.step}")
        text = self.status
        if where:
            text += f" ({', '.join(where)})"
        return f"{text}: {self.message}" if self.message else text


@dataclass
class SandboxResult:
    verdict: Verdict
    rows: pd.DataFrame | None = None  #: all tracks' rows when VALID and rows were asked for
    submission: dict[str, Any] | None = None  #: the submission's metadata, once loaded
    seconds: float = 0.0
    #: track -> seconds spent in the policy's ``act`` in each of the two plays
    act_seconds: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    #: track -> per-case trajectory hashes and encoded blue actions of the child's first play
    hashes: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    actions: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    #: what a task other than scoring returns (:func:`run_contained`), JSON-compatible
    value: Any = None


class PolicyFault(Exception):
    """Raised inside the child by the guard; carries the verdict."""

    def __init__(self, verdict: Verdict) -> None:
        super().__init__(str(verdict))
        self.verdict = verdict


# --------------------------------------------------------------------------- results as JSON
def result_to_json(result: SandboxResult) -> dict:
    rows = None
    if result.rows is not None:
        rows = {c: result.rows[c].tolist() for c in result.rows.columns}
    return {
        "verdict": dataclasses.asdict(result.verdict),
        "rows": rows,
        "submission": result.submission,
        "seconds": result.seconds,
        "act_seconds": {k: list(v) for k, v in result.act_seconds.items()},
        "hashes": result.hashes,
        "actions": result.actions,
        "value": result.value,
    }


def result_from_json(data: dict) -> SandboxResult:
    """A child's report, read as plain data (a compromised child can lie, never run code
    here). Fields of the wrong type make the report a process ERROR."""
    verdict = Verdict(
        **{
            k: data["verdict"].get(k)
            for k in ("status", "message", "track", "case", "step", "check", "protection")
            if k in data["verdict"]
        }
    )
    if verdict.status not in (VALID, INVALID, ERROR, TIMEOUT):
        raise ValueError(f"unknown verdict {verdict.status!r}")
    rows = pd.DataFrame(data["rows"]) if data.get("rows") is not None else None
    return SandboxResult(
        verdict,
        rows=rows,
        submission=data.get("submission"),
        seconds=float(data.get("seconds") or 0.0),
        act_seconds={k: tuple(v) for k, v in (data.get("act_seconds") or {}).items()},
        hashes=dict(data.get("hashes") or {}),
        actions=dict(data.get("actions") or {}),
        value=data.get("value"),
    )


def where_raised(exc: BaseException | None) -> str:
    """`` [file:line]`` of the innermost frame that raised ``exc``, if any."""
    if exc is None:
        return ""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    # Prefer the submission's own code over library frames (torch, numpy, gs_marl.scoring).
    package = Path(__file__).resolve().parents[1]
    library = (sys.prefix, sys.base_prefix, str(package / "scoring"), str(package / "sandbox"))
    own = [f for f in tb if not f.filename.startswith(library)]
    frame = (own or tb)[-1]
    return f" [{frame.filename}:{frame.lineno}]"
