"""Proofs of loss (gs_marl.exploit.unavoidable): the ordered AND-OR search, its saved
strategy trees and the checker that replays them through the kernel."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gs_marl import cli, kernel, make_config, suites
from gs_marl.exploit import unavoidable
from gs_marl.kernel import Outcome

CONFIG = make_config("reference")
STARTS = suites.to_states(suites.canonical())
ROOT = Path(__file__).resolve().parents[1]


def _proofs(tmp_path, cases_depths):
    verdicts = [unavoidable.settle(STARTS[c - 1], CONFIG, d, case=c) for c, d in cases_depths]
    assert all(v.status == "lost" for v in verdicts)
    return unavoidable.save_proofs(verdicts, CONFIG, tmp_path / "proofs.npz"), verdicts


def _rewrite(path, **changes):
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    data.update(changes)
    np.savez_compressed(path, **data)


def test_a_start_where_red_fires_in_one_step_is_lost_at_depth_one():
    # blue 0.3 m ahead of red, facing it: not a firing state (0.3 > 0.25 m), and after any
    # of blue's 10 actions red, turning toward blue, has it in its sector (red wins ties)
    start = np.array([0.3, 0.0, math.pi, 0.0, 0.0, 0.0])
    bf, rf = kernel.can_fire(start, CONFIG)
    assert not bf[0] and not rf[0]
    v = unavoidable.settle(start, CONFIG, 5)
    assert (v.status, v.depth) == ("lost", 1)
    assert v.proof.shape == (10, 2) and sorted(v.proof[:, 0]) == list(range(10))


def test_ordering_changes_the_speed_not_the_verdict():
    for case, depth in [(16, 3), (21, 3), (23, 4), (1, 3), (45, 4), (61, 3)]:
        a = unavoidable.settle(STARTS[case - 1], CONFIG, depth, case=case, ordering=True)
        b = unavoidable.settle(STARTS[case - 1], CONFIG, depth, case=case, ordering=False)
        assert (a.status, a.depth) == (b.status, b.depth), case
        if a.status == "lost":
            assert a.nodes <= b.nodes, case


def test_a_node_limit_leaves_a_case_open_at_the_deepest_depth_completed():
    full = unavoidable.settle(STARTS[22], CONFIG, 4, case=23)
    assert (full.status, full.depth) == ("lost", 4)
    cut = unavoidable.settle(STARTS[22], CONFIG, 4, case=23, node_limit=full.nodes - 1)
    assert cut.status == "open" and cut.depth == 3 and cut.nodes < full.nodes


def test_the_checker_accepts_real_proofs(tmp_path):
    path, verdicts = _proofs(tmp_path, [(21, 2), (16, 3), (23, 4)])
    for v in verdicts:
        r = unavoidable.check_loss(v.case, path, CONFIG)
        assert r["replayed"] and r["depth"] == v.depth and r["entries"] == v.proof_length
    assert cli.main(["certify", "losses", "--check", "all", "--proofs", str(path)]) == 0


def test_a_proof_replayed_with_the_batched_kernel_step_holds_too():
    """The proof of case 21 (lost in 2) replayed by kernel.step, one step at a time."""
    v = unavoidable.settle(STARTS[20], CONFIG, 2, case=21)
    moves = list(unavoidable.red_moves(CONFIG, 9))
    entries = [tuple(int(x) for x in e) for e in v.proof]
    pos = 0

    def node(state, t, depth):
        nonlocal pos
        seen = set()
        for _ in range(10):
            a, j = entries[pos]
            pos += 1
            seen.add(a)
            _, red_obs = kernel.observe(state)
            rt = moves[j] if j < 9 else kernel.pursuit_turn_one(*red_obs[0], CONFIG.red_turn_limit)
            bt, bv = kernel.blue_controls_one(a, CONFIG.blue_turn_step, *CONFIG.blue_speeds)
            r = kernel.step(state, t, bt, bv, rt, CONFIG)
            if r.outcome[0] != Outcome.RED_WIN:
                assert r.outcome[0] == Outcome.NONE and depth > 1
                node(r.state, r.t, depth - 1)
        assert seen == set(range(10))

    node(kernel.as_states(STARTS[20]), np.array([0]), 2)
    assert pos == len(entries)


def test_the_checker_refuses_a_tampered_answer(tmp_path):
    path, verdicts = _proofs(tmp_path, [(23, 4)])
    entries = verdicts[0].proof
    refused = 0
    for pos in (0, len(entries) // 2, len(entries) - 1):
        for j in range(10):
            if j == entries[pos, 1]:
                continue
            bad = entries.copy()
            bad[pos, 1] = j
            _rewrite(path, entries=bad)
            try:
                unavoidable.check_loss(23, path, CONFIG)
            except unavoidable.ProofError as exc:
                assert "case 23" in str(exc)
                refused += 1
                break
    assert refused == 3  # each position has some red answer that loses the branch
    for column, value in ((0, 10), (1, 10)):  # no blue action 10; red's moves are 0..9
        bad = entries.copy()
        bad[0, column] = value
        _rewrite(path, entries=bad)
        with pytest.raises(unavoidable.ProofError, match="case 23.*bad entry"):
            unavoidable.check_loss(23, path, CONFIG)


def test_the_checker_refuses_truncated_proofs(tmp_path):
    path, verdicts = _proofs(tmp_path, [(16, 3)])
    raw = path.read_bytes()
    n = len(verdicts[0].proof)
    _rewrite(path, entries=verdicts[0].proof[:-1], offsets=np.array([0, n - 1]))
    with pytest.raises(unavoidable.ProofError, match="case 16.*truncated"):
        unavoidable.check_loss(16, path, CONFIG)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(unavoidable.ProofError, match="case 16: cannot read"):
        unavoidable.check_loss(16, cut, CONFIG)
    assert cli.main(["certify", "losses", "--check", "16", "--proofs", str(cut)]) == 1


def test_the_checker_refuses_a_proof_for_another_case_or_config(tmp_path):
    path, _ = _proofs(tmp_path, [(21, 2)])
    with pytest.raises(unavoidable.ProofError, match="case 22: no proof"):
        unavoidable.check_loss(22, path, CONFIG)
    with pytest.raises(unavoidable.ProofError, match="case 21: the proofs .* are for configuration"):
        unavoidable.check_loss(21, path, make_config("reference", red_speed=0.12))
    _rewrite(path, cases=np.array([22]))  # case 21's tree relabelled as case 22's
    with pytest.raises(unavoidable.ProofError, match="case 22: the proof's start"):
        unavoidable.check_loss(22, path, CONFIG)
    _rewrite(path, starts=STARTS[21:22])  # and its start too: the replay itself fails
    with pytest.raises(unavoidable.ProofError, match="case 22: the proof of a loss within 2 steps fails"):
        unavoidable.check_loss(22, path, CONFIG)


def test_the_shipped_table_and_proofs_agree():
    table = pd.read_csv(ROOT / unavoidable.TABLE)
    assert list(table.columns) == list(unavoidable.COLUMNS)
    assert table["case"].tolist() == list(range(1, 81))
    lost = table[table["status"] == "lost"]
    assert set(lost["proof"]) <= {"stored", "unstored"}
    assert set(table.loc[table["status"] == "open", "proof"]) == {"none"}
    path = ROOT / unavoidable.PROOFS
    assert unavoidable.proved_cases(path) == sorted(lost["case"])
    with np.load(path) as z:
        assert dict(zip(z["cases"].tolist(), z["depths"].tolist())) == dict(
            zip(lost.loc[lost["proof"] == "stored", "case"], lost.loc[lost["proof"] == "stored", "depth"])
        )
    for row in lost[lost["depth"] <= 6].itertuples():  # the small ones: fast to replay
        assert unavoidable.check_loss(row.case, path, CONFIG)["depth"] == row.depth


def test_the_old_command_still_runs_the_new_one_deprecated():
    """``python -m gs_marl.exploit.unavoidable`` is ``gs-marl certify losses`` for one release."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "gs_marl.exploit.unavoidable", "--check", "21"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "deprecated: run gs-marl certify losses" in done.stderr
    assert "1 of 1 proofs hold" in done.stdout
