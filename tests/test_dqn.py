"""The DQN baseline: its parts do what they claim, a short run learns, the shipped models win.

The baselines are reached by path (the package never imports ``baselines``).
"""

import dataclasses
import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib
import torch

from gs_marl import cli, kernel, rollout, suites, training
from gs_marl.config import make_config, parse_assignments
from gs_marl.policies import RandomPolicy

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
dqn = training.load_module(BASELINES / "dqn" / "dqn.py")  # the module the trainers load


def canonical_wins(policy, preset="reference"):
    out = rollout.play(suites.to_states(suites.canonical()), policy, make_config(preset))
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return int(win.sum()), float(out.steps[win].mean()) if win.any() else math.nan


def load_submission(name):
    """The policy of baselines/NAME through its submission.toml entry point, by path."""
    folder = BASELINES / name
    manifest = tomllib.loads((folder / "submission.toml").read_text())
    file, attr = manifest["entry_point"].split(":")
    spec = importlib.util.spec_from_file_location(f"_test_sub_{name}", folder / file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    obj = getattr(module, attr)
    return manifest, obj() if callable(obj) and not hasattr(obj, "act") else obj


#: A training run of a few seconds: what the tests of the loop train.
TINY_RUN = dict(
    total_steps=2048,
    num_games=16,
    hidden=(16,),
    learning_starts=256,
    batch_size=32,
    exploration_steps=1024,
    eval_every=1024,
    validation_size=20,
)
#: The same with failure replay on, probing few starts.
TINY_FAILURE_REPLAY = dict(TINY_RUN, hard_starts=0.5, hard_probe=64, hard_pool=30)


# ------------------------------------------------------------------ schedule, target, loss
def test_epsilon_schedule_is_linear_then_flat():
    assert dqn.linear_schedule(1.0, 0.02, 100, 0) == 1.0
    assert dqn.linear_schedule(1.0, 0.02, 100, 50) == pytest.approx(0.51)
    assert dqn.linear_schedule(1.0, 0.02, 100, 100) == pytest.approx(0.02)
    assert dqn.linear_schedule(1.0, 0.02, 100, 10_000) == pytest.approx(0.02)
    assert dqn.linear_schedule(1.0, 0.02, 0, 0) == 0.02


def test_soft_update_is_polyak_average_and_tau_one_copies():
    torch.manual_seed(0)
    source, target = dqn.QNetwork(hidden=(8,)), dqn.QNetwork(hidden=(8,))
    before = [p.detach().clone() for p in target.parameters()]
    dqn.soft_update(target, source, 0.25)
    for t, b, s in zip(target.parameters(), before, source.parameters()):
        torch.testing.assert_close(t, 0.25 * s + 0.75 * b)
    dqn.soft_update(target, source, 1.0)
    for t, s in zip(target.parameters(), source.parameters()):
        torch.testing.assert_close(t, s)


def test_soft_update_of_listed_parameters_is_the_loop_of_mul_and_add_bit_for_bit():
    torch.manual_seed(0)
    source, target = dqn.QNetwork(hidden=(8, 8)), dqn.QNetwork(hidden=(8, 8))
    expect = [
        t.detach().clone().mul_(1 - 0.01).add_(s.detach(), alpha=0.01)
        for t, s in zip(target.parameters(), source.parameters())
    ]
    dqn.soft_update(list(target.parameters()), list(source.parameters()), 0.01)
    assert all(torch.equal(t, e) for t, e in zip(target.parameters(), expect))
    with pytest.raises(ValueError, match="as many target as source"):
        dqn.soft_update(list(target.parameters())[:-1], list(source.parameters()), 0.01)


class _NoSharing(torch.nn.Module):
    """A QNetwork seen through a plain module: td_loss cannot share its features."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, obs):
        return self.net(obs)


@pytest.mark.parametrize("kind, hidden", [("signed", (32, 32)), ("raw", (16,))])
def test_shared_features_give_the_loss_and_gradients_of_separate_forwards_bit_for_bit(kind, hidden):
    opts = dict(kind=kind, hidden=hidden)
    torch.manual_seed(0)
    online, target = dqn.QNetwork(**opts), dqn.QNetwork(**opts)
    rng = np.random.default_rng(0)
    obs = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    next_obs = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    batch = (obs, torch.from_numpy(rng.integers(0, 10, 64)), torch.rand(64), next_obs, torch.full((64,), 0.7))
    x = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    assert torch.equal(online.from_features(dqn.features(x, kind)), online(x))
    for double_q in (True, False):
        shared = dqn.td_loss(online, target, batch, double_q)
        shared_grads = torch.autograd.grad(shared, list(online.parameters()))
        apart = dqn.td_loss(_NoSharing(online), _NoSharing(target), batch, double_q)
        apart_grads = torch.autograd.grad(apart, list(online.parameters()))
        assert torch.equal(shared, apart)
        assert all(torch.equal(a, b) for a, b in zip(shared_grads, apart_grads))


class TableQ(torch.nn.Module):
    """Q-values looked up by the integer in obs[:, 0]: a network with known outputs."""

    def __init__(self, table):
        super().__init__()
        self.table = torch.tensor(table, dtype=torch.float32)

    def forward(self, obs):
        return self.table[obs[:, 0].long()]


def test_td_loss_targets_double_and_plain():
    online = TableQ([[0.5, 0.0], [0.0, 2.0], [3.0, 1.0]])
    target = TableQ([[0.0, 0.0], [10.0, 20.0], [30.0, 40.0]])
    obs = torch.tensor([[0.0, 0, 0], [0.0, 0, 0]])
    next_obs = torch.tensor([[1.0, 0, 0], [2.0, 0, 0]])
    batch = (obs, torch.tensor([0, 1]), torch.tensor([1.0, 0.0]), next_obs, torch.tensor([0.5, 0.0]))
    # double: online picks a'=1 in state 1 (target 20), a'=0 in state 2 (discount 0)
    y = torch.tensor([1.0 + 0.5 * 20.0, 0.0])
    q = torch.tensor([0.5, 0.0])
    expect = torch.nn.functional.smooth_l1_loss(q, y)
    assert dqn.td_loss(online, target, batch, double_q=True) == pytest.approx(float(expect))
    # plain: the target net picks its own max (20 in state 1): here the same target
    assert dqn.td_loss(online, target, batch, double_q=False) == pytest.approx(float(expect))
    # double and plain differ when the two nets disagree (Huber: |error| - 0.5 beyond 1)
    batch2 = (obs, torch.tensor([0, 0]), torch.tensor([0.0, 0.0]), next_obs, torch.tensor([1.0, 1.0]))
    d = dqn.td_loss(online, target, batch2, double_q=True)  # targets 20, 30
    p = dqn.td_loss(online, target, batch2, double_q=False)  # targets 20, 40
    assert float(d) == pytest.approx(((20 - 0.5 - 0.5) + (30 - 0.5 - 0.5)) / 2)
    assert float(p) == pytest.approx(((20 - 0.5 - 0.5) + (40 - 0.5 - 0.5)) / 2)


def test_huber_loss_is_quadratic_near_zero_linear_far():
    online, target = TableQ([[0.0]]), TableQ([[0.0]])
    obs = torch.zeros(1, 3)
    for ret, expect in ((0.5, 0.125), (3.0, 2.5)):
        batch = (obs, torch.tensor([0]), torch.tensor([ret]), obs, torch.tensor([0.0]))
        assert float(dqn.td_loss(online, target, batch)) == pytest.approx(expect)


def test_n_step_collector_returns_and_discounts():
    gamma = 0.5
    c = dqn.NStepCollector(num_games=2, n=3, gamma=gamma)
    obs = lambda k: np.full((2, 3), float(k), np.float32)  # noqa: E731
    no = np.zeros(2, bool)
    # steps 0 and 1: nothing complete yet
    for k in range(2):
        out = c.push(obs(k), np.array([k, k]), np.zeros(2, np.float32), obs(k + 1), no, no)
        assert len(out[0]) == 0
    # step 2: both games emit the 3-step transition from obs 0, bootstrapping from obs 3
    out = c.push(obs(2), np.array([2, 2]), np.zeros(2, np.float32), obs(3), no, no)
    np.testing.assert_array_equal(out[0][:, 0], [0, 0])
    np.testing.assert_allclose(out[4], [gamma**3] * 2)
    # step 3: game 0 wins (reward 1, terminated), game 1 hits the time limit (truncated)
    out = c.push(
        obs(3),
        np.array([3, 3]),
        np.array([1.0, 0.0], np.float32),
        obs(4),
        np.array([True, False]),
        np.array([False, True]),
    )
    o, a, ret, nxt, disc = out
    assert len(a) == 6  # each game flushes the 3 it holds
    g0 = slice(0, 3)
    np.testing.assert_array_equal(a[g0], [1, 2, 3])
    np.testing.assert_allclose(ret[g0], [gamma**2, gamma, 1.0])
    np.testing.assert_allclose(disc[g0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(ret[3:], [0, 0, 0])
    np.testing.assert_allclose(disc[3:], [gamma**3, gamma**2, gamma])  # bootstrap the draw
    np.testing.assert_array_equal(nxt[:, 0], [4] * 6)
    assert list(c.length) == [0, 0]


def test_replay_buffer_wraps_around():
    buf = dqn.ReplayBuffer(capacity=5)
    for k in range(3):
        buf.add(np.full((3, 3), k), np.full(3, k), np.zeros(3), np.zeros((3, 3)), np.zeros(3))
    assert buf.size == 5 and buf.pos == 4
    assert sorted(buf.actions.tolist()) == [1, 1, 2, 2, 2]
    batch = buf.sample(7, np.random.default_rng(0))
    assert batch[0].shape == (7, 3) and batch[1].dtype == torch.int64


def test_mirror_commutes_with_the_kernel_off_the_tie_break():
    cfg = make_config("reference")
    rng = np.random.default_rng(1)
    s = np.ascontiguousarray(suites.training_starts(rng, 64, cfg))
    m = s.copy()
    m[:, [1, 4]] *= -1
    m[:, [2, 5]] = np.mod(-s[:, [2, 5]], 2 * np.pi)
    a = rng.integers(0, 10, 64)
    assert sorted(dqn.mirror_actions(np.arange(10)).tolist()) == list(range(10))
    t, o = np.zeros(64, np.int64), np.zeros(64, np.int8)
    t2, o2 = t.copy(), o.copy()
    kernel.step_actions_inplace(s, t, o, a, cfg)
    kernel.step_actions_inplace(m, t2, o2, dqn.mirror_actions(a), cfg)
    d = dqn.mirror_obs(kernel.observe(s)[0]) - kernel.observe(m)[0]
    d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d).max() < 1e-9 and (o == o2).all()


def test_paper_mode_is_the_companion_dqn_and_none_of_the_recipes_levers():
    # docs/rules.md, "The paper's DQN": the companion DQN (replay capacity: Table 2's 1e5)
    a = dqn.paper_args()
    assert (
        a.features,
        a.hidden,
        a.learning_rate,
        a.weight_decay,
        a.gamma,
        a.batch_size,
        a.target_sync_every,
        a.tau,
        a.start_epsilon,
        a.end_epsilon,
        a.exploration_steps,
        a.learning_starts,
        a.buffer_size,
        a.eval_every,
        a.stop_at_test,
    ) == (
        "raw",
        (64, 64, 64, 64),
        1e-4,
        1e-5,
        0.99,
        32,
        1000,
        1.0,
        1.0,
        0.02,
        100_000,
        10_000,
        100_000,
        25_000,
        True,
    )
    assert (a.num_games, a.train_frequency, a.n_step, a.double_q, a.loss_reward) == (1, 1, 1, False, 0.0)
    assert a.lr_final_fraction == 1.0  # a constant learning rate
    assert not (
        a.mirror or a.eval_ema or a.jitter_position or a.jitter_heading or a.hard_starts or a.hard_batch
    )
    assert dqn.Args().loss_reward < 0 and dqn.paper_args(seed=3).seed == 3
    assert dqn.recipe_args("paper", seed=3) == dqn.paper_args(seed=3)


def test_rewards_paper_and_zero_sum():
    o = np.array([kernel.Outcome.BLUE_WIN, kernel.Outcome.RED_WIN, kernel.Outcome.DRAW, 0], np.int8)
    np.testing.assert_array_equal(dqn.blue_rewards(o), [1, 0, 0, 0])
    np.testing.assert_array_equal(dqn.blue_rewards(o, -1.0), [1, -1, 0, 0])
    assert dqn.blue_rewards(o, -0.5).dtype == np.float32


def test_signed_bearing_puts_dead_astern_on_reds_clockwise_side():
    # Case 41's start: red heading pi, blue at (0.5, 0) heading 0, i.e. dead astern; red's
    # first turn is clockwise (docs/rules.md, "Known facts"), as for blue just below red's tail (y < 0).
    cfg = make_config("reference")
    start = suites.to_states(suites.canonical())[40:41]
    assert kernel.pursuit_turn(kernel.observe(start)[1], cfg.red_turn_limit)[0] == pytest.approx(
        -cfg.red_turn_limit
    )
    obs = torch.as_tensor(kernel.observe(start)[0], dtype=torch.float32)
    side = lambda dy: dqn.features(obs + torch.tensor([[0.0, dy, 0.0]]), "signed")[0, -1]  # noqa: E731
    for o in (obs, obs * torch.tensor([[1.0, -1.0, 1.0]])):  # either sign of the rounded y
        assert float(dqn.features(o, "signed")[0, -1]) == pytest.approx(-1.0, abs=1e-6)
    assert float(side(-1e-3)) == pytest.approx(-1.0, abs=1e-3)
    assert float(side(+1e-3)) == pytest.approx(1.0, abs=1e-3)


def test_probe_starts_lie_on_reds_axis_and_skip_the_mirror_dead_astern():
    cfg = make_config("reference")
    s = dqn.probe_starts(np.random.default_rng(1), 200, cfg, axis_share=1.0)
    obs = kernel.observe(s)[0]
    assert np.abs(obs[:, 1]).max() < 1e-12 and (obs[:, 0] > 0).any() and (obs[:, 0] < 0).any()
    assert not np.any(kernel.can_fire(s, cfg))
    behind = obs[:, 0] < 0
    np.testing.assert_array_equal(dqn.off_the_tail(obs), ~behind)
    half = kernel.observe(dqn.probe_starts(np.random.default_rng(1), 2000, cfg))[0]
    assert 0.4 < (np.abs(half[:, 1]) < 1e-12).mean() < 0.6  # the default: half on the axis


def test_features_are_transforms_of_the_observation_only():
    obs = torch.tensor([[0.3, -0.4, 1.0]])
    f = dqn.features(obs, "signed")
    assert f.shape == (1, 10)
    assert float(f[0, 4]) == pytest.approx(0.5)  # range
    assert float(f[0, 5]) == pytest.approx(0.6)  # cos of blue's bearing in red's frame
    torch.testing.assert_close(dqn.features(obs, "raw"), obs)
    with pytest.raises(ValueError, match="features must be one of"):
        dqn.features(obs, "polar")


# ------------------------------------------------------------------ a short run learns
def test_short_training_run_through_cli_beats_random(tmp_path, monkeypatch):
    written = []  # the files of each submission the run writes

    def write_submission(*args, **kwargs):
        written.append([Path(f).resolve() for f in kwargs["files"]])
        return real_write_submission(*args, **kwargs)

    real_write_submission = training.write_submission
    monkeypatch.setattr(training, "write_submission", write_submission)
    random_wins, _ = canonical_wins(RandomPolicy("blue", seed=0))
    out = tmp_path / "run"
    argv = [
        "train",
        "dqn",
        "--baselines-dir",
        str(BASELINES),
        "--seed",
        "0",
        "--out",
        str(out),
        "--steps",
        "16000",
        "--no-progress",
        "--set",
        "hidden=64,64",
        "--set",
        "learning_starts=2000",
        "--set",
        "exploration_steps=8000",
        "--set",
        "eval_every=8000",
        "--set",
        "validation_size=50",
        "--set",
        "batch_size=128",
    ]
    assert cli.main(argv) == 0
    log = pd.read_csv(out / "log.csv")
    assert {"steps", "train_win_rate", "val_win_rate", "test_wins", "test_mean_steps"} <= set(log.columns)
    assert (out / "win_rate.png").stat().st_size > 0
    wins, _ = canonical_wins(dqn.GreedyPolicy(dqn.load_q_network(out / "best.pt")))
    assert wins > random_wins + 10, (wins, random_wins)
    # OUT/submission's model.py is written from the one source (tests/test_baselines.py)
    assert written == [[(BASELINES / "dqn" / "model.py").resolve()]]


def test_train_command_errors_clearly_without_trainer(tmp_path, capsys):
    assert cli.main(["train", "nosuch", "--baselines-dir", str(tmp_path)]) == 2
    assert "no trainer 'nosuch'" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match="GS_MARL_BASELINES"):
        training.load_trainer("nosuch", tmp_path)


# ------------------------------------------------------------------ the shipped models
@pytest.mark.parametrize("name, expected_wins", [("dqn", 80), ("dqn_paper", 80)])
def test_shipped_model_scores_its_documented_canonical_wins(name, expected_wins):
    manifest, policy = load_submission(name)
    assert manifest["side"] == "blue"
    obs = suites.training_starts(np.random.default_rng(0), 7, make_config(manifest["preset"]))[:, :3]
    a = policy.act(obs)
    assert a.dtype == np.int64 and a.shape == (7,)
    np.testing.assert_array_equal(a, policy.act(obs))  # deterministic
    wins, _ = canonical_wins(policy, manifest["preset"])
    assert wins >= expected_wins


def test_training_is_deterministic_from_its_seed_and_the_options_change_it():
    small = TINY_RUN

    def weights(**extra):
        res = dqn.train(dqn.Args(seed=3, **small, **extra))
        return [p.detach().clone() for p in res["final_network"].parameters()], res["log"]

    w0, _ = weights()
    for option in (
        dict(jitter_position=0.003, jitter_heading=0.01),
        dict(mirror=False),
        dict(hard_starts=0.0),
        dict(double_q=False, n_step=1),
    ):
        w1, log1 = weights(**option)
        w2, log2 = weights(**option)
        for a, b in zip(w1, w2):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
        assert [r["test_wins"] for r in log1] == [r["test_wins"] for r in log2]
        assert any(not torch.equal(a, b) for a, b in zip(w0, w1)), option


def test_set_overrides_parse_by_field_type_and_name_the_bad_one():
    got = parse_assignments(
        ["double_q=true", "hidden=64,32", "gamma=0.8", "batch_size=1e3", "mirror=no"], dqn.Args
    )
    assert got == {"double_q": True, "hidden": (64, 32), "gamma": 0.8, "batch_size": 1000, "mirror": False}
    with pytest.raises(ValueError, match="double_q.*'ture'"):
        parse_assignments(["double_q=ture"], dqn.Args)
    with pytest.raises(ValueError, match="'gama=0.8'.*did you mean gamma"):
        parse_assignments(["gama=0.8"], dqn.Args)
    with pytest.raises(ValueError, match="'batch_size=2.5': batch_size is an integer"):
        parse_assignments(["batch_size=2.5"], dqn.Args)
    with pytest.raises(ValueError, match="--set gamma given twice"):
        parse_assignments(["gamma=0.8", "gamma=0.9"], dqn.Args)
    # the old name, for one release: the same grammar, its error a SystemExit as it was
    with pytest.warns(DeprecationWarning, match="parse_assignments"):
        assert training.parse_overrides(dqn.Args, ["gamma=0.8"]) == {"gamma": 0.8}
    with pytest.warns(DeprecationWarning), pytest.raises(SystemExit, match="'gama=0.8'"):
        training.parse_overrides(dqn.Args, ["gama=0.8"])


def test_form_losses_benchmark_plays_the_canonical_form_and_names_the_losing_spans(tmp_path):
    # benchmarks/dqn_form_losses.py: at the test's own distances its grid is the canonical suite
    # (docs/rules.md, "The canonical 80-initialization suite"), in the same order
    spec = importlib.util.spec_from_file_location("_form_losses", ROOT / "benchmarks" / "dqn_form_losses.py")
    form = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(form)
    cfg = make_config("reference")
    frame, states = form.form_starts(0.5, 0.9, 0.1, cfg)
    np.testing.assert_array_equal(states, suites.to_states(suites.canonical()))
    assert list(frame.iloc[42]) == [1, 0, 0.7]  # case 43
    lost = np.zeros(len(frame), bool)
    lost[[41, 42, 43, 79]] = True
    assert form.losing_spans(frame, lost) == "1/0: 0.600-0.800 (3); 1/7: 0.900-0.900 (1)"
    frame, states = form.form_starts(0.20, 0.30, 0.001, cfg)  # the targeting range is 0.25
    assert 0 < len(states) < 16 * 101  # starts where either side can fire already are left out
    assert not any(kernel.can_fire(states, cfg)[0]) and not any(kernel.can_fire(states, cfg)[1])
    net = dqn.QNetwork("signed", (8,))
    dqn.save_checkpoint(tmp_path / "n.pt", net)
    assert (
        form.main(
            [
                str(tmp_path / "n.pt"),
                "--d-min",
                "0.5",
                "--d-max",
                "0.9",
                "--step",
                "0.1",
                "--out",
                str(tmp_path / "f.csv"),
            ]
        )
        == 0
    )
    table = pd.read_csv(tmp_path / "f.csv")
    assert table.loc[0, "starts"] == 80 and 0 <= table.loc[0, "lost"] <= 80
    with pytest.raises(SystemExit):
        form.main([str(tmp_path / "n.pt"), "--step", "0"])


def test_snapshots_keep_the_evaluated_network_of_every_evaluation(tmp_path):
    small = TINY_RUN
    res = dqn.train(dqn.Args(seed=3, **small), snapshot_dir=tmp_path / "snaps")
    files = sorted((tmp_path / "snaps").glob("step_*.pt"))
    assert [f.name for f in files] == [f"step_{r['steps']:07d}.pt" for r in res["log"]]
    last = dqn.load_q_network(files[-1])
    for a, b in zip(last.parameters(), res["final_network"].parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # each snapshot plays the canonical suite as it did at its evaluation
    for f, row in zip(files, res["log"]):
        assert canonical_wins(dqn.GreedyPolicy(dqn.load_q_network(f)))[0] == row["test_wins"]


def _training_benchmark():
    spec = importlib.util.spec_from_file_location("_dqn_training", ROOT / "benchmarks" / "dqn_training.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_training_benchmark_times_an_update_without_touching_the_seeded_rngs():
    # benchmarks/dqn_training.py records the machine's speed (ms per update) before each run
    bench = _training_benchmark()
    state, np_state = torch.get_rng_state(), np.random.get_state()
    for args in (dqn.Args(batch_size=32), dqn.paper_args(batch_size=32)):
        ms = bench.update_ms(args, updates=3, warm=1)
        assert math.isfinite(ms) and ms > 0
    assert torch.equal(torch.get_rng_state(), state)
    assert np.array_equal(np.random.get_state()[1], np_state[1])


def test_training_benchmark_summarises_finished_runs_held_figures(tmp_path, capsys):
    # benchmarks/dqn_training.py --logs: the held goal, counted from runs' log.csv
    bench = _training_benchmark()
    logs = {  # (test wins, mean steps to win, cases lost) at each evaluation
        ("a", 0): [(70, 14.0, "1"), (80, 12.5, ""), (80, 11.9, ""), (80, 11.5, "")],
        ("a", 1): [(80, 13.0, ""), (80, 12.0, ""), (79, 11.8, "43"), (80, 11.6, ""), (78, 11.7, "42 43")],
        ("a", 2): [(79, 12.4, "80"), (79, 12.2, "80")],
        ("a", 3): [(80, 11.0, ""), (79, 11.0, "43"), (78, 11.0, "1 43"), (79, 11.0, "43")],
        ("b", 0): [(80, 11.0, ""), (80, 11.1, "")],
    }
    dirs = []
    for (recipe, seed), evals in logs.items():
        d = tmp_path / f"{recipe}_s{seed}"
        d.mkdir()
        args = dqn.Args(seed=seed, total_steps=470_000, gamma=0.8 if recipe == "b" else 0.9)
        (d / "args.json").write_text(json.dumps(dataclasses.asdict(args)))
        pd.DataFrame(
            {
                "steps": [8192 * (i + 1) for i in range(len(evals))],
                "test_wins": [w for w, _, _ in evals],
                "test_mean_steps": [m for _, m, _ in evals],
                "test_lost": [c for _, _, c in evals],
            }
        ).to_csv(d / "log.csv", index=False)
        dirs.append(str(d))
    runs, recipes = bench.summarise_logs(dirs)
    # from the first 80/80 at <= 12 on: seed 0 from its third evaluation, seed 1 from its second
    assert list(runs["held"]) == ["2/2", "2/4", "-", "1/4", "2/2"]
    assert list(runs["steps_to_80"][[0, 1, 3, 4]]) == [16384, 8192, 8192, 8192]
    assert math.isnan(runs["steps_to_80"][2])
    assert list(runs["steps_to_80_at12"][:2]) == [24576, 16384]
    assert list(runs["cases_lost_after_12"]) == ["-", "43 | 42 43", "-", "43 (x2) | 1 43", "-"]
    assert list(recipes["recipe"]) == ["total_steps=470000", "total_steps=470000 gamma=0.8"]
    assert list(recipes["seeds"]) == [4, 1] and list(recipes["seeds_held"]) == [1, 1]
    assert list(recipes["later"]) == [10, 2] and list(recipes["below_80"]) == [5, 0]
    old = json.loads(json.dumps(dataclasses.asdict(dqn.Args(seed=0))))  # as args.json holds it
    del old["hard_starts"], old["hard_batch"]  # a run from before these fields existed
    assert bench.recipe_label(old) == "predates hard_starts,hard_batch"
    assert bench.main(["--logs", *dirs]) == 0
    assert "gamma=0.8" in capsys.readouterr().out
    assert bench.main(["--logs", str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err


def test_failure_replay_keeps_the_lost_starts_and_replays_them_on_their_line_of_sight():
    from gs_marl.policies import PurePursuit

    cfg = make_config("reference")
    rng = np.random.default_rng(0)
    hard = dqn.HardStarts(0.01, np.random.default_rng(1))
    policy = PurePursuit(config=cfg)
    probe = dqn.probe_starts(rng, 400, cfg)
    lost = rollout.play(probe, policy, cfg).outcome != kernel.Outcome.BLUE_WIN
    assert 0 < lost.sum() < 400
    assert hard.refresh(policy, probe, cfg, capacity=10_000) == lost.sum()
    np.testing.assert_array_equal(hard.pool, probe[lost])
    # each refresh plays the kept starts again with the new probe, and keeps the latest lost
    more = dqn.probe_starts(rng, 50, cfg)
    more_lost = rollout.play(more, policy, cfg).outcome != kernel.Outcome.BLUE_WIN
    hard.refresh(policy, more, cfg, capacity=int(lost.sum()))
    np.testing.assert_array_equal(
        hard.pool, np.concatenate([probe[lost], more[more_lost]])[-int(lost.sum()) :]
    )
    # under another policy, the kept starts it wins are dropped
    winner = dqn.GreedyPolicy(dqn.QNetwork("signed", (8,)))
    kept = rollout.play(hard.pool, winner, cfg).outcome != kernel.Outcome.BLUE_WIN
    before = hard.pool.copy()
    hard.refresh(winner, more[:0], cfg, capacity=10_000)
    np.testing.assert_array_equal(hard.pool, before[kept])
    # a replayed start is a kept one with the range scaled along the line of sight
    hard.pool = probe[lost]
    drawn = hard.draw(2000)
    rel, red = drawn[:, 0:2] - drawn[:, 3:5], drawn[:, 3:6]
    src = np.array([np.flatnonzero((probe[lost][:, 3:6] == r).all(1))[0] for r in red])
    rel0 = probe[lost][src, 0:2] - probe[lost][src, 3:5]
    cross = rel[:, 0] * rel0[:, 1] - rel[:, 1] * rel0[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)  # the same line of sight
    scale = np.linalg.norm(rel, axis=1) / np.linalg.norm(rel0, axis=1)
    assert abs(scale.mean() - 1) < 0.002 and 0.008 < scale.std() < 0.012
    np.testing.assert_array_equal(drawn[:, 2], probe[lost][src, 2])  # headings unchanged


def test_failure_replay_is_logged_checked_by_name_and_deterministic():
    small = TINY_FAILURE_REPLAY
    a = dqn.train(dqn.Args(seed=2, **small))
    b = dqn.train(dqn.Args(seed=2, **small))
    assert [r["hard_pool"] for r in a["log"]] == [r["hard_pool"] for r in b["log"]]
    assert all(0 <= r["hard_pool"] <= 30 and 0 <= r["probe_lost"] <= 64 for r in a["log"])
    assert a["log"][0]["probe_lost"] > 0
    for x, y in zip(a["final_network"].parameters(), b["final_network"].parameters()):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    for field, value in (("hard_starts", 1.5), ("hard_probe", 0), ("hard_pool", 0), ("hard_scale", -0.1)):
        with pytest.raises(
            ValueError, match=f"{field}={value!r}" if field != "hard_starts" else "hard_starts"
        ):
            dqn.train(dqn.Args(**dict(small, **{field: value})))


def test_marked_transitions_keep_the_latest_and_skip_overwritten_slots():
    buffer = dqn.ReplayBuffer(10)
    marks = dqn.MarkedTransitions(4)
    z = np.zeros((6, 3), np.float32)
    added = buffer.add(z, np.zeros(6, np.int64), np.zeros(6, np.float32), z, np.zeros(6, np.float32))
    marks.add(added[[1, 3, 5]])
    np.testing.assert_array_equal(np.sort(marks.slots(buffer)), [1, 3, 5])
    marks.add(np.array([0, 2], np.int64))  # a ring of 4: the oldest mark (1) goes
    np.testing.assert_array_equal(np.sort(marks.slots(buffer)), [0, 2, 3, 5])
    # 8 more transitions wrap the buffer: ever-added 0-3 are overwritten, so 0, 2, 3 are no longer held
    buffer.add(
        np.zeros((8, 3), np.float32),
        np.zeros(8, np.int64),
        np.zeros(8, np.float32),
        np.zeros((8, 3), np.float32),
        np.zeros(8, np.float32),
    )
    np.testing.assert_array_equal(marks.slots(buffer), [5])
    marks.add(np.arange(100, 110))  # more than the ring holds: the latest 4 are kept
    np.testing.assert_array_equal(np.sort(marks.ever), [106, 107, 108, 109])


def test_hard_batch_draws_from_replayed_games_and_is_checked_by_name():
    small = dict(TINY_FAILURE_REPLAY, eval_every=512)
    drawn, held = [], [set()]  # each batch's slots, beside the marked slots held as it is drawn
    real_batch, real_slots = dqn.ReplayBuffer.batch, dqn.MarkedTransitions.slots

    def batch(self, idx):
        drawn.append((idx.copy(), held[-1]))
        return real_batch(self, idx)

    def slots(self, buffer):
        out = real_slots(self, buffer)
        held.append(set(out.tolist()))
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dqn.ReplayBuffer, "batch", batch)
        mp.setattr(dqn.MarkedTransitions, "slots", slots)
        dqn.train(dqn.Args(seed=2, hard_batch=0.25, **small))
    # once replayed games have left 8 transitions (a quarter of 32), each batch ends with 8 of them
    hard = [(d, h) for d, h in drawn if len(h) >= 8]
    assert hard and len(hard) < len(drawn)
    assert all(set(d[-8:].tolist()) <= h for d, h in hard)
    plain = dqn.train(dqn.Args(seed=2, **dict(small, hard_batch=0.0)))
    again = dqn.train(dqn.Args(seed=2, hard_batch=0.25, **small))
    assert any(
        not torch.equal(x, y)
        for x, y in zip(plain["final_network"].parameters(), again["final_network"].parameters())
    )
    for bad, match in (
        (dict(hard_batch=1.0), "hard_batch must be in \\[0, 1\\), got 1.0"),
        (dict(hard_batch=0.1, hard_marks=0), "hard_marks=0"),
    ):
        with pytest.raises(ValueError, match=match):
            dqn.train(dqn.Args(**dict(small, **bad)))
    # without failure replay there are no replayed games: hard_batch (on by default) is inert
    off = [
        dqn.train(dqn.Args(seed=2, **dict(small, hard_starts=0.0, hard_batch=b)))["final_network"]
        for b in (0.0, 0.25)
    ]
    for x, y in zip(off[0].parameters(), off[1].parameters()):
        torch.testing.assert_close(x, y, rtol=0, atol=0)


# ------------------------------------------------------------------ recipes, inference apart
@pytest.mark.parametrize(
    "recipe, folder, preset", [("dqn", "dqn", "reference"), ("dqn_paper", "dqn_paper", "paper")]
)
def test_recipes_are_the_runs_that_made_the_shipped_weights(recipe, folder, preset):
    ckpt = torch.load(BASELINES / folder / "weights.pt", weights_only=True)
    made = ckpt["args"]  # the run's dqn.Args as its trainer saved them
    args = dataclasses.asdict(dqn.recipe_args(recipe, seed=0, preset=preset))
    for field, value in args.items():
        if field in made:
            assert made[field] == value or tuple(made[field]) == value, field
        elif field.startswith("jitter_"):  # added since: 0 is the run without it
            assert value == 0.0, field
        else:  # failure replay, added since: off (its other fields then do nothing)
            assert field.startswith("hard_") and args["hard_starts"] == 0.0, field
    removed = {k: v for k, v in made.items() if k not in args}
    # options removed since, each at the one value the trainer now always has
    now = {
        "dueling": False,
        "loss": "huber",
        "advantage_alpha": 0.0,
        "axis_starts": 0.0,
        "validation_grid": True,
    }
    assert removed and removed.items() <= now.items(), removed
    with pytest.raises(ValueError, match=f"recipe {recipe!r} trains on preset {preset!r}"):
        dqn.recipe_args(recipe, preset="reference" if preset == "paper" else "paper")


def test_recipe_flags_name_the_recipes_and_paper_is_an_alias(tmp_path):
    dqn_train = training.load_module(BASELINES / "dqn" / "train.py")  # it loads the same dqn.py

    parser = __import__("argparse").ArgumentParser()
    dqn_train.configure(parser)
    assert set(dqn.RECIPES) == {"default", "paper", "dqn", "dqn_paper"}
    assert dqn_train.build_args(parser.parse_args(["--paper", "--seed", "4"])) == dqn.paper_args(seed=4)
    assert dqn_train.build_args(parser.parse_args(["--recipe", "paper", "--seed", "4"])) == dqn.paper_args(
        seed=4
    )
    assert dqn_train.build_args(parser.parse_args([])) == dqn.Args()
    got = dqn_train.build_args(parser.parse_args(["--recipe", "dqn", "--steps", "100", "--set", "gamma=0.8"]))
    assert (got.total_steps, got.gamma, got.jitter_position, got.buffer_size) == (100, 0.8, 0.003, 200_000)
    with pytest.raises(SystemExit, match="give --preset paper"):
        dqn_train.build_args(parser.parse_args(["--recipe", "dqn_paper"]))
    with pytest.raises(SystemExit, match="--paper is --recipe paper"):
        dqn_train.build_args(parser.parse_args(["--paper", "--recipe", "dqn"]))


def test_trainer_runs_as_a_script_with_the_train_commands_options():
    import subprocess

    out = subprocess.run(
        [sys.executable, str(BASELINES / "dqn" / "dqn.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "--recipe" in out.stdout and "--paper" in out.stdout and "--set" in out.stdout


def test_policies_import_the_model_not_the_trainer_and_hash_only_their_files():
    import subprocess

    from gs_marl.submissions.loading import read_manifest

    for name in ("dqn", "dqn_paper"):
        folder = BASELINES / name
        assert read_manifest(folder)["files"] == ["model.py", "policy.py", "weights.pt"]
        assert "import dqn" not in (folder / "policy.py").read_text()
    # dqn_paper carries its own copy of the model, so that its hash covers the code it runs
    assert (BASELINES / "dqn_paper" / "model.py").read_bytes() == (
        BASELINES / "dqn" / "model.py"
    ).read_bytes()
    code = (
        "import sys; from gs_marl.submissions.loading import load_submission\n"
        "for name in ('dqn', 'dqn_paper'): load_submission('baselines/' + name)\n"
        "files = [getattr(m, '__file__', None) or '' for m in list(sys.modules.values())]\n"
        "print([f for f in files if f.endswith(('dqn.py', 'train.py'))])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
