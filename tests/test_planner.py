"""The optimal planner (baselines/planner): its published table, its searches and its policy.

- every sequence of ``leaderboard/optimal_capture.csv`` replays as a win in exactly
  ``found_steps`` steps through ``rollout.play`` and through the ParallelEnv (all 160);
- ``lower_bound <= found_steps`` and ``certified`` iff they are equal;
- no shipped blue policy (every ``baselines/*/submission.toml``, played here) and no board row
  of ``leaderboard/results.csv`` wins a canonical case in fewer steps than the planner: a policy
  beating the planner is a failure of the planner;
- the searches themselves on small cases (the search library ``planner.py`` and the
  certification tool ``certify.py``), and the planner as a policy.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gs_marl import kernel, rollout, suites
from gs_marl.config import make_config
from gs_marl.policies import GreedyShooter

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "leaderboard" / "optimal_capture.csv"
PRESETS = ("reference", "paper")
#: The board's tracks played on the canonical cases against the greedy shooter.
TRACK_PRESET = {"canonical": "reference", "paper": "paper"}


def _load(name: str, path: Path):
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


policy_mod = _load("gs_marl_baselines_planner_policy", ROOT / "baselines" / "planner" / "policy.py")
planner = policy_mod.planner
certify_tool = _load("gs_marl_baselines_planner_certify", ROOT / "baselines" / "planner" / "certify.py")


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return pd.read_csv(TABLE, keep_default_na=False)


def _found(table, preset) -> pd.DataFrame:
    return table[table["preset"] == preset].set_index("case").sort_index()


class SequencePolicy:
    """Blue plays a fixed action sequence per game (row), then action 2."""

    side = "blue"

    def __init__(self, sequences):
        self.sequences = [list(s) for s in sequences]
        self.k = 0

    def reset(self):
        self.k = 0

    def act(self, obs):
        out = np.array([s[self.k] if self.k < len(s) else 2 for s in self.sequences], np.int64)
        self.k += 1
        return out


def _actions(text) -> list[int]:
    return [int(a) for a in str(text).split()]


def test_table_shape_and_bounds(table):
    assert list(table.columns) == list(certify_tool.CSV_COLUMNS)
    for preset in PRESETS:
        t = _found(table, preset)
        assert list(t.index) == list(range(1, 81))
        assert (t["found_steps"] >= 1).all()
        assert (t["lower_bound"] <= t["found_steps"]).all()
        assert (t["lower_bound"] >= 1).all()
        certified = t["certified"].astype(str).str.lower() == "true"
        assert (certified == (t["lower_bound"] == t["found_steps"])).all()
        assert all(len(_actions(a)) == n for a, n in zip(t["actions"], t["found_steps"]))


@pytest.mark.parametrize("preset", PRESETS)
def test_every_sequence_replays_as_a_win_through_play(table, preset):
    t = _found(table, preset)
    cfg = make_config(preset)
    starts = suites.to_states(suites.canonical())
    seqs = [_actions(a) for a in t["actions"]]
    r = rollout.play(starts, SequencePolicy(seqs), cfg)
    assert (r.outcome == kernel.Outcome.BLUE_WIN).all()
    np.testing.assert_array_equal(r.steps, t["found_steps"].to_numpy())


@pytest.mark.parametrize("preset", PRESETS)
def test_every_sequence_replays_as_a_win_through_the_parallel_env(table, preset):
    import gs_marl

    t = _found(table, preset)
    suite = suites.canonical().set_index("case")
    for case in suite.index:
        env = gs_marl.parallel_env(preset=preset)
        red = GreedyShooter("red", config=env.config if hasattr(env, "config") else make_config(preset))
        row = suite.loc[case]
        obs, _ = env.reset(
            options={
                "blue": (row.blue_x, row.blue_y, row.blue_heading),
                "red": (row.red_x, row.red_y, row.red_heading),
            }
        )
        acts = _actions(t.loc[case, "actions"])
        infos = {}
        for k, a in enumerate(acts):
            assert env.agents, f"case {case}: the game ended after {k} steps"
            turn = np.asarray(red.act(np.asarray(obs["red_0"])[None, :]), np.float64).reshape(1)
            obs, _, term, trunc, infos = env.step({"blue_0": a, "red_0": turn})
        assert term["blue_0"] and not trunc["blue_0"]
        assert infos["blue_0"]["outcome"] == int(kernel.Outcome.BLUE_WIN)
        assert infos["blue_0"]["step"] == len(acts) == t.loc[case, "found_steps"]


def _shipped_blue_submissions():
    from gs_marl.submissions.loading import read_manifest

    out = []
    for manifest in sorted((ROOT / "baselines").glob("*/submission.toml")):
        meta = read_manifest(manifest.parent)
        if meta.get("side", "blue") == "blue" and manifest.parent.name != "planner":
            out.append(manifest.parent)
    return out


def test_no_shipped_policy_wins_faster_than_the_planner(table):
    from gs_marl.submissions.loading import load_policy

    dirs = _shipped_blue_submissions()
    if not dirs:
        pytest.skip("no blue submission shipped yet")
    starts = suites.to_states(suites.canonical())
    faster = []
    for d in dirs:
        try:
            policy = load_policy(str(d))
        except Exception as exc:  # a submission that cannot load here is the board's business
            print(f"skipping {d.name}: {exc}")
            continue
        for preset in PRESETS:
            found = _found(table, preset)["found_steps"].to_numpy()
            r = rollout.play(starts, policy, make_config(preset))
            won = r.outcome == kernel.Outcome.BLUE_WIN
            for case in np.flatnonzero(won & (r.steps < found)) + 1:
                faster.append((d.name, preset, int(case), int(r.steps[case - 1]), int(found[case - 1])))
    assert not faster, f"policies beat the planner (name, preset, case, steps, planner): {faster}"


def test_no_board_row_wins_faster_than_the_planner(table):
    path = ROOT / "leaderboard" / "results.csv"
    if not path.exists():
        pytest.skip("no leaderboard/results.csv yet")
    rows = pd.read_csv(path, dtype=str, keep_default_na=False)
    rows = rows[rows["track"].isin(TRACK_PRESET) & (rows["outcome"] == "blue_win")]
    faster = []
    for r in rows.itertuples(index=False):
        preset = TRACK_PRESET[r.track]
        found = int(_found(table, preset).loc[int(r.case), "found_steps"])
        if int(r.steps) < found:
            faster.append((r.submission, r.track, int(r.case), int(r.steps), found))
    assert not faster, f"board rows beat the planner: {faster}"


def test_bfs_finds_the_published_time_on_small_cases(table):
    starts = planner.canonical_starts()
    cfg = make_config("reference")
    t = _found(table, "reference")
    for case in (11, 16, 26):
        p = planner.solve(starts[case - 1], cfg)
        assert p.steps == t.loc[case, "found_steps"]
        assert planner.replay(starts[case - 1], p.actions, cfg) == (1, p.steps)


def test_certify_proves_a_short_case_and_finds_shorter_wins():
    starts = planner.canonical_starts()
    cfg = make_config("reference")
    start = starts[10]  # case 11: 7 steps
    c = certify_tool.certify(start, 7, cfg)
    assert c.complete and c.lower_bound == 7 and c.win is None
    # asked to prove an over-long target, the exhaustive search returns a real shorter win
    c = certify_tool.certify(start, 9, cfg)
    assert c.win is not None and c.win.steps == 7 and c.lower_bound == 7
    assert planner.replay(start, c.win.actions, cfg) == (1, 7)


def test_certify_split_at_the_root_agrees_with_certify():
    starts = planner.canonical_starts()
    cfg = make_config("reference")
    start = starts[10]  # case 11: 7 steps, certified
    whole = certify_tool.certify(start, 7, cfg, proven=6)
    split = certify_tool.certify_split(start, 7, cfg, proven=6, workers=1)
    assert split.complete and split.lower_bound == whole.lower_bound == 7 and split.win is None
    assert abs(split.nodes - whole.nodes) <= 10  # the same tree, less the root and its children's count
    # over-long target: the split search finds the 7-step win through one first action
    split = certify_tool.certify_split(start, 9, cfg, proven=6, workers=1)
    assert split.win is not None and split.win.steps == 7 == split.lower_bound
    assert planner.replay(start, split.win.actions, cfg) == (1, 7)


def test_root_bound_is_admissible(table):
    starts = planner.canonical_starts()
    for preset in PRESETS:
        found = _found(table, preset)["found_steps"]
        for case in range(1, 81):
            assert planner.root_bound(starts[case - 1], preset) <= found.loc[case]


def test_the_command_line_reproduces_published_rows(table, tmp_path):
    """``certify.py`` in its cheap mode (the BFS, then certification with 3e6 nodes per case)
    writes these cases' published rows exactly: the same sequences and lower bounds."""
    out = tmp_path / "optimal_capture.csv"
    assert (
        certify_tool.main(
            [
                "--preset",
                "reference",
                "--preset",
                "paper",
                "--cases",
                "1,2,16",
                "--budget",
                "3000000",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    written = pd.read_csv(out, keep_default_na=False)
    published = table.merge(written[["preset", "case"]], on=["preset", "case"])
    assert len(written) == 6
    pd.testing.assert_frame_equal(written.reset_index(drop=True), published.reset_index(drop=True))


def test_the_search_library_does_not_import_the_certification_tool():
    import ast

    source = (ROOT / "baselines" / "planner" / "planner.py").read_text()
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add(node.module)
    assert "gs_marl" in names  # the walk saw the imports
    assert not any("certify" in n for n in names)
    assert "spec_from_file_location" not in source  # nor loads it by path


def test_policy_plays_published_times_on_canonical_cases(table):
    cfg = make_config("reference")
    starts = suites.to_states(suites.canonical())
    pol = policy_mod.PlannerPolicy("reference")
    r = rollout.play(starts, pol, cfg)
    assert (r.outcome == kernel.Outcome.BLUE_WIN).all()
    np.testing.assert_array_equal(r.steps, _found(table, "reference")["found_steps"].to_numpy())


def test_policy_plans_from_observations_alone():
    # red away from the origin and turned: the policy sees only blue's relative pose
    cfg = make_config("reference")
    base = suites.to_states(suites.fair(4, seed=7, config=cfg))
    rng = np.random.default_rng(0)
    shift = np.column_stack([rng.uniform(-3, 3, 4), rng.uniform(-3, 3, 4)])
    turn = rng.uniform(0, 2 * math.pi, 4)
    starts = base.copy()
    for i in range(4):  # rotate the whole picture about the origin, then translate it
        c, s = math.cos(turn[i]), math.sin(turn[i])
        for j in (0, 3):
            x, y = base[i, j], base[i, j + 1]
            starts[i, j], starts[i, j + 1] = c * x - s * y + shift[i, 0], s * x + c * y + shift[i, 1]
            starts[i, j + 2] = (base[i, j + 2] + turn[i]) % (2 * math.pi)
    pol = policy_mod.PlannerPolicy("reference", use_table=False)
    r = rollout.play(starts, pol, cfg)
    assert (r.outcome == kernel.Outcome.BLUE_WIN).all()
    # the same plans from red-at-origin reconstructions take the same number of steps
    for i in range(4):
        obs, _ = kernel.observe(starts[i])
        p = planner.solve(
            np.array([*obs[0], 0, 0, 0]),
            cfg,
            cell=policy_mod.ONLINE_CELL,
            cell_heading=policy_mod.ONLINE_CELL_HEADING,
        )
        assert r.steps[i] <= p.steps + 1


@pytest.mark.parametrize("preset", PRESETS)
def test_joint_bound_never_exceeds_the_exact_optimum(preset):
    """Random starts near red: the bound vs the optimum of an unpruned-by-geometry search."""
    cfg = make_config(preset)
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 40:
        d, b = rng.uniform(0.1, 0.7), rng.uniform(-math.pi, math.pi)
        s = np.array([d * math.cos(b), d * math.sin(b), rng.uniform(0, 2 * math.pi), 0, 0, 0])
        bf, rf = kernel.can_fire(s, cfg)
        if bf[0] or rf[0]:
            continue
        exact = certify_tool.certify(s, 5, cfg, bound="distance")  # distance bound only
        assert exact.complete
        for bound in ("joint", "fire"):
            pruned = certify_tool.certify(s, 5, cfg, bound=bound)
            assert pruned.complete
            assert (exact.win is None) == (pruned.win is None)
            if exact.win is not None:
                assert pruned.win.steps == exact.win.steps
                assert planner.root_bound(s, cfg, bound) <= exact.win.steps
        checked += 1


def _child_stepper():
    """A numba function that puts row d's child by blue's action a in row d + 1: the row
    copied, then stepped by the kernel's own greedy-shooter step (the planner's)."""
    import numba

    step = planner.step_greedy

    @numba.njit
    def child(S, BO, RO, T, OC, BF, RF, d, a, params):
        turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps = params
        for k in range(6):
            S[d + 1, k] = S[d, k]
        for k in range(3):
            BO[d + 1, k] = BO[d, k]
            RO[d + 1, k] = RO[d, k]
        T[d + 1] = 0
        OC[d + 1] = 0
        step(
            S,
            BO,
            RO,
            T,
            OC,
            BF,
            RF,
            d + 1,
            a,
            turn_step,
            slow,
            fast,
            red_speed,
            red_limit,
            rng,
            half,
            max_steps,
        )

    return child


def _exact_tree_checker():
    import numba

    child, fire, joint = _child_stepper(), planner.fire_steps, planner.joint_steps

    @numba.njit
    def tree(S, BO, RO, T, OC, BF, RF, d, K, params, closing, turn_max, stats):
        """Exact fewest steps to a win (1000: none within K - d) from row d, by every action
        sequence; at every winnable node, counts the bounds exceeding it (stats[1], [2])."""
        turn_step, slow, fast, red_speed, red_limit, rng, half, max_steps = params
        best = 1000
        if d >= K:
            return best
        for a in range(10):
            child(S, BO, RO, T, OC, BF, RF, d, a, params)
            if OC[d + 1] == 1:
                v = 1
            elif OC[d + 1] != 0:
                continue
            else:
                v = 1 + tree(S, BO, RO, T, OC, BF, RF, d + 1, K, params, closing, turn_max, stats)
            best = min(best, v)
        if best <= K:
            args = (
                BO[d, 0],
                BO[d, 1],
                BO[d, 2],
                closing,
                turn_max,
                rng,
                half,
                red_speed,
                slow,
                fast,
                red_limit,
                K,
            )
            stats[0] += 1
            stats[1] += fire(*args) > best
            stats[2] += joint(*args) > best
            stats[3] += fire(*args) == best
        return best

    return tree


def _tree_roots(cfg, rng, count, K, d_min):
    """``count`` random starts near red (separation U(d_min, 0.25 + 0.2 K), any bearing and
    heading; neither side able to fire), each as the per-depth arrays of a K-step tree walk."""
    roots = 0
    while roots < count:
        d, b = rng.uniform(d_min, 0.25 + 0.2 * K), rng.uniform(-math.pi, math.pi)
        s = np.array([[d * math.cos(b), d * math.sin(b), rng.uniform(0, 2 * math.pi), 0, 0, 0]])
        bf, rf = kernel.can_fire(s, cfg)
        if bf[0] or rf[0]:
            continue
        roots += 1
        S = np.zeros((K + 2, 6))
        BO = np.zeros((K + 2, 3))
        RO = np.zeros((K + 2, 3))
        S[0] = s[0]
        BO[0], RO[0] = (a[0] for a in kernel.observe(s))
        yield (
            S,
            BO,
            RO,
            np.zeros(K + 2, np.int64),
            np.zeros(K + 2, np.int8),
            np.zeros(K + 2, np.bool_),
            np.zeros(K + 2, np.bool_),
        )


@pytest.mark.parametrize("preset", PRESETS)
def test_fire_bound_never_exceeds_the_exact_value_of_any_tree_node(preset):
    """Every node of exhaustive 4-step trees from random starts near red: where a win within
    the steps left exists (its exact fewest steps known from the tree), the pursuit-and-fire
    bound (and the joint bound) never exceeds it. The final-step lemma is tight on many."""
    cfg = make_config(preset)
    tree = _exact_tree_checker()
    params = planner.engagement_params(cfg)
    closing = max(cfg.blue_speeds) + cfg.red_speed
    K = 4
    rng = np.random.default_rng(5)
    stats = np.zeros(4, np.int64)
    for arrays in _tree_roots(cfg, rng, 250, K, 0.1):
        tree(*arrays, 0, K, params, closing, 2 * cfg.blue_turn_step, stats)
    assert stats[0] > 1000  # winnable nodes checked
    assert stats[1] == 0 and stats[2] == 0
    assert stats[3] > stats[0] // 2


def test_value_iteration_builds_and_wins():
    vi = _load("gs_marl_baselines_value_iteration", ROOT / "baselines" / "value_iteration" / "policy.py")
    cfg = make_config("reference")
    coarse = vi.build(cfg, cell=0.1, cell_heading_deg=30.0, extent=1.0)
    assert coarse["values"].shape == (20, 20, 12)
    assert (coarse["values"] == 1).any()
    pol = vi.make_policy()
    starts = suites.to_states(suites.canonical())
    r = rollout.play(starts[:20], pol, cfg)
    assert (r.outcome == kernel.Outcome.BLUE_WIN).all()


def _table_tree_checker():
    import numba

    child, value = _child_stepper(), planner.table_value

    @numba.njit
    def tree(S, BO, RO, T, OC, BF, RF, d, K, params, tab, geom, stats):
        """Exact fewest steps to a win (1000: none within K - d) from row d; at every node
        with a win within the steps left, counts the leaf table exceeding it (stats[1]) and
        its being tight (stats[2]); stats[3] counts nodes it prunes (no win: nothing lost)."""
        best = 1000
        if d >= K:
            return best
        for a in range(10):
            child(S, BO, RO, T, OC, BF, RF, d, a, params)
            if OC[d + 1] == 1:
                v = 1
            elif OC[d + 1] != 0:
                continue
            else:
                v = 1 + tree(S, BO, RO, T, OC, BF, RF, d + 1, K, params, tab, geom, stats)
            best = min(best, v)
        t = value(tab, geom, BO[d, 0], BO[d, 1], BO[d, 2])
        if best <= K - d:
            stats[0] += 1
            stats[1] += t > best
            stats[2] += t == best
        elif t > K - d:
            stats[3] += 1
        return best

    return tree


@pytest.mark.parametrize("preset, rho0", [("reference", 0.0), ("reference", 0.1), ("paper", 0.1)])
def test_leaf_table_never_exceeds_the_exact_value_of_any_tree_node(preset, rho0):
    """A coarse leaf table (the same code as the certificate's, at 6 deg and separation cells
    of 0.04 m, or of 6 % of (0.1 m + rho) with rho0 = 0.1; K = 3): at every node of exhaustive
    3-step trees from random starts near red with a win within the steps left, the table's
    value at the node's cell never exceeds the exact fewest steps; and it prunes many of the
    nodes without one."""
    cfg = make_config(preset)
    table = certify_tool.leaf_table(
        cfg, K=3, cell=0.06 if rho0 else 0.04, cell_angle=math.radians(6.0), rho0=rho0
    )
    tree = _table_tree_checker()
    params = planner.engagement_params(cfg)
    K = 3
    rng = np.random.default_rng(17)
    stats = np.zeros(4, np.int64)
    for arrays in _tree_roots(cfg, rng, 250, K, 0.05):
        tree(*arrays, 0, K, params, table.values, table.geometry(), stats)
    assert stats[0] > 500, stats  # winnable nodes checked
    assert stats[1] == 0, stats
    assert stats[2] > stats[0] // 4, stats
    assert stats[3] > 1000, stats


def test_certify_with_a_leaf_table_agrees():
    cfg = make_config("reference")
    table = certify_tool.leaf_table(cfg, K=3, cell=0.04, cell_angle=math.radians(6.0))
    start = planner.canonical_starts()[10]  # case 11: 7 steps
    plain = certify_tool.certify(start, 7, cfg, proven=6)
    c = certify_tool.certify(start, 7, cfg, proven=6, table=table)
    assert c.complete and c.lower_bound == 7 and c.win is None
    assert c.nodes <= plain.nodes
    one = c.nodes
    c = certify_tool.certify(start, 9, cfg, table=table)
    assert c.win is not None and c.win.steps == 7
    assert planner.replay(start, c.win.actions, cfg) == (1, 7)
    # two tables (each a lower bound): both prune, the proof and the win are the same
    log = certify_tool.leaf_table(cfg, K=2, cell=0.06, cell_angle=math.radians(6.0), rho0=0.1)
    alone = certify_tool.certify(start, 7, cfg, proven=6, table=log)
    both = certify_tool.certify(start, 7, cfg, proven=6, table=[table, log])
    assert both.complete and both.lower_bound == 7 and both.win is None
    assert both.nodes <= min(alone.nodes, one)
    c2 = certify_tool.certify(start, 9, cfg, table=[table, log])
    assert c2.win is not None and c2.win.steps == 7
    assert planner.replay(start, c2.win.actions, cfg) == (1, 7)
    # the BFS pruned by the fire bound and the table finds the same time, with fewer nodes
    joint = planner.solve_deepening(start, cfg)
    p = planner.solve_deepening(start, cfg, bound="fire", table=table)
    assert p.steps == joint.steps == 7 and p.nodes <= joint.nodes
    assert planner.replay(start, p.actions, cfg) == (1, 7)


def test_leaf_table_extended_from_a_base_equals_a_fresh_build():
    cfg = make_config("paper")
    args = dict(cell=0.06, cell_angle=math.radians(6.0), rho0=0.1)
    base = certify_tool.leaf_table(cfg, K=2, **args)
    fresh = certify_tool.leaf_table(cfg, K=4, **args)
    grown = certify_tool.leaf_table(cfg, K=4, base=base, **args)
    assert grown.values.shape == fresh.values.shape and (grown.values == fresh.values).all()


@pytest.mark.parametrize("preset, rho0", [("reference", 0.0), ("paper", 0.05)])
def test_terminal_cells_hold_only_terminal_states(preset, rho0):
    """The cells the leaf table's sweep does not count as continuations (in range and in red's
    or in blue's sector): random world states whose relative state lies in one are, by the
    kernel, states where red or blue can fire."""
    cfg = make_config(preset)
    na, wr = 240, 0.01 if rho0 else 0.005
    wa = 2 * math.pi / na
    nr = 80 if rho0 else 60
    term = certify_tool.terminal_cells(nr, na, wr, wa, rho0, cfg.targeting_range, cfg.targeting_half_angle)
    assert term.any() and not term.all()
    rng = np.random.default_rng(3)
    idx = np.argwhere(term)
    pick = idx[rng.integers(0, len(idx), 4000)]
    u = rng.uniform(0, 1, (len(pick), 3))
    r0 = np.array([planner.rho_edge(int(i), wr, rho0) for i in pick[:, 0]])
    r1 = np.array([planner.rho_edge(int(i) + 1, wr, rho0) for i in pick[:, 0]])
    rho = r0 + u[:, 0] * (r1 - r0)
    phi = -math.pi + (pick[:, 1] + u[:, 1]) * wa
    psi = (pick[:, 2] + u[:, 2]) * wa
    # red anywhere, any heading: the rule is frame-free
    hr = rng.uniform(0, 2 * math.pi, len(pick))
    xr, yr = rng.uniform(-1, 1, (2, len(pick)))
    xb = xr + rho * np.cos(hr + phi)
    yb = yr + rho * np.sin(hr + phi)
    hb = np.mod(hr + phi + psi, 2 * math.pi)
    bf, rf = kernel.can_fire(np.stack([xb, yb, hb, xr, yr, hr], 1), cfg)
    assert (bf | rf).all()
