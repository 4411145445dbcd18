"""The soak benchmark's short form (``benchmarks/soak.py``, what ``make test`` runs): two workers
for 12 seconds on a temporary board, a hostile submission, a new entry, a withdraw and a board
regeneration among the first operations, a writer killed with SIGKILL; then every check of the
full soak: results parse, rows complete with one content hash per entry, the README is a
fresh board's, the lock free, no temp file, every hostile submission refused or contained.
"""

import importlib.util
import sys
from pathlib import Path

import pytest

from gs_marl.sandbox import isolation_available

ROOT = Path(__file__).resolve().parents[1]


def load_soak():
    spec = importlib.util.spec_from_file_location("soak", ROOT / "benchmarks" / "soak.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["soak"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGKILL and /proc")
def test_a_short_soak_keeps_the_board_whole():
    soak = load_soak()
    first = ("hostile", "submit_new", "resubmit_changed", "withdraw", "board", "evaluate")
    report = soak.run(12, writers=2, seed=1, kill_every=5, quiet_end=0, first=first)
    text = soak.summary(report)
    assert report.ok, text
    assert len(report.ops) >= 2 and any(op[3] is not None for op in report.ops), text
    assert report.kills >= 1, text
    assert report.holds, "no lock hold was logged"
    # every hold of the board's lock is short (on a loaded machine a 12 s run may end before
    # any writer reaches its critical section: then the other locks' holds are the log)
    assert all(h["held_s"] < 2.0 for h in report.holds if h["lock"] == ".results.lock"), text
    if isolation_available():
        assert "hostile submissions non-VALID or contained" in report.checks


def test_the_hostile_list_is_fixed_and_each_entry_is_a_submission():
    soak = load_soak()
    assert len(soak.HOSTILE) >= 12
    header = soak.HEADER.format(board="/b", marks="/m", secret_file="/s", tcp=1, udp=2, unix="/u", marker="M")
    for kind, body in soak.HOSTILE.items():
        compile(header + body.replace("{secret!r}", "'x'"), kind, "exec")  # each is valid Python
    assert set(soak.WRITES) <= set(soak.WEIGHTS)
