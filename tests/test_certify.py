"""The safety certificate: the interval step, the builder, the independent checker, the
game-value table and the shield (gs_marl.certify)."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest

from gs_marl import kernel, suites
from gs_marl.certify import abstraction as ab
from gs_marl.certify import certificate as cm
from gs_marl.certify.check import CheckFailed, check
from gs_marl.certify.shield import Shield
from gs_marl.config import make_config

REF = make_config("reference")
# a short game keeps the builds of these tests to seconds
SHORT = make_config("reference", max_steps=12)
SMALL = ab.Grid(n_theta=24, n_phi=24, leaf=0.01, depth=12)


@pytest.fixture(scope="module")
def small_cert():
    thr, acts = ab.build(SHORT, SMALL)
    return cm.make(thr, acts, SHORT, asdict(SMALL), "test")


def _world(rho, theta, phi, rng):
    """A world state with red at (rho, theta, phi) relative to blue, blue anywhere."""
    xb, yb, hb = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 2 * math.pi)
    return np.array(
        [
            xb,
            yb,
            hb,
            xb + rho * math.cos(hb + theta),
            yb + rho * math.sin(hb + theta),
            (hb + phi) % (2 * math.pi),
        ]
    )


def test_interval_step_contains_10000_kernel_steps():
    """Every exact kernel step from a point of a polar box, under a red turn anywhere in
    [-R, R], lands in one of the box's successor slices (in the slice's turned frame)."""
    rng = np.random.default_rng(0)
    n_theta = n_phi = 48
    dth = dph = 2 * math.pi / 48
    pad = 1e-9
    controls = ab.blue_actions(REF)
    buf = np.empty((256, 8))
    misses = 0
    for _ in range(10_000):
        i, j, a = rng.integers(n_theta), rng.integers(n_phi), rng.integers(10)
        ra = rng.uniform(0.05, 2.0)
        rb = ra + rng.choice([0.0, 0.002, 0.05, 0.5])
        rho, th, ph = rng.uniform(ra, rb), (i + rng.uniform()) * dth, (j + rng.uniform()) * dph
        u = rng.choice(
            [-REF.red_turn_limit, REF.red_turn_limit, rng.uniform(-REF.red_turn_limit, REF.red_turn_limit)]
        )
        ub, vb = controls[a]
        after = kernel.step(_world(rho, th, ph, rng)[None], 0, ub, vb, u, REF).state
        x, y, p = ab.relative_state(after)[0]
        m = ab.successor_boxes(
            ra - pad,
            rb + pad,
            i * dth - pad,
            (i + 1) * dth + pad,
            j * dph - pad,
            (j + 1) * dph + pad,
            ub,
            vb,
            REF.red_speed,
            REF.red_turn_limit,
            dph,
            1,
            pad,
            buf,
        )
        inside = False
        for r in range(m):
            beta = buf[r, 7]
            xr = math.cos(beta) * x + math.sin(beta) * y
            yr = -math.sin(beta) * x + math.cos(beta) * y
            if (
                buf[r, 0] <= xr <= buf[r, 1]
                and buf[r, 2] <= yr <= buf[r, 3]
                and (p - buf[r, 4]) % (2 * math.pi) <= buf[r, 5] - buf[r, 4]
            ):
                inside = True
                break
        misses += not inside
    assert misses == 0


def test_red_may_fire_agrees_with_the_kernel_on_points():
    """On a degenerate box (a point) the interval firing test is the kernel's, up to pad."""
    rng = np.random.default_rng(1)
    for _ in range(2000):
        x, y, h = rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-math.pi, math.pi)
        fires = kernel.can_fire_one(x, y, h, 0.0, 0.0, REF.targeting_range, REF.targeting_half_angle)
        if fires:
            assert ab.red_may_fire(x, x, y, y, h, h, REF.targeting_range, REF.targeting_half_angle, 1e-9)


def test_the_checker_verifies_the_builder_and_refuses_an_unsafe_action(small_cert):
    suite = suites.canonical()
    starts, cases = suites.to_states(suite), [int(c) for c in suite["case"]]
    report = check(small_cert, SHORT, starts, cases)
    safe = [c for c, v in report.safe.items() if v is True]
    assert safe and report.claims_verified > 0
    # change the max_steps claim of the first safe start's cell to an action that lets red
    # fire (re-hashed: only the proof can refuse it)
    claims, _ = _claims_of(small_cert, starts[safe[0] - 1])
    k, i, j = claims
    for bad in range(10):
        if bad == small_cert.actions[k, i, j]:
            continue
        acts = small_cert.actions.copy()
        acts[k, i, j] = bad
        tampered = cm.make(small_cert.thresholds, acts, SHORT, small_cert.grid, "tampered")
        try:
            check(tampered, SHORT, starts[safe[0] - 1][None], [safe[0]])
        except CheckFailed as e:
            assert f"case {safe[0]}" in str(e) and f"theta {i}, phi {j}" in str(e)
            return
    pytest.fail("no other action of the cell failed the check")


def _claims_of(cert, start):
    from gs_marl.certify.check import start_claims

    claims, meets = start_claims(cert, start[None])
    return tuple(int(v) for v in claims[0]), bool(meets[0])


def test_the_checker_refuses_a_lowered_threshold(small_cert):
    suite = suites.canonical()
    starts, cases = suites.to_states(suite), [int(c) for c in suite["case"]]
    report = check(small_cert, SHORT, starts, cases)
    unsafe = [c for c, v in report.safe.items() if v is not True]
    assert unsafe
    c = unsafe[0]
    (k, i, j), _ = _claims_of(small_cert, starts[c - 1])
    thr = small_cert.thresholds.copy()
    thr[k, i, j] = np.float32(SMALL.rho_min)  # claim the start's whole cell
    tampered = cm.make(thr, small_cert.actions, SHORT, small_cert.grid, "tampered")
    with pytest.raises(CheckFailed, match=f"case {c}: claim of {k} steps for cell \\(theta {i}, phi {j}\\)"):
        check(tampered, SHORT, starts[c - 1][None], [c])


def test_a_far_start_with_blue_flying_away_is_safe(small_cert):
    # red 0.6 m dead astern of blue, both heading +x: blue at full speed is never caught
    start = np.array([[0.6, 0.0, 0.0, 0.0, 0.0, 0.0]])
    report = check(small_cert, SHORT, start, [0])
    assert report.safe[0] is True


def test_a_head_on_start_at_close_range_is_not_safe(small_cert):
    # blue 0.3 m ahead of red, the two noses on each other: red fires next step
    start = np.array([[0.3, 0.0, math.pi, 0.0, 0.0, 0.0]])
    report = check(small_cert, SHORT, start, [0])
    assert report.safe[0] is not True


def test_corrupted_truncated_and_foreign_certificates_are_refused(small_cert, tmp_path):
    path = cm.save(small_cert, tmp_path / "c.npz")
    assert cm.load(path).digest == small_cert.digest
    raw = path.read_bytes()
    (tmp_path / "t.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(cm.CertificateError, match="not a readable certificate"):
        cm.load(tmp_path / "t.npz")
    # an edited array without a new hash
    thr = small_cert.thresholds.copy()
    thr[3, 0, 0] = 0.06
    cm.save(cm.Certificate(thr, small_cert.actions, small_cert.meta), tmp_path / "e.npz")
    with pytest.raises(cm.CertificateError, match="thresholds do not match their SHA-256"):
        cm.load(tmp_path / "e.npz")
    with pytest.raises(cm.CertificateError, match="config_hash"):
        check(small_cert, REF, suites.to_states(suites.canonical())[:1], [1])


def test_the_shield_keeps_red_from_firing_on_certified_starts(small_cert):
    """Property: from every start the small certificate holds, the shielded random blue is
    never fired on, whatever red does (random turns, the extremes, the greedy shooter)."""
    rng = np.random.default_rng(7)
    shield = Shield(small_cert, SHORT)
    starts = np.array(
        [_world(rng.uniform(0.3, 2.0), rng.uniform(0, 6.3), rng.uniform(0, 6.3), rng) for _ in range(400)]
    )
    starts = starts[shield.levels(kernel.observe(starts)[0]) >= SHORT.max_steps]
    assert len(starts) > 20
    R = SHORT.red_turn_limit
    for red in ("random", "extreme", "greedy"):
        s = starts.copy()
        t = np.zeros(len(s), np.int64)
        oc = np.zeros(len(s), np.int8)
        for _ in range(SHORT.max_steps):
            blue_obs, red_obs = kernel.observe(s)
            nominal = rng.integers(0, 10, size=(len(s), 10))
            a, _, _ = shield.actions(blue_obs, nominal)
            bt, bv = kernel.blue_controls(a, SHORT)
            if red == "random":
                rt = rng.uniform(-R, R, len(s))
            elif red == "extreme":
                rt = rng.choice([-R, R], len(s))
            else:
                rt = kernel.pursuit_turn(red_obs, R)
            res = kernel.step(s, t, bt, bv, rt, SHORT, outcome=oc)
            s, t, oc = res.state, res.t, res.outcome
        assert not np.any(oc == kernel.Outcome.RED_WIN), red


def test_the_robust_blue_ships_exact_copies_of_the_value_iteration_blue():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "baselines"
    for copy, source in (
        ("value_iteration.py", "policy.py"),
        ("values_reference.npz", "values_reference.npz"),
    ):
        assert (root / "robust" / copy).read_bytes() == (root / "value_iteration" / source).read_bytes(), copy


def test_the_game_value_table_holds_only_what_its_proofs_say():
    """Every safe row of leaderboard/game_values.csv passes the independent checker on the
    certificate it names; every lost row is a lost row of unavoidable_losses.csv; no case is
    both; the table names the shipped certificate's digest."""
    from pathlib import Path

    import pandas as pd

    from gs_marl.certify import values

    root = Path(__file__).resolve().parents[1]
    df = values.read(root / values.TABLE)
    assert sorted(df["case"]) == list(range(1, 81))
    losses = pd.read_csv(root / values.LOSSES)
    assert set(df.loc[df["value"] == "lost", "case"]) == set(losses.loc[losses["status"] == "lost", "case"])
    safe = df[df["value"] == "safe"]
    assert len(safe) > 0
    import os

    cwd = os.getcwd()
    os.chdir(root)
    try:
        checked = values.check_rows(df, REF)
    finally:
        os.chdir(cwd)
    assert set(checked) == set(safe["case"])


def test_a_table_row_that_disagrees_with_its_certificate_is_refused(small_cert, tmp_path):
    import pandas as pd

    from gs_marl.certify import values

    path = cm.save(small_cert, tmp_path / "c.npz")
    report = check(small_cert, SHORT, suites.to_states(suites.canonical()), list(range(1, 81)))
    unsafe = next(c for c, v in report.safe.items() if v is not True)
    row = {"case": unsafe, "value": "safe", "depth": "", "nodes": "", "level": 12, "made_by": "", "check": ""}
    wrong_digest = pd.DataFrame([{**row, "certificate": f"{path}@0000000000000000"}])
    with pytest.raises(values.TableError, match=f"case {unsafe}: row names certificate 0000000000000000"):
        values.check_rows(wrong_digest, SHORT)
    not_safe = pd.DataFrame([{**row, "certificate": f"{path}@{small_cert.digest}"}])
    with pytest.raises(values.TableError, match=f"case {unsafe}: row says safe, the checker says"):
        values.check_rows(not_safe, SHORT)


class _RandomTurns:
    """A red that turns anywhere in [-R, R], the extremes half the time (fixed seed)."""

    side = "red"

    def __init__(self, limit, seed):
        self.limit, self.rng = limit, np.random.default_rng(seed)

    def reset(self):
        pass

    def act(self, obs):
        n = len(obs)
        turns = self.rng.uniform(-self.limit, self.limit, n)
        extreme = self.rng.uniform(size=n) < 0.5
        turns[extreme] = self.rng.choice([-self.limit, self.limit], int(extreme.sum()))
        return turns


def test_the_robust_blue_is_never_fired_on_from_its_safe_starts():
    """Property: from every canonical start the shipped table calls safe, the shipped robust
    blue is never fired on by the greedy shooter, lead pursuit, selfplay_red or random turns."""
    from pathlib import Path

    import pandas as pd

    import gs_marl
    from gs_marl.policies.pursuit import scripted_red
    from gs_marl.rollout import play

    root = Path(__file__).resolve().parents[1]
    values = pd.read_csv(root / "leaderboard" / "game_values.csv")
    safe = values.loc[values["value"] == "safe", "case"].to_numpy()
    starts = suites.to_states(suites.canonical())[safe - 1]
    blue = gs_marl.load_policy(root / "baselines" / "robust")
    reds = {
        "greedy": scripted_red("greedy", REF),
        "lead-pursuit": scripted_red("lead-pursuit", REF),
        "random turns": _RandomTurns(REF.red_turn_limit, seed=3),
    }
    try:
        reds["selfplay_red"] = gs_marl.load_policy(root / "baselines" / "selfplay_red")
    except ImportError:  # the torch extra is not installed
        pass
    for name, red in reds.items():
        outcome = play(starts, blue, REF, red=red).outcome
        assert not np.any(outcome == kernel.Outcome.RED_WIN), name
