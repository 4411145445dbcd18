"""The DQN baseline: its parts do what they claim, a short run learns, the shipped models win.

The baselines are reached by path (the package never imports ``baselines``).
"""

import dataclasses
import importlib.util
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from gs_marl import cli, kernel, rollout, suites, training
from gs_marl.config import make_config
from gs_marl.policies import RandomPolicy

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
sys.path.insert(0, str(BASELINES / "dqn"))
import dqn  # noqa: E402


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
    expect = [t.detach().clone().mul_(1 - 0.01).add_(s.detach(), alpha=0.01)
              for t, s in zip(target.parameters(), source.parameters())]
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


@pytest.mark.parametrize("member", [dict(), dict(symmetric=True), dict(dueling=True),
                                    dict(features="cartesian", hidden=(16,))])
def test_shared_features_give_the_loss_and_gradients_of_separate_forwards_bit_for_bit(member):
    kind = member.get("features", "signed")
    opts = dict(kind=kind, hidden=member.get("hidden", (32, 32)), dueling=member.get("dueling", False),
                symmetric=member.get("symmetric", False))
    torch.manual_seed(0)
    online, target = dqn.QNetwork(**opts), dqn.QNetwork(**opts)
    rng = np.random.default_rng(0)
    obs = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    next_obs = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    batch = (obs, torch.from_numpy(rng.integers(0, 10, 64)), torch.rand(64), next_obs, torch.full((64,), 0.7))
    x = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    assert torch.equal(online.from_features(dqn.features(x, kind)), online(x))
    for alpha in (0.0, 0.5):
        shared = dqn.td_loss(online, target, batch, advantage_alpha=alpha)
        shared_grads = torch.autograd.grad(shared, list(online.parameters()))
        apart = dqn.td_loss(_NoSharing(online), _NoSharing(target), batch, advantage_alpha=alpha)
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
    # plain: the target net picks its own max (20 in state 1); mse
    expect = torch.mean((q - y) ** 2)
    assert dqn.td_loss(online, target, batch, double_q=False, loss="mse") == pytest.approx(float(expect))
    # double and plain differ when the two nets disagree
    batch2 = (obs, torch.tensor([0, 0]), torch.tensor([0.0, 0.0]), next_obs, torch.tensor([1.0, 1.0]))
    d = dqn.td_loss(online, target, batch2, double_q=True, loss="mse")   # targets 20, 30
    p = dqn.td_loss(online, target, batch2, double_q=False, loss="mse")  # targets 20, 40
    assert float(d) == pytest.approx(((0.5 - 20) ** 2 + (0.5 - 30) ** 2) / 2)
    assert float(p) == pytest.approx(((0.5 - 20) ** 2 + (0.5 - 40) ** 2) / 2)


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
    np.testing.assert_allclose(out[4], [gamma ** 3] * 2)
    # step 3: game 0 wins (reward 1, terminated), game 1 hits the time limit (truncated)
    out = c.push(obs(3), np.array([3, 3]), np.array([1.0, 0.0], np.float32), obs(4),
                 np.array([True, False]), np.array([False, True]))
    o, a, ret, nxt, disc = out
    assert len(a) == 6  # each game flushes the 3 it holds
    g0 = slice(0, 3)
    np.testing.assert_array_equal(a[g0], [1, 2, 3])
    np.testing.assert_allclose(ret[g0], [gamma ** 2, gamma, 1.0])
    np.testing.assert_allclose(disc[g0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(ret[3:], [0, 0, 0])
    np.testing.assert_allclose(disc[3:], [gamma ** 3, gamma ** 2, gamma])  # bootstrap the draw
    np.testing.assert_array_equal(nxt[:, 0], [4] * 6)
    assert list(c.length) == [0, 0]


def test_return_bounds_are_each_transitions_discounted_return_to_its_games_end():
    gamma, n = 0.5, 2
    c = dqn.NStepCollector(num_games=2, n=n, gamma=gamma)
    buf = dqn.ReplayBuffer(capacity=100, bounds=True)
    bounds = dqn.ReturnBounds(gamma)
    obs = lambda k: np.full((2, 3), float(k), np.float32)  # noqa: E731
    # game 0 wins at its 4th step (reward 1); game 1 draws (the time limit) at its 5th
    for k in range(5):
        term, trunc = np.array([k == 3, False]), np.array([False, k == 4])
        rewards = np.array([float(k == 3), 0.0], np.float32)
        out = c.push(obs(k), np.array([k, k]), rewards, obs(k + 1), term, trunc)
        np.testing.assert_array_equal(out[0][:, 0], c.first_steps)  # obs k is taken at step k
        bounds.record(buf.add(*out), c.games, c.first_steps)
        bounds.finish(buf, term | trunc, np.full(2, k + 1), rewards, term)
        if k == 2:  # nothing has ended: every bound is still -inf
            assert np.isneginf(buf.bounds[:buf.size]).all()
    held = slice(0, buf.size)
    b, first = buf.bounds[held], buf.obs[held, 0]
    assert np.isfinite(b).sum() == 4  # game 0's four transitions; a draw gives no bound
    for slot in np.flatnonzero(np.isfinite(b)):
        assert b[slot] == pytest.approx(gamma ** (3 - first[slot]))  # ends at step 3 (0-based)
    ends = np.isfinite(b) & (buf.discounts[held] == 0.0)
    assert ends.sum() == 2  # the two whose n-step return reaches the win: bound == return
    np.testing.assert_allclose(b[ends], buf.returns[held][ends])
    assert not bounds.added.size  # both games ended: nothing is pending


def test_return_bounds_skip_transitions_overwritten_since():
    buf = dqn.ReplayBuffer(capacity=3, bounds=True)
    z = np.zeros((2, 3))
    first = buf.add(z, np.arange(2), np.zeros(2), z, np.zeros(2))
    buf.add(z, np.arange(2), np.zeros(2), z, np.zeros(2))  # overwrites slot 0 (the first one)
    buf.set_bounds(first, np.array([5.0, 6.0], np.float32))
    np.testing.assert_array_equal(buf.bounds, [-np.inf, 6.0, -np.inf])


def test_td_loss_target_is_at_least_the_bound():
    class TableQ(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1, 2))

        def forward(self, x):
            return self.w.expand(len(x), 2)

    net = TableQ()
    obs = torch.zeros(2, 3)
    batch = (obs, torch.tensor([0, 0]), torch.tensor([0.0, 0.0]), obs, torch.tensor([0.0, 0.0]),
             torch.tensor([0.8, -np.inf]))
    _, errors = dqn.td_loss(net, net, batch, loss="mse", return_errors=True)
    np.testing.assert_allclose(errors.numpy(), [0.8, 0.0])  # max(0, 0.8) and max(0, -inf)


def test_replay_buffer_wraps_around():
    buf = dqn.ReplayBuffer(capacity=5)
    for k in range(3):
        buf.add(np.full((3, 3), k), np.full(3, k), np.zeros(3), np.zeros((3, 3)), np.zeros(3))
    assert buf.size == 5 and buf.pos == 4
    assert sorted(buf.actions.tolist()) == [1, 1, 2, 2, 2]
    batch = buf.sample(7, np.random.default_rng(0))
    assert batch[0].shape == (7, 3) and batch[1].dtype == torch.int64


def test_prioritized_replay_samples_in_proportion_and_weights_by_importance():
    buf = dqn.PrioritizedReplayBuffer(capacity=6, alpha=1.0, eps=0.0)
    z = np.zeros((5, 3), np.float32)
    buf.add(z, np.arange(5), np.zeros(5), z, np.zeros(5))
    assert buf.tree[1] == pytest.approx(5.0)  # every new transition at the top priority, 1
    buf.update(np.arange(5), np.array([1.0, -2.0, 3.0, 4.0, 0.0]))  # |TD error| ** 1
    assert buf.max_priority == 4.0 and buf.tree[1] == pytest.approx(10.0)
    rng = np.random.default_rng(0)
    counts = np.zeros(5)
    for _ in range(500):
        _, slots, weights = buf.sample(10, rng, beta=1.0)
        np.add.at(counts, slots, 1)
    # stratified: each tenth of the total is one draw, so the shares are exact
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4, 0.0])
    batch, slots, weights = buf.sample(10, rng, beta=1.0)
    assert batch[0].shape == (10, 3)
    # (N P(i)) ** -beta over its largest: P = p / 10, so the weights are 1 / p over 1 / min p
    np.testing.assert_allclose(weights.numpy(), 1.0 / np.array([1.0, 2, 3, 4])[slots])
    # a new transition enters at the highest priority seen, overwriting the oldest slot
    buf.add(z[:2], np.array([7, 8]), np.zeros(2), z[:2], np.zeros(2))
    assert buf.tree[buf.leaf0 + 5] == 4.0 and buf.tree[buf.leaf0 + 0] == 4.0
    assert buf.tree[1] == pytest.approx(np.sum(buf.tree[buf.leaf0:]))


def test_td_loss_weights_and_errors():
    online, target = TableQ([[0.0], [1.0]]), TableQ([[0.0], [0.0]])
    obs = torch.tensor([[0.0, 0, 0], [1.0, 0, 0]])
    batch = (obs, torch.tensor([0, 0]), torch.tensor([0.5, 0.0]), obs, torch.tensor([0.0, 0.0]))
    loss, errors = dqn.td_loss(online, target, batch, loss="mse",
                               weights=torch.tensor([1.0, 0.5]), return_errors=True)
    np.testing.assert_allclose(errors.numpy(), [0.5, -1.0])
    assert float(loss) == pytest.approx((0.25 * 1.0 + 1.0 * 0.5) / 2)


def test_munchausen_target_adds_the_clipped_log_policy_and_the_soft_value():
    # Munchausen DQN: y = R + alpha * clip(tau * log pi'(a|s), l0, 0)
    #                    + discount * sum_b pi'(b|s') (Q'(s', b) - tau * log pi'(b|s'))
    online = TableQ([[0.0, 0.0], [0.0, 0.0]])
    target = TableQ([[1.0, 3.0], [10.0, 20.0]])
    obs = torch.tensor([[0.0, 0, 0], [0.0, 0, 0]])
    next_obs = torch.tensor([[1.0, 0, 0], [1.0, 0, 0]])
    batch = (obs, torch.tensor([0, 1]), torch.tensor([0.5, 1.0]), next_obs, torch.tensor([0.5, 0.0]))
    alpha, tau, clip = 0.9, 2.0, -1.0
    log_pi_here = np.log(np.exp(np.array([1.0, 3.0]) / tau) / np.exp(np.array([1.0, 3.0]) / tau).sum())
    pi_next = np.exp(np.array([10.0, 20.0]) / tau) / np.exp(np.array([10.0, 20.0]) / tau).sum()
    soft_value = float((pi_next * (np.array([10.0, 20.0]) - tau * np.log(pi_next))).sum())
    bonus = alpha * np.clip(tau * log_pi_here, clip, 0.0)  # action 0: clipped to -1; action 1: not
    assert bonus[0] == pytest.approx(-0.9) and -0.9 < bonus[1] < 0
    y = np.array([0.5 + bonus[0] + 0.5 * soft_value, 1.0 + bonus[1]])  # the second ended: no bootstrap
    loss, errors = dqn.td_loss(online, target, batch, loss="mse", return_errors=True,
                               munchausen=(alpha, tau, clip))
    np.testing.assert_allclose(errors.numpy(), y, rtol=1e-5)
    assert float(loss) == pytest.approx(float(np.mean(y ** 2)), rel=1e-5)
    # as tau -> 0 the soft value is the target net's max and the bonus of the greedy action is 0
    _, errors = dqn.td_loss(online, target, batch, loss="mse", return_errors=True,
                            munchausen=(alpha, 1e-4, clip))
    np.testing.assert_allclose(errors.numpy(), [0.5 - 0.9 + 0.5 * 20.0, 1.0], rtol=1e-4)


def test_munchausen_hl_gauss_and_fourier_settings_are_checked_by_name():
    for field, value in (("munchausen_alpha", -0.5), ("munchausen_alpha", math.nan), ("munchausen_tau", 0.0)):
        args = dqn.Args(total_steps=64, num_games=8, **{"munchausen_alpha": 0.9, field: value})
        with pytest.raises(ValueError, match=field):
            dqn.train(args)
    for fields, name in (({"value_bins": 11, "value_sigma": 0.0}, "value_sigma"),
                         ({"value_bins": 1}, "value_bins"), ({"fourier_features": -2}, "fourier_features")):
        with pytest.raises(ValueError, match=name):
            dqn.train(dqn.Args(total_steps=64, num_games=8, **fields))
    with pytest.raises(ValueError, match="step_reward.*nan"):
        dqn.train(dqn.Args(total_steps=64, num_games=8, step_reward=math.nan))
    with pytest.raises(ValueError, match="return_bound.*step_reward=-0.02"):
        dqn.train(dqn.Args(total_steps=64, num_games=8, return_bound=True, step_reward=-0.02))
    with pytest.raises(ValueError, match="return_bound.*jitter_position=0.003"):
        dqn.train(dqn.Args(total_steps=64, num_games=8, return_bound=True, jitter_position=0.003))


def test_symmetric_network_is_mirror_equivariant_and_ties_a_symmetric_start(tmp_path):
    torch.manual_seed(0)
    net = dqn.QNetwork("signed", (16, 16), symmetric=True)
    rng = np.random.default_rng(1)
    obs = np.c_[rng.uniform(-1, 1, (200, 2)), rng.uniform(0, 2 * np.pi, 200)].astype(np.float32)
    obs = obs[dqn.off_the_tail(obs)]
    with torch.no_grad():
        q = net(torch.from_numpy(obs))
        q_mirror = net(torch.from_numpy(dqn.mirror_obs(obs)))
    torch.testing.assert_close(q, q_mirror[:, dqn.mirror_actions(np.arange(10))], rtol=0, atol=1e-6)
    # red dead ahead of blue, the same heading, or facing it: turning left and right tie (to the
    # float32 round-off of sin(pi) in the features)
    turns_swapped = dqn.mirror_actions(np.arange(10))
    with torch.no_grad():
        q0 = net(torch.tensor([[0.5, 0.0, 0.0], [0.5, 0.0, math.pi]]))
    torch.testing.assert_close(q0, q0[:, turns_swapped], rtol=0, atol=1e-6)
    # blue dead astern of red: red's tie-break makes the start asymmetric, and so are the values
    f = dqn.features(torch.tensor([[-0.6, 0.0, math.pi]]), "signed")
    assert f[0, -1] == -1.0
    with torch.no_grad():
        q1 = net(torch.tensor([[-0.6, 0.0, math.pi]]))[0]
    assert (q1 - q1[turns_swapped]).abs().max() > 1e-3
    path = tmp_path / "s.pt"
    dqn.save_checkpoint(path, net)
    back = dqn.load_q_network(path)
    assert back.symmetric
    with torch.no_grad():
        torch.testing.assert_close(back(torch.from_numpy(obs)), q, rtol=0, atol=0)
    with pytest.raises(ValueError, match="symmetric.*raw"):
        dqn.QNetwork("raw", (8,), symmetric=True)
    with pytest.raises(ValueError, match="symmetric.*value_bins=11"):
        dqn.QNetwork("signed", (8,), value_bins=11, symmetric=True)


def test_ensemble_acts_on_the_mean_and_trains_each_member_on_the_ensembles_next_action(tmp_path):
    torch.manual_seed(0)
    net = dqn.make_q_network(3, kind="signed", hidden=(16,))
    target = dqn.make_q_network(3, kind="signed", hidden=(16,))
    rng = np.random.default_rng(2)
    def obs(n):
        return torch.from_numpy(np.c_[rng.uniform(-1, 1, (n, 2)), rng.uniform(0, 2 * np.pi, n)].astype(np.float32))
    o, o2 = obs(64), obs(64)
    with torch.no_grad():
        each = torch.stack([m(o) for m in net.members])
        torch.testing.assert_close(net(o), each.mean(0))
    assert not torch.equal(each[0], each[1])  # independently initialised
    batch = (o, torch.from_numpy(rng.integers(0, 10, 64)), torch.rand(64), o2, torch.full((64,), 0.9 ** 3))
    # double DQN: a' is the ensemble's greedy action, valued by each member's own target net
    with torch.no_grad():
        shared = net(o2).argmax(1)
    expect = torch.stack([dqn.td_loss(m, t, batch, next_actions=shared)
                          for m, t in zip(net.members, target.members)]).mean()
    loss = dqn.td_loss(net, target, batch)
    torch.testing.assert_close(loss, expect)
    with torch.no_grad():  # which differs from each member picking its own a'
        own = torch.stack([dqn.td_loss(m, t, batch) for m, t in zip(net.members, target.members)]).mean()
    assert not torch.isclose(own, expect)
    loss.backward()
    assert all(m.head.weight.grad.abs().sum() > 0 for m in net.members)
    path = tmp_path / "e.pt"
    dqn.save_checkpoint(path, net)
    back = dqn.load_q_network(path)
    assert isinstance(back, dqn.QEnsemble) and len(back.members) == 3
    with torch.no_grad():
        torch.testing.assert_close(back(o), net(o), rtol=0, atol=0)
    assert dqn.GreedyPolicy(back).act(o.numpy()).tolist() == net(o).argmax(1).tolist()
    assert isinstance(dqn.make_q_network(1, kind="signed", hidden=(8,)), dqn.QNetwork)
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match=f"ensemble.*{bad!r}"):
            dqn.make_q_network(bad, kind="signed", hidden=(8,))
    with pytest.raises(ValueError, match="ensemble.*-1"):
        dqn.train(dqn.Args(total_steps=64, num_games=8, ensemble=-1))


def test_hl_gauss_targets_are_distributions_centred_on_the_target():
    support = torch.linspace(-0.6, 1.1, 35)
    target = torch.tensor([-0.6, 0.0, 0.3333, 0.81, 1.1])
    probs = dqn.hl_gauss_probs(target, support, 0.75)
    assert probs.shape == (5, 35) and bool((probs >= 0).all())
    torch.testing.assert_close(probs.sum(1), torch.ones(5))
    mean = (probs * support).sum(1)
    # away from the ends the smeared histogram's mean is the target itself
    torch.testing.assert_close(mean[1:4], target[1:4], atol=1e-3, rtol=0)
    assert int(probs[2].argmax()) == int((support - 0.3333).abs().argmin())


def test_hl_gauss_network_values_and_loss_are_the_histograms():
    torch.manual_seed(0)
    net = dqn.QNetwork("signed", (16,), value_bins=11, value_min=-0.5, value_max=1.0)
    obs = torch.tensor([[0.6, 0.1, 1.0], [-0.4, 0.3, 2.0]])
    logits = net.logits(obs)
    assert logits.shape == (2, 10, 11)
    torch.testing.assert_close(net(obs), (logits.softmax(-1) * torch.linspace(-0.5, 1.0, 11)).sum(-1))
    target = TableQ([[0.0] * 10])
    batch = (obs, torch.tensor([3, 7]), torch.tensor([0.4, 1.0]), obs, torch.tensor([0.0, 0.0]))
    loss, errors = dqn.td_loss(net, target, batch, return_errors=True, value_sigma=0.75)
    probs = dqn.hl_gauss_probs(torch.tensor([0.4, 1.0]), net.support, 0.75)
    picked = logits[torch.arange(2), torch.tensor([3, 7])]
    expect = -(probs * picked.log_softmax(-1)).sum(1).mean()
    assert float(loss.detach()) == pytest.approx(float(expect.detach()), rel=1e-5)
    np.testing.assert_allclose(errors.numpy(), [0.4, 1.0] - net(obs)[[0, 1], [3, 7]].detach().numpy(), rtol=1e-5)
    with pytest.raises(ValueError, match="value_bins"):
        dqn.QNetwork("signed", (16,), dueling=True, value_bins=11)


def test_hl_gauss_checkpoint_round_trips(tmp_path):
    torch.manual_seed(1)
    net = dqn.QNetwork("signed", (16, 16), value_bins=21, value_min=-0.6, value_max=1.1)
    dqn.save_checkpoint(tmp_path / "n.pt", net)
    back = dqn.load_q_network(tmp_path / "n.pt")
    obs = torch.tensor(suites.to_states(suites.canonical())[:, :3], dtype=torch.float32)
    torch.testing.assert_close(back(obs), net(obs))
    assert back.spec() == net.spec() and back.spec()["value_bins"] == 21


def test_fourier_features_are_a_fixed_projection_kept_in_the_checkpoint(tmp_path):
    torch.manual_seed(0)
    a = dqn.QNetwork("signed", (16,), fourier_features=8, fourier_scale=1.0)
    torch.manual_seed(1)
    b = dqn.QNetwork("signed", (16,), fourier_features=8, fourier_scale=1.0)
    # the projection is its own fixed draw: the same whatever torch's seed, scaled by the scale
    torch.testing.assert_close(a.projection, b.projection)
    c = dqn.QNetwork("signed", (16,), fourier_features=8, fourier_scale=3.0)
    torch.testing.assert_close(c.projection, 3.0 * a.projection)
    obs = torch.tensor([[0.6, 0.1, 1.0], [-0.4, 0.3, 2.0]])
    f = dqn.features(obs, "signed")
    x = a.inputs(obs)
    assert x.shape == (2, dqn.FEATURE_SIZES["signed"] + 16)
    torch.testing.assert_close(x, torch.cat([f, torch.sin(f @ a.projection), torch.cos(f @ a.projection)], 1))
    assert a.body[0].in_features == x.shape[1]
    dqn.save_checkpoint(tmp_path / "f.pt", a)
    back = dqn.load_q_network(tmp_path / "f.pt")
    assert back.spec() == a.spec() and back.spec()["fourier_features"] == 8
    torch.testing.assert_close(back(obs), a(obs))
    # without them, the input is the features alone
    torch.testing.assert_close(dqn.QNetwork("signed", (16,)).inputs(obs), f)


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


def test_margin_configs_make_every_training_win_a_true_win_no_later():
    cfg = make_config("reference")
    assert dqn.training_margin_configs(cfg, 0.0, 0.0) is None
    blue, red = dqn.training_margin_configs(cfg, 0.01, 0.005)
    assert blue.targeting_half_angle == cfg.targeting_half_angle - 0.01
    assert red.targeting_range == cfg.targeting_range + 0.005
    assert (blue.blue_speeds, red.red_turn_limit) == (cfg.blue_speeds, cfg.red_turn_limit)
    # poses near the firing boundary: blue's margin test implies the true one, the true red
    # test implies red's margin one; so a margin win (red never, then blue) is a true win
    rng = np.random.default_rng(9)
    s = np.zeros((20000, 6))
    d = rng.uniform(0.15, 0.3, 20000)
    bearing = rng.uniform(-math.pi, math.pi, 20000)
    s[:, 0], s[:, 1] = d * np.cos(bearing), d * np.sin(bearing)
    s[:, 2] = bearing + math.pi + rng.normal(0, 0.15, 20000)  # blue roughly facing red
    s[:, 5] = bearing + rng.normal(0, 0.15, 20000)  # red roughly facing blue
    bf, rf = kernel.can_fire(s, cfg)
    bf_margin, _ = kernel.can_fire(s, blue)
    _, rf_margin = kernel.can_fire(s, red)
    assert not (bf_margin & ~bf).any() and not (rf & ~rf_margin).any()
    assert (bf & ~bf_margin).sum() > 100 and (rf_margin & ~rf).sum() > 100  # the margin bites
    for bad, field in (((-0.01, 0.0), "margin_angle"), ((0.0, math.nan), "margin_range"),
                       ((0.2, 0.0), "margin_angle")):
        with pytest.raises(ValueError, match=field):
            dqn.training_margin_configs(cfg, *bad)


def test_paper_mode_is_the_companion_dqn_and_none_of_the_recipes_levers():
    # shared/spec/engagement.md, "Known facts": the companion DQN (replay capacity: Table 2's 1e5)
    a = dqn.paper_args()
    assert (a.features, a.hidden, a.learning_rate, a.weight_decay, a.gamma, a.batch_size,
            a.target_sync_every, a.tau, a.start_epsilon, a.end_epsilon, a.exploration_steps,
            a.learning_starts, a.buffer_size, a.eval_every, a.stop_at_test) == (
        "raw", (64, 64, 64, 64), 1e-4, 1e-5, 0.99, 32, 1000, 1.0, 1.0, 0.02, 100_000, 10_000,
        100_000, 25_000, True)
    assert (a.num_games, a.train_frequency, a.n_step, a.double_q, a.loss_reward) == (1, 1, 1, False, 0.0)
    assert not (a.mirror or a.prioritized or a.dueling or a.eval_ema or a.axis_starts
                or a.margin_angle or a.margin_range or a.jitter_position or a.advantage_alpha
                or a.munchausen_alpha or a.value_bins or a.fourier_features or a.symmetric
                or a.return_bound or a.step_reward or a.hard_starts or a.hard_batch)
    assert a.ensemble == 1
    assert dqn.Args().loss_reward < 0 and dqn.paper_args(seed=3).seed == 3


def test_rewards_paper_and_zero_sum():
    o = np.array([kernel.Outcome.BLUE_WIN, kernel.Outcome.RED_WIN, kernel.Outcome.DRAW, 0], np.int8)
    np.testing.assert_array_equal(dqn.blue_rewards(o), [1, 0, 0, 0])
    np.testing.assert_array_equal(dqn.blue_rewards(o, -1.0), [1, -1, 0, 0])
    np.testing.assert_allclose(dqn.blue_rewards(o, -0.5, -0.02), [0.98, -0.52, -0.02, -0.02], rtol=1e-6)


def test_signed_bearing_puts_dead_astern_on_reds_clockwise_side():
    # Case 41's start: red heading pi, blue at (0.5, 0) heading 0, i.e. dead astern; red's
    # first turn is clockwise (spec, "Known facts"), as for blue just below red's tail (y < 0).
    cfg = make_config("reference")
    start = suites.to_states(suites.canonical())[40:41]
    assert kernel.pursuit_turn(kernel.observe(start)[1], cfg.red_turn_limit)[0] == pytest.approx(-cfg.red_turn_limit)
    obs = torch.as_tensor(kernel.observe(start)[0], dtype=torch.float32)
    side = lambda dy: dqn.features(obs + torch.tensor([[0.0, dy, 0.0]]), "signed")[0, -1]  # noqa: E731
    for o in (obs, obs * torch.tensor([[1.0, -1.0, 1.0]])):  # either sign of the rounded y
        assert float(dqn.features(o, "signed")[0, -1]) == pytest.approx(-1.0, abs=1e-6)
    assert float(side(-1e-3)) == pytest.approx(-1.0, abs=1e-3)
    assert float(side(+1e-3)) == pytest.approx(1.0, abs=1e-3)
    torch.testing.assert_close(dqn.features(obs, "signed")[:, :9], dqn.features(obs, "polar"))


def test_axis_starts_lie_on_reds_axis_and_skip_the_mirror_dead_astern():
    cfg = make_config("reference")
    s = dqn.starts(np.random.default_rng(1), 200, cfg, axis_share=1.0)
    obs = kernel.observe(s)[0]
    assert np.abs(obs[:, 1]).max() < 1e-12 and (obs[:, 0] > 0).any() and (obs[:, 0] < 0).any()
    assert not np.any(kernel.can_fire(s, cfg))
    behind = obs[:, 0] < 0
    np.testing.assert_array_equal(dqn.off_the_tail(obs), ~behind)
    paper = dqn.starts(np.random.default_rng(1), 200, cfg)  # share 0: the paper's starts, same RNG use
    np.testing.assert_array_equal(paper, suites.training_starts(np.random.default_rng(1), 200, cfg))


def test_symmetric_axis_starts_fly_along_the_axis_and_leave_other_draws_alone():
    cfg = make_config("reference")
    s = dqn.starts(np.random.default_rng(3), 400, cfg, axis_share=1.0, symmetric_share=1.0)
    obs = kernel.observe(s)[0]
    rel = np.mod(obs[:, 2] + 1e-9, math.pi) - 1e-9  # heading relative to red's: 0 or pi
    assert np.abs(obs[:, 1]).max() < 1e-12 and np.abs(rel).max() < 1e-9
    toward = np.cos(obs[:, 2]) * np.sign(obs[:, 0]) < 0  # blue flying at red
    assert 0.3 < toward.mean() < 0.7 and not np.any(kernel.can_fire(s, cfg))
    # a share of 0 draws what the axis starts drew before it existed
    np.testing.assert_array_equal(dqn.starts(np.random.default_rng(3), 400, cfg, 0.5, 0.0),
                                  dqn.starts(np.random.default_rng(3), 400, cfg, 0.5))
    with pytest.raises(ValueError, match="hard_symmetric must be in \\[0, 1\\], got 1.5"):
        dqn.train(dqn.Args(hard_symmetric=1.5, total_steps=64))


def test_features_are_transforms_of_the_observation_only():
    obs = torch.tensor([[0.3, -0.4, 1.0]])
    f = dqn.features(obs, "polar")
    assert f.shape == (1, 9)
    assert float(f[0, 4]) == pytest.approx(0.5)  # range
    assert float(f[0, 5]) == pytest.approx(0.6)  # cos of blue's bearing in red's frame
    torch.testing.assert_close(dqn.features(obs, "raw"), obs)


# ------------------------------------------------------------------ a short run learns
def test_short_training_run_through_cli_beats_random(tmp_path):
    random_wins, _ = canonical_wins(RandomPolicy("blue", seed=0))
    out = tmp_path / "run"
    argv = ["train", "dqn", "--baselines-dir", str(BASELINES), "--seed", "0", "--out", str(out),
            "--steps", "16000", "--no-progress",
            "--set", "hidden=64,64", "--set", "learning_starts=2000", "--set", "exploration_steps=8000",
            "--set", "eval_every=8000", "--set", "validation_size=50", "--set", "batch_size=128"]
    assert cli.main(argv) == 0
    log = pd.read_csv(out / "log.csv")
    assert {"steps", "train_win_rate", "val_win_rate", "test_wins", "test_mean_steps"} <= set(log.columns)
    assert (out / "win_rate.png").stat().st_size > 0
    wins, _ = canonical_wins(dqn.GreedyPolicy(dqn.load_q_network(out / "best.pt")))
    assert wins > random_wins + 10, (wins, random_wins)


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
    small = dict(total_steps=2048, num_games=16, hidden=(16,), learning_starts=256, batch_size=32,
                 exploration_steps=1024, eval_every=1024, validation_size=20, validation_grid=False)
    def weights(**extra):
        res = dqn.train(dqn.Args(seed=3, **small, **extra))
        return [p.detach().clone() for p in res["final_network"].parameters()], res["log"]
    w0, _ = weights()
    for option in (dict(jitter_position=0.003, jitter_heading=0.01), dict(prioritized=True, hard_batch=0.0),
                   dict(margin_angle=0.01, margin_range=0.005), dict(return_bound=True),
                   dict(symmetric=True, mirror=False), dict(ensemble=2)):
        w1, log1 = weights(**option)
        w2, log2 = weights(**option)
        for a, b in zip(w1, w2):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
        assert [r["test_wins"] for r in log1] == [r["test_wins"] for r in log2]
        assert any(not torch.equal(a, b) for a, b in zip(w0, w1)), option


def test_set_overrides_parse_by_field_type_and_name_the_bad_one():
    got = training.parse_overrides(dqn.Args, ["prioritized=true", "hidden=64,32", "gamma=0.8",
                                              "batch_size=1e3", "mirror=no"])
    assert got == {"prioritized": True, "hidden": (64, 32), "gamma": 0.8, "batch_size": 1000,
                   "mirror": False}
    with pytest.raises(SystemExit, match="prioritized.*'ture'"):
        training.parse_overrides(dqn.Args, ["prioritized=ture"])
    with pytest.raises(SystemExit, match="'gama=0.8'"):
        training.parse_overrides(dqn.Args, ["gama=0.8"])


def test_form_losses_benchmark_plays_the_canonical_form_and_names_the_losing_spans(tmp_path):
    # benchmarks/dqn_form_losses.py: at the test's own distances its grid is the canonical suite
    # (shared/spec/engagement.md, "The canonical 80-initialization suite"), in the same order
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
    assert form.main([str(tmp_path / "n.pt"), "--d-min", "0.5", "--d-max", "0.9", "--step", "0.1",
                      "--out", str(tmp_path / "f.csv")]) == 0
    table = pd.read_csv(tmp_path / "f.csv")
    assert table.loc[0, "starts"] == 80 and 0 <= table.loc[0, "lost"] <= 80
    with pytest.raises(SystemExit):
        form.main([str(tmp_path / "n.pt"), "--step", "0"])


def test_snapshots_keep_the_evaluated_network_of_every_evaluation(tmp_path):
    small = dict(total_steps=2048, num_games=16, hidden=(16,), learning_starts=256, batch_size=32,
                 exploration_steps=1024, eval_every=1024, validation_size=20, validation_grid=False)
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
    # benchmarks/dqn_training.py --logs: the issue's held goal, counted from runs' log.csv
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
        args = dqn.Args(seed=seed, total_steps=470_000, step_reward=-0.02 if recipe == "b" else 0.0)
        (d / "args.json").write_text(json.dumps(dataclasses.asdict(args)))
        pd.DataFrame({"steps": [8192 * (i + 1) for i in range(len(evals))],
                      "test_wins": [w for w, _, _ in evals], "test_mean_steps": [m for _, m, _ in evals],
                      "test_lost": [c for _, _, c in evals]}).to_csv(d / "log.csv", index=False)
        dirs.append(str(d))
    runs, recipes = bench.summarise_logs(dirs)
    # from the first 80/80 at <= 12 on: seed 0 from its third evaluation, seed 1 from its second
    assert list(runs["held"]) == ["2/2", "2/4", "-", "1/4", "2/2"]
    assert list(runs["steps_to_80"][[0, 1, 3, 4]]) == [16384, 8192, 8192, 8192]
    assert math.isnan(runs["steps_to_80"][2])
    assert list(runs["steps_to_80_at12"][:2]) == [24576, 16384]
    assert list(runs["cases_lost_after_12"]) == ["-", "43 | 42 43", "-", "43 (x2) | 1 43", "-"]
    assert list(recipes["recipe"]) == ["total_steps=470000", "total_steps=470000 step_reward=-0.02"]
    assert list(recipes["seeds"]) == [4, 1] and list(recipes["seeds_held"]) == [1, 1]
    assert list(recipes["later"]) == [10, 2] and list(recipes["below_80"]) == [5, 0]
    old = json.loads(json.dumps(dataclasses.asdict(dqn.Args(seed=0))))  # as args.json holds it
    del old["hard_starts"], old["step_reward"]  # a run from before these fields existed
    assert bench.recipe_label(old) == "predates step_reward,hard_starts"
    assert bench.main(["--logs", *dirs]) == 0
    assert "step_reward=-0.02" in capsys.readouterr().out
    assert bench.main(["--logs", str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err


def test_failure_replay_keeps_the_lost_starts_and_replays_them_on_their_line_of_sight():
    from gs_marl.policies import PurePursuit
    cfg = make_config("reference")
    rng = np.random.default_rng(0)
    hard = dqn.HardStarts(0.01, np.random.default_rng(1))
    policy = PurePursuit(config=cfg)
    probe = dqn.starts(rng, 400, cfg, 0.5)
    lost = rollout.play(probe, policy, cfg).outcome != kernel.Outcome.BLUE_WIN
    assert 0 < lost.sum() < 400
    assert hard.refresh(policy, probe, cfg, capacity=10_000) == lost.sum()
    np.testing.assert_array_equal(hard.pool, probe[lost])
    # each refresh plays the kept starts again with the new probe, and keeps the latest lost
    more = dqn.starts(rng, 50, cfg, 0.5)
    more_lost = rollout.play(more, policy, cfg).outcome != kernel.Outcome.BLUE_WIN
    hard.refresh(policy, more, cfg, capacity=int(lost.sum()))
    np.testing.assert_array_equal(hard.pool, np.concatenate([probe[lost], more[more_lost]])[-int(lost.sum()):])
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
    small = dict(total_steps=2048, num_games=16, hidden=(16,), learning_starts=256, batch_size=32,
                 exploration_steps=1024, eval_every=1024, validation_size=20, validation_grid=False,
                 hard_starts=0.5, hard_probe=64, hard_pool=30)
    a = dqn.train(dqn.Args(seed=2, **small))
    b = dqn.train(dqn.Args(seed=2, **small))
    assert [r["hard_pool"] for r in a["log"]] == [r["hard_pool"] for r in b["log"]]
    assert all(0 <= r["hard_pool"] <= 30 and 0 <= r["probe_lost"] <= 64 for r in a["log"])
    assert a["log"][0]["probe_lost"] > 0
    for x, y in zip(a["final_network"].parameters(), b["final_network"].parameters()):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    for field, value in (("hard_starts", 1.5), ("hard_probe", 0), ("hard_pool", 0), ("hard_scale", -0.1),
                         ("hard_keep", -1)):
        with pytest.raises(ValueError, match=f"{field}={value!r}" if field != "hard_starts" else "hard_starts"):
            dqn.train(dqn.Args(**dict(small, **{field: value})))


def test_failure_replay_keeps_a_fixed_failure_for_hard_keep_refreshes():
    from gs_marl.policies import PurePursuit
    cfg = make_config("reference")
    probe = dqn.starts(np.random.default_rng(0), 400, cfg, 0.5)
    loser, winner = PurePursuit(config=cfg), dqn.GreedyPolicy(dqn.QNetwork("signed", (8,)))
    lost = rollout.play(probe, loser, cfg).outcome != kernel.Outcome.BLUE_WIN
    won_later = rollout.play(probe[lost], winner, cfg).outcome == kernel.Outcome.BLUE_WIN
    assert 0 < won_later.sum() < lost.sum()
    with pytest.raises(ValueError, match="hard_keep must be >= 0, got -1"):
        dqn.HardStarts(0.01, np.random.default_rng(1), keep=-1)
    hard = dqn.HardStarts(0.01, np.random.default_rng(1), keep=2)
    hard.refresh(loser, probe, cfg, capacity=10_000)
    np.testing.assert_array_equal(hard.pool, probe[lost])  # the probe's won starts are not kept
    for _ in range(2):  # won at two refreshes on end: still kept, with keep=2
        hard.refresh(winner, probe[:0], cfg, capacity=10_000)
        np.testing.assert_array_equal(hard.pool, probe[lost])
    np.testing.assert_array_equal(hard.wins, np.where(won_later, 2, 0))
    hard.refresh(loser, probe[:0], cfg, capacity=10_000)  # lost again: the count starts over
    np.testing.assert_array_equal(hard.wins, 0)
    for _ in range(3):  # won at three on end: dropped
        hard.refresh(winner, probe[:0], cfg, capacity=10_000)
    np.testing.assert_array_equal(hard.pool, probe[lost][~won_later])
    # keep=0 is the pool of the current failures alone
    now = dqn.HardStarts(0.01, np.random.default_rng(1))
    now.refresh(loser, probe, cfg, capacity=10_000)
    now.refresh(winner, probe[:0], cfg, capacity=10_000)
    np.testing.assert_array_equal(now.pool, probe[lost][~won_later])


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
    buffer.add(np.zeros((8, 3), np.float32), np.zeros(8, np.int64), np.zeros(8, np.float32),
               np.zeros((8, 3), np.float32), np.zeros(8, np.float32))
    np.testing.assert_array_equal(marks.slots(buffer), [5])
    marks.add(np.arange(100, 110))  # more than the ring holds: the latest 4 are kept
    np.testing.assert_array_equal(np.sort(marks.ever), [106, 107, 108, 109])


def test_hard_batch_draws_from_replayed_games_and_is_checked_by_name():
    small = dict(total_steps=2048, num_games=16, hidden=(16,), learning_starts=256, batch_size=32,
                 exploration_steps=1024, eval_every=512, validation_size=20, validation_grid=False,
                 hard_starts=0.5, hard_probe=64, hard_pool=30)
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
    assert any(not torch.equal(x, y) for x, y in zip(plain["final_network"].parameters(),
                                                     again["final_network"].parameters()))
    for bad, match in ((dict(hard_batch=1.0), "hard_batch must be in \\[0, 1\\), got 1.0"),
                       (dict(hard_batch=0.1, prioritized=True), "prioritized=True"),
                       (dict(hard_batch=0.1, hard_marks=0), "hard_marks=0")):
        with pytest.raises(ValueError, match=match):
            dqn.train(dqn.Args(**dict(small, **bad)))
    # without failure replay there are no replayed games: hard_batch (on by default) is inert
    off = [dqn.train(dqn.Args(seed=2, **dict(small, hard_starts=0.0, hard_batch=b)))["final_network"]
           for b in (0.0, 0.25)]
    for x, y in zip(off[0].parameters(), off[1].parameters()):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
