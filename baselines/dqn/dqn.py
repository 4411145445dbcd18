"""DQN for blue against the greedy shooter, in one file (CleanRL's ``dqn.py`` is the model).

Reading order: the hyperparameters (:class:`Args`, one line of help each; the defaults are
the best recipe measured, :func:`paper_args` is the paper's setup), the features and the
Q-network, the replay buffer with n-step returns, the epsilon schedule, the loss and the
soft target update, evaluation, and :func:`train`, the loop, top to bottom.

What this trainer uses that the paper's did not:

* the vectorised kernel: ``num_games`` engagements advance together through
  ``gs_marl.kernel.step_actions_inplace`` (red plays the greedy shooter inside the kernel),
  and finished games are restarted from ``gs_marl.suites.training_starts`` here;
* batched evaluation: a whole suite is one ``gs_marl.rollout.play`` call;
* failure replay (:class:`HardStarts`): at each evaluation the evaluated network plays a probe
  of fresh training starts, and a share of the training restarts replays the ones it lost;
* model selection on a *validation* suite, ``suites.fair(validation_size, validation_seed)``;
  the canonical 80 cases are the test, scored at every evaluation for the log and never
  used to choose a checkpoint (the paper's protocol, testing every 25k steps on the 80
  cases and stopping at the first 80/80, selects on the test; ``stop_at_test`` reproduces it).

Rewards, at the end only: 1 when blue wins, ``loss_reward`` (-0.5; the paper's is 0) when red
wins; evaluation counts wins alone. A draw (the time limit) is a truncation: the observation
holds no clock, so its value is bootstrapped.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from gs_marl import kernel, rollout, suites
from gs_marl.config import EngagementConfig, make_config


# ===================================================================== hyperparameters
@dataclass
class Args:
    seed: int = 0
    """seed of numpy, torch and the training starts"""
    preset: str = "reference"
    """engagement preset to train on (gs_marl.config.PRESETS)"""
    total_steps: int = 700_000
    """stop after this many env transitions (all games together)"""
    budget_seconds: float = 0.0
    """stop after this many wall-clock seconds (0: no time limit)"""
    num_games: int = 64
    """engagements stepped together by the vectorised kernel"""
    features: str = "signed"
    """network input: 'raw' (x, y, th), 'cartesian' (x, y, cos th, sin th), 'polar' (+ range, both aim errors), 'signed' (+ red's bearing with the tie-break)"""
    hidden: tuple[int, ...] = (128, 128, 128)
    """hidden layer widths of the Q-network (ReLU)"""
    dueling: bool = False
    """dueling head: Q = V + A - mean(A)"""
    learning_rate: float = 1e-3
    """Adam learning rate at the start"""
    lr_final_fraction: float = 0.1
    """learning rate decays linearly to this fraction of the start ..."""
    lr_decay_steps: int = 300_000
    """... over this many env transitions, then stays there"""
    weight_decay: float = 0.0
    """L2 weight decay of Adam (the paper: 1e-5)"""
    loss_reward: float = -0.5
    """blue's training reward when red wins (the paper: 0; the zero-sum scheme of the spec: -1); below 0, a sure win is worth more than a faster, riskier one"""
    step_reward: float = 0.0
    """training only: added to blue's reward at every step (below 0: a price on each step, on top of the discount's)"""
    gamma: float = 0.9
    """discount factor; with a terminal-only reward, Q(s, a) ~ gamma ** (steps to win - 1)"""
    n_step: int = 3
    """n-step returns"""
    double_q: bool = True
    """double DQN target: the online net picks the next action, the target net values it"""
    loss: str = "huber"
    """TD loss: 'huber' (smooth L1) or 'mse'"""
    advantage_alpha: float = 0.0
    """advantage learning (Bellemare et al. 2016): subtract alpha * (max_b Q'(s, b) - Q'(s, a)) from the target, widening the action gap"""
    munchausen_alpha: float = 0.0
    """Munchausen DQN (Vieillard et al. 2020) if > 0: add alpha * clip(tau * log pi'(a|s), munchausen_clip, 0) to the target and bootstrap the soft value of pi' = softmax(Q' / tau) (replaces double DQN)"""
    munchausen_tau: float = 0.01
    """Munchausen DQN: softmax temperature of the target policy pi' (Q-values here are at most 1)"""
    munchausen_clip: float = -1.0
    """Munchausen DQN: lower clip of the scaled log-policy bonus"""
    value_bins: int = 0
    """if > 0, learn Q by classification (HL-Gauss, Farebrother et al. 2024): a softmax over this many bins per action on [value_min, value_max], trained by cross-entropy against the TD target smeared by a Gaussian; Q is its mean"""
    value_min: float = -0.6
    """HL-Gauss: the lowest bin centre (a loss is loss_reward)"""
    value_max: float = 1.1
    """HL-Gauss: the highest bin centre (a win is 1)"""
    value_sigma: float = 0.75
    """HL-Gauss: the Gaussian's std in bin widths"""
    fourier_features: int = 0
    """if > 0, add sin and cos of this many random projections of the input features (Fourier features, Tancik et al. 2020; against the MLP's bias to smooth functions, Yang et al. 2022)"""
    fourier_scale: float = 1.0
    """Fourier features: std of the random projection's entries (higher: sharper functions; 1 was the best of 1, 3 and 10)"""
    return_bound: bool = False
    """each replayed target is at least the transition's own discounted return to the end of its game (a Monte-Carlo lower bound on Q*, exact because the games are deterministic: "lower-bound" or optimality-tightening targets); training games without jitter only"""
    ensemble: int = 1
    """if > 1, this many independently initialised Q-networks trained on the same batches; acting, evaluation and the shipped policy use the mean of their Q-values, and each member's double-DQN target values the ensemble's greedy next action with that member's own target net"""
    symmetric: bool = False
    """a mirror-equivariant Q-network: Q(s, a) is the mean of the MLP's value at s and at s's mirror image with the turn swapped, so mirror-image states get mirror-image values and a mirror-symmetric start ties its two turns, to float32 round-off (use with mirror=false and half the batch)"""
    buffer_size: int = 1_000_000
    """replay capacity in transitions (each env step stores two with the mirror: 1M holds the last 500k steps)"""
    batch_size: int = 512
    """minibatch size of one update"""
    train_frequency: int = 8
    """one gradient update per this many env transitions"""
    learning_starts: int = 5_000
    """transitions collected before the first update"""
    prioritized: bool = False
    """prioritised replay (Schaul et al. 2016, proportional): sample transitions in proportion to (|TD error| + per_eps) ** per_alpha, new ones at the highest priority seen"""
    per_alpha: float = 0.6
    """prioritised replay: how strongly the TD error skews sampling (0: uniform)"""
    per_beta: float = 0.4
    """prioritised replay: importance-sampling exponent at the start, raised linearly to 1 ..."""
    per_beta_steps: int = 300_000
    """... over this many env transitions"""
    per_eps: float = 1e-3
    """prioritised replay: added to |TD error| so that no transition's priority is 0"""
    axis_starts: float = 0.0
    """share of training starts put exactly on red's axis, the canonical suite's form (red's heading uniform, blue dead ahead or dead astern at U(0.3, 1.0) m, blue's heading uniform); 0: the paper's starts only"""
    hard_starts: float = 0.1
    """failure replay: share of training restarts drawn from the starts the evaluated network did not win at the last evaluation; 0: off"""
    hard_probe: int = 2048
    """failure replay: training starts (half of them on red's axis) played greedily at each evaluation to find losses"""
    hard_pool: int = 4096
    """failure replay: at most this many lost starts are kept (the latest)"""
    hard_keep: int = 0
    """failure replay: refreshes a kept start stays in the pool while the evaluated network wins it, so a failure just fixed is still replayed (0: dropped at the first win)"""
    hard_scale: float = 0.005
    """failure replay: std of the random relative change of the range when a kept start is replayed (the line of sight stays)"""
    hard_symmetric: float = 0.0
    """failure replay: share of the probe's axis starts with blue's heading along red's axis (toward or away), the mirror-symmetric lines where only the tie-break picks red's side; 0: none"""
    hard_batch: float = 0.2
    """failure replay: share of each batch drawn from the transitions of replayed games still held in replay (the last hard_marks of them); 0: uniform batches; no effect with hard_starts=0"""
    hard_marks: int = 50_000
    """hard_batch: how many of the latest transitions of replayed games (mirror images included) it draws from"""
    jitter_position: float = 0.0
    """training only: std (m) of a Gaussian jitter of blue's position before each step, so that knife-edge lines (a win by a millimetre) are worth less than safe ones"""
    jitter_heading: float = 0.0
    """training only: std (rad) of the same jitter of blue's heading"""
    margin_angle: float = 0.0
    """training only: the games are judged with blue's targeting half-angle narrowed and red's widened by this (rad), so a training win is a win by that margin"""
    margin_range: float = 0.0
    """training only: the same margin on the targeting range (m): blue's shorter, red's longer"""
    mirror: bool = True
    """also store each transition's mirror image (y -> -y, heading -> -heading, turn k -> 4 - k): the game is symmetric but for red's tie-break at an exact reversal"""
    tau: float = 0.01
    """soft target update rate per gradient update (1.0 with target_sync_every > 1: hard copy)"""
    target_sync_every: int = 1
    """gradient updates between target updates"""
    start_epsilon: float = 1.0
    """epsilon-greedy exploration at the start"""
    end_epsilon: float = 0.02
    """... decays linearly to this"""
    exploration_steps: int = 30_000
    """... over this many env transitions"""
    eval_ema: float = 0.001
    """if > 0, evaluate and ship a Polyak average of the online weights with this rate per update"""
    eval_every: int = 8_192
    """env transitions between evaluations"""
    validation_size: int = 500
    """cases of the validation suite suites.fair(validation_size, validation_seed) (selection)"""
    validation_seed: int = 20_240
    """seed of the validation suite; never the seed of a suite reported as a test"""
    validation_grid: bool = True
    """add to the validation suite the 64 canonical-form starts at the distances 0.55..0.85 (none a test case)"""
    stop_at_test: bool = False
    """the paper's protocol: stop at the first evaluation scoring 80/80 on the canonical suite"""
    torch_threads: int = 1
    """torch.set_num_threads"""


def paper_args(**overrides) -> Args:
    """The paper's DQN (spec, "Known facts"): 3 -> 64 x4 ReLU -> 10 on the raw observation,
    Adam 1e-4 with L2 1e-5, gamma 0.99, batch 32, hard target sync every 1000 updates,
    epsilon 1 -> 0.02 over 100k steps, replay from 10k, one game, one update per step,
    1-step targets, no double DQN, a suite test every 25k steps, stop at 80/80.
    Replay capacity: 1e5 (the paper's Table 2; the companion code has 1e4). The loss is not
    stated in the facts; Huber is DQN's usual one."""
    base = dict(
        num_games=1, features="raw", hidden=(64, 64, 64, 64), dueling=False,
        learning_rate=1e-4, lr_final_fraction=1.0, weight_decay=1e-5, loss_reward=0.0,
        step_reward=0.0, gamma=0.99, n_step=1,
        double_q=False, loss="huber", buffer_size=100_000, batch_size=32, train_frequency=1,
        learning_starts=10_000, tau=1.0, target_sync_every=1000, start_epsilon=1.0,
        end_epsilon=0.02, exploration_steps=100_000, eval_ema=0.0, eval_every=25_000,
        mirror=False, symmetric=False, return_bound=False, ensemble=1, hard_starts=0.0, hard_batch=0.0,
        stop_at_test=True)
    base.update(overrides)
    return Args(**base)


# ===================================================================== network
FEATURE_SIZES = {"raw": 3, "cartesian": 4, "polar": 9, "signed": 10, "aims": 11}
#: float32 stand-in for the kernel's reversal tolerance (float32 resolves about 2.4e-7 rad at pi).
SIGNED_BEARING_TOLERANCE = 1e-6
# The reflection y -> -y acts on each feature by a sign: x, cos th, the range and the cosines
# keep theirs; y, sin th, the sines and red's signed bearing flip. On the signed bearing that
# includes the tie-break: dead astern with red turning clockwise (-1) reflects to dead astern
# with red turning counter-clockwise (+1), the limit of the bearings just inside +pi.
MIRROR_SIGNS = {"cartesian": (1, -1, 1, -1), "polar": (1, -1, 1, -1, 1, 1, -1, 1, -1),
                "signed": (1, -1, 1, -1, 1, 1, -1, 1, -1, -1)}


def features(obs: torch.Tensor, kind: str) -> torch.Tensor:
    """Transforms of the paper-form observation (x, y, th) only: no clock, no extra state.

    'polar' adds what the firing test reads: the range, red's aim error at blue (the bearing
    of blue in red's frame) and blue's aim error at red, each as cos and sin.
    """
    x, y, th = obs[:, 0], obs[:, 1], obs[:, 2]
    if kind == "raw":
        return obs
    cart = [x, y, torch.cos(th), torch.sin(th)]
    if kind == "cartesian":
        return torch.stack(cart, 1)
    if kind not in ("polar", "signed", "aims"):
        raise ValueError(f"features must be one of {sorted(FEATURE_SIZES)}, got {kind!r}")
    r = torch.sqrt(x * x + y * y)
    red_aim = torch.atan2(y, x)
    blue_aim = th - torch.atan2(-y, -x)
    polar = [r, torch.cos(red_aim), torch.sin(red_aim), torch.cos(blue_aim), torch.sin(blue_aim)]
    if kind in ("signed", "aims"):
        # Red's bearing itself, in [-pi, pi) as red's pursuit turn reads it: a bearing at +pi
        # (blue dead astern) counts as -pi (the kernel's reversal tie-break), so red turns
        # clockwise there. cos/sin are continuous across the tail; this is not, which lets the
        # network tell the side red will turn to on the line where the dynamics jump.
        signed = torch.where(red_aim > math.pi - SIGNED_BEARING_TOLERANCE, red_aim - 2 * math.pi, red_aim)
        polar.append(signed / math.pi)
    if kind == "aims":
        # Blue's aim error itself, wrapped to (-pi, pi]: the firing test reads |angle| < half_angle,
        # a few degrees, where cos is flat and the sign of sin alone says nothing of the margin.
        polar.append(torch.atan2(torch.sin(blue_aim), torch.cos(blue_aim)) / math.pi)
    return torch.stack(cart + polar, 1)


class QNetwork(nn.Module):
    """Observation (N, 3) -> Q-values (N, 10) through an MLP on :func:`features`."""

    def __init__(self, kind: str = "polar", hidden=(128, 128, 128), dueling: bool = False,
                 n_actions: int = 10, value_bins: int = 0, value_min: float = -0.6,
                 value_max: float = 1.1, fourier_features: int = 0, fourier_scale: float = 1.0,
                 symmetric: bool = False):
        super().__init__()
        self.kind, self.hidden, self.dueling = kind, tuple(hidden), dueling
        self.symmetric = symmetric
        if symmetric and (kind not in MIRROR_SIGNS or value_bins):
            raise ValueError(f"symmetric needs features in {sorted(MIRROR_SIGNS)} and no value_bins, "
                             f"got features={kind!r}, value_bins={value_bins!r}")
        self.fourier_features, self.fourier_scale = fourier_features, fourier_scale
        self.n_actions, self.value_bins = n_actions, value_bins
        self.value_min, self.value_max = value_min, value_max
        if value_bins and (dueling or value_bins < 2 or not value_min < value_max):
            raise ValueError(f"value_bins needs >= 2 bins, value_min < value_max and no dueling head, "
                             f"got {value_bins!r} bins on [{value_min!r}, {value_max!r}], dueling={dueling!r}")
        layers, width = [], FEATURE_SIZES[kind]
        if fourier_features:
            # a fixed draw (its own generator), kept in the state dict: the same in every run
            g = torch.Generator().manual_seed(0)
            self.register_buffer("projection", fourier_scale * torch.randn(width, fourier_features, generator=g))
            width += 2 * fourier_features
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU(inplace=True)]  # in place: one tensor less per layer
            width = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(width, n_actions * max(value_bins, 1))
        self.value = nn.Linear(width, 1) if dueling else None
        if value_bins:
            self.register_buffer("support", torch.linspace(value_min, value_max, value_bins))
        if symmetric:
            self.register_buffer("mirror_signs", torch.tensor(MIRROR_SIGNS[kind], dtype=torch.float32))
            self.register_buffer("mirror_actions", torch.from_numpy(mirror_actions(np.arange(n_actions))))

    def inputs(self, obs: torch.Tensor) -> torch.Tensor:
        """The body's input: :func:`features`, and their Fourier features if any."""
        return self._lift(features(obs, self.kind))

    def _lift(self, f: torch.Tensor) -> torch.Tensor:
        """Features -> the body's input: with their Fourier features, if any."""
        if self.fourier_features:
            p = f @ self.projection
            f = torch.cat([f, torch.sin(p), torch.cos(p)], 1)
        return f

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        """HL-Gauss only: the value logits, (N, n_actions, value_bins)."""
        return self.head(self.body(self.inputs(obs))).view(-1, self.n_actions, self.value_bins)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values (N, n_actions). ``symmetric``: the mean of the MLP's values of the state and
        of its mirror image, the latter's turns swapped back (k -> 4 - k), so that
        ``Q(mirror s, mirror a) == Q(s, a)`` exactly (group averaging over the reflection)."""
        if self.value_bins:
            return (self.logits(obs).softmax(-1) * self.support).sum(-1)
        return self.from_features(features(obs, self.kind))

    def from_features(self, f: torch.Tensor) -> torch.Tensor:
        """Q-values from ``features(obs, self.kind)``: what :meth:`forward` does after the
        features, so that one computation of them serves two networks (:func:`td_loss`)."""
        if self.value_bins:
            raise ValueError("a network with value_bins computes its Q-values from its logits")
        n = len(f)
        if self.symmetric:
            f = torch.cat([f, f * self.mirror_signs])  # the features once, and their reflection
        z = self.body(self._lift(f))
        q = self.head(z)
        if self.value is not None:
            q = self.value(z) + q - q.mean(1, keepdim=True)
        if self.symmetric:
            q = 0.5 * (q[:n] + q[n:, self.mirror_actions])
        return q

    def spec(self) -> dict:
        out = {"kind": self.kind, "hidden": list(self.hidden), "dueling": self.dueling}
        if self.value_bins:
            out.update(value_bins=self.value_bins, value_min=self.value_min, value_max=self.value_max)
        if self.fourier_features:
            out.update(fourier_features=self.fourier_features, fourier_scale=self.fourier_scale)
        if self.symmetric:
            out.update(symmetric=True)
        return out


class QEnsemble(nn.Module):
    """K independently initialised :class:`QNetwork` members; Q-values (N, n_actions) are the
    mean of theirs, so the greedy action is the ensemble's (Anschel et al. 2017 average
    *snapshots* of one network; these are independent networks, as in an ensemble of DQNs).
    :func:`td_loss` trains each member on the same batch."""

    def __init__(self, k: int, **member):
        super().__init__()
        self.members = nn.ModuleList(QNetwork(**member) for _ in range(k))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(obs) for m in self.members]).mean(0)

    def spec(self) -> dict:
        return {"ensemble": len(self.members), "member": self.members[0].spec()}


def make_q_network(ensemble: int = 1, **member) -> nn.Module:
    """A :class:`QNetwork`, or a :class:`QEnsemble` of ``ensemble`` of them if that is > 1."""
    if not (isinstance(ensemble, int) and ensemble >= 1):
        raise ValueError(f"ensemble must be an int >= 1, got {ensemble!r}")
    return QEnsemble(ensemble, **member) if ensemble > 1 else QNetwork(**member)


def hl_gauss_probs(target: torch.Tensor, support: torch.Tensor, sigma_bins: float) -> torch.Tensor:
    """HL-Gauss targets: the mass of N(target, (sigma_bins * bin width)^2) over each bin
    (edges halfway between the centres ``support``, the outer ones open), summing to 1."""
    width = float(support[1] - support[0])
    inner = (support[:-1] + support[1:]) / 2
    cdf = torch.special.ndtr((inner[None, :] - target[:, None]) / (sigma_bins * width))
    zeros, ones = torch.zeros_like(target)[:, None], torch.ones_like(target)[:, None]
    cdf = torch.cat([zeros, cdf, ones], 1)
    return cdf[:, 1:] - cdf[:, :-1]


class GreedyPolicy:
    """The common policy protocol over a Q-network: ``act(obs[N, 3]) -> argmax_a Q`` (int64)."""

    side = "blue"

    def __init__(self, q_network: QNetwork):
        self.q_network = q_network.eval()

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, 3))
        return self.q_network(o).argmax(1).numpy().astype(np.int64)

    def reset(self) -> None:
        pass


def save_checkpoint(path, q_network: QNetwork, **extra) -> None:
    torch.save({"spec": q_network.spec(), "state_dict": q_network.state_dict(), **extra}, path)


def load_q_network(path) -> QNetwork:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    spec = ckpt["spec"]
    net = make_q_network(spec["ensemble"], **spec["member"]) if "ensemble" in spec else QNetwork(**spec)
    net.load_state_dict(ckpt["state_dict"])
    return net.eval()


# ===================================================================== replay buffer
class ReplayBuffer:
    """Uniform replay of n-step transitions ``(obs, action, return, next_obs, discount)``.

    ``discount`` is ``gamma ** k`` for a return over k steps that bootstraps from
    ``next_obs``, and 0 where the game ended in a win or a loss within those k steps.
    With ``bounds``, each slot also holds a lower bound on its target (-inf until
    :meth:`set_bounds` writes one), and a batch has it as a sixth tensor.
    """

    def __init__(self, capacity: int, obs_dim: int = 3, bounds: bool = False):
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.returns = np.zeros(capacity, np.float32)
        self.discounts = np.zeros(capacity, np.float32)
        self.bounds = np.full(capacity, -np.inf, np.float32) if bounds else None
        self.pos = 0
        self.size = 0
        self.added = 0  # transitions ever added: slot pos holds the added-th

    def add(self, obs, actions, returns, next_obs, discounts) -> np.ndarray:
        """Store the transitions; return the ever-added index of each (see :meth:`set_bounds`)."""
        k = len(actions)
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx], self.actions[idx], self.returns[idx] = obs, actions, returns
        self.next_obs[idx], self.discounts[idx] = next_obs, discounts
        if self.bounds is not None:
            self.bounds[idx] = -np.inf
        self.pos = (self.pos + k) % self.capacity
        self.size = min(self.size + k, self.capacity)
        self.added += k
        return self.added - k + np.arange(k)

    def held(self, added: np.ndarray) -> np.ndarray:
        """Which of the transitions with ever-added indices ``added`` are still held (not
        overwritten since); slot ``added % capacity`` holds those."""
        return added >= self.added - self.size

    def set_bounds(self, added: np.ndarray, bounds: np.ndarray) -> None:
        """Set the bounds of the transitions with ever-added indices ``added`` that are still
        held (those overwritten since are skipped)."""
        held = self.held(added)
        self.bounds[added[held] % self.capacity] = bounds[held]

    def sample(self, batch_size: int, rng: np.random.Generator, marked: np.ndarray | None = None,
               marked_count: int = 0):
        """A uniform batch; with ``marked`` slots (``MarkedTransitions.slots``), its last
        ``marked_count`` rows are drawn from those instead, once there are that many."""
        k = marked_count if marked is not None and marked.size >= marked_count else 0
        idx = rng.integers(0, self.size, batch_size - k)
        if k:
            idx = np.concatenate([idx, marked[rng.integers(0, marked.size, k)]])
        return self.batch(idx)

    def batch(self, idx: np.ndarray):
        """The transitions in slots ``idx`` as tensors (obs, action, return, next obs, discount
        [, bound])."""
        out = (torch.from_numpy(self.obs[idx]), torch.from_numpy(self.actions[idx]),
               torch.from_numpy(self.returns[idx]), torch.from_numpy(self.next_obs[idx]),
               torch.from_numpy(self.discounts[idx]))
        return out if self.bounds is None else out + (torch.from_numpy(self.bounds[idx]),)


class PrioritizedReplayBuffer(ReplayBuffer):
    """:class:`ReplayBuffer` with proportional prioritisation (Schaul et al. 2016).

    A sum tree over the slots (``tree[1]`` the total, node ``i``'s children ``2i`` and
    ``2i + 1``, the leaves from ``leaf0``) holds each transition's priority
    ``(|TD error| + eps) ** alpha``; a batch is drawn stratified, one uniform point in each of
    ``batch_size`` equal slices of the total, and found by descending the tree. New
    transitions enter at the highest priority seen so far, so each is replayed soon.
    """

    def __init__(self, capacity: int, alpha: float = 0.6, eps: float = 1e-3, obs_dim: int = 3,
                 bounds: bool = False):
        super().__init__(capacity, obs_dim, bounds)
        self.alpha, self.eps = alpha, eps
        self.leaf0 = 1 << max(1, (capacity - 1).bit_length())
        self.tree = np.zeros(2 * self.leaf0, np.float64)
        self.max_priority = 1.0

    def _set(self, idx: np.ndarray, priority: np.ndarray) -> None:
        node = np.asarray(idx) + self.leaf0
        self.tree[node] = priority
        while node[0] > 1:
            node = node // 2  # duplicates write the same sum
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]

    def add(self, obs, actions, returns, next_obs, discounts) -> np.ndarray:
        added = super().add(obs, actions, returns, next_obs, discounts)
        if added.size:
            self._set(added % self.capacity, np.full(added.size, self.max_priority))
        return added

    def sample(self, batch_size: int, rng: np.random.Generator, beta: float = 1.0):
        """A batch, its slots, and its importance-sampling weights ``(N P(i)) ** -beta``
        divided by their largest."""
        total = self.tree[1]
        u = (np.arange(batch_size) + rng.random(batch_size)) * (total / batch_size)
        node = np.ones(batch_size, np.int64)
        while node[0] < self.leaf0:
            left = self.tree[2 * node]
            right = u >= left
            u = np.where(right, u - left, u)
            node = 2 * node + right
        idx = np.minimum(node - self.leaf0, self.size - 1)  # float round-off at the very end
        prob = self.tree[idx + self.leaf0] / total
        weights = (self.size * prob) ** -beta
        weights = (weights / weights.max()).astype(np.float32)
        return self.batch(idx), idx, torch.from_numpy(weights)

    def update(self, idx: np.ndarray, td_errors: np.ndarray) -> None:
        """Set the priorities of the slots ``idx`` from their new TD errors."""
        priority = (np.abs(td_errors) + self.eps) ** self.alpha
        self.max_priority = max(self.max_priority, float(priority.max()))
        self._set(idx, priority)


class NStepCollector:
    """Turns the games' one-step transitions into n-step ones, game by game.

    Holds each game's last ``n`` (obs, action, reward). A running game with n of them emits
    its oldest as an n-step transition bootstrapping from the new observation; a finished game
    emits all it holds, each with the rest of its rewards, and starts empty. After each push,
    ``games`` and ``first_steps`` say, per emitted transition, its game and the step of that
    game's episode (0-based) it starts at; ``episode_steps`` counts each game's steps so far.
    """

    def __init__(self, num_games: int, n: int, gamma: float):
        self.n, self.gamma = n, gamma
        self.obs = np.zeros((num_games, n, 3), np.float32)
        self.actions = np.zeros((num_games, n), np.int64)
        self.rewards = np.zeros((num_games, n), np.float32)
        self.length = np.zeros(num_games, np.int64)
        self.episode_steps = np.zeros(num_games, np.int64)
        self.weights = gamma ** np.arange(n, dtype=np.float32)
        self.games = self.first_steps = np.zeros(0, np.int64)

    def push(self, obs, actions, rewards, next_obs, terminated, truncated):
        """Append one step of every game; return the n-step transitions now complete."""
        for a in (self.obs, self.actions, self.rewards):
            a[:, :-1] = a[:, 1:]
        self.obs[:, -1], self.actions[:, -1], self.rewards[:, -1] = obs, actions, rewards
        self.length = np.minimum(self.length + 1, self.n)
        self.episode_steps += 1
        done = terminated | truncated
        full = np.flatnonzero((self.length == self.n) & ~done)
        out = [(self.obs[full, 0], self.actions[full, 0], self.rewards[full] @ self.weights,
                next_obs[full], np.full(full.size, self.gamma ** self.n, np.float32))]
        games, first_steps = [full], [self.episode_steps[full] - self.n]
        for g in np.flatnonzero(done):
            held = np.arange(self.n - self.length[g], self.n)
            for i in held.tolist():
                k = self.n - i
                ret = self.rewards[g, i:] @ self.weights[:k]
                disc = 0.0 if terminated[g] else self.gamma ** k
                out.append((self.obs[g, i][None], self.actions[g, i][None], np.array([ret]),
                            next_obs[g][None], np.array([disc], np.float32)))
            games.append(np.full(held.size, g))
            first_steps.append(self.episode_steps[g] - self.n + held)
            self.length[g] = 0
            self.episode_steps[g] = 0
        self.games, self.first_steps = np.concatenate(games), np.concatenate(first_steps)
        return tuple(np.concatenate(parts) for parts in zip(*out))


class ReturnBounds:
    """Monte-Carlo lower bounds on Q* for replayed transitions, written when their game ends.

    The games are deterministic (red is scripted), so a game that ends at its T-th step with
    a win or a loss worth r gives the transition from its step i (0-based) the bound
    ``r * gamma ** (T - 1 - i)``: the return of the actions actually played, which the best
    play from there can only beat. A draw (the time limit) gives none.
    """

    def __init__(self, gamma: float):
        self.gamma = gamma
        self.added = self.games = self.steps = np.zeros(0, np.int64)

    def record(self, added: np.ndarray, games: np.ndarray, steps: np.ndarray) -> None:
        """Transitions just stored (ever-added indices) and their game and starting step."""
        self.added = np.concatenate([self.added, added])
        self.games = np.concatenate([self.games, games])
        self.steps = np.concatenate([self.steps, steps])

    def finish(self, buffer: ReplayBuffer, done: np.ndarray, lengths: np.ndarray,
               rewards: np.ndarray, terminated: np.ndarray) -> None:
        """Games ``done`` (a mask) ended at step ``lengths`` with ``rewards``: write the
        bounds of their transitions and forget them."""
        if not done.any():
            return
        hit = done[self.games]
        g, i = self.games[hit], self.steps[hit]
        bound = np.where(terminated[g], rewards[g] * self.gamma ** (lengths[g] - 1 - i), -np.inf)
        buffer.set_bounds(self.added[hit], bound.astype(np.float32))
        self.added, self.games, self.steps = self.added[~hit], self.games[~hit], self.steps[~hit]


def starts(rng: np.random.Generator, n: int, config: EngagementConfig, axis_share: float = 0.0,
           symmetric_share: float = 0.0) -> np.ndarray:
    """``n`` training starts: the paper's (:func:`gs_marl.suites.training_starts`), of which a
    share ``axis_share`` is replaced by starts with blue exactly on red's axis, ahead or astern;
    of those, a share ``symmetric_share`` has blue's heading along the axis too (toward red or
    away, evenly), so that the start is its own mirror image but for red's tie-break.

    On red's tail the pursuit turn jumps (the reversal tie-break), and the paper's Gaussian
    starts never land on that line; the canonical suite's cases 41-80 all start on it.
    """
    out = suites.training_starts(rng, n, config)
    if axis_share > 0:
        axis = np.flatnonzero(rng.random(n) < axis_share)
        k = axis.size
        red_heading = rng.uniform(0, 2 * math.pi, k)
        d = rng.uniform(0.3, 1.0, k) * np.where(rng.random(k) < 0.5, 1.0, -1.0)
        blue_heading = rng.uniform(0, 2 * math.pi, k)
        if symmetric_share > 0:  # drawn only then: a run without it keeps its draws
            along = rng.random(k) < symmetric_share
            flip = np.where(rng.random(k) < 0.5, 0.0, math.pi)
            blue_heading = np.where(along, np.mod(red_heading + flip, 2 * math.pi), blue_heading)
        out[axis] = np.column_stack([d * np.cos(red_heading), d * np.sin(red_heading),
                                     blue_heading, np.zeros(k), np.zeros(k), red_heading])
    return out


class MarkedTransitions:
    """The ever-added replay indices of some transitions (the latest ``capacity``): those of
    failure replay's games, from which ``hard_batch`` draws a share of each batch."""

    def __init__(self, capacity: int):
        self.ever = np.zeros(capacity, np.int64)
        self.pos = self.size = 0

    def add(self, added: np.ndarray) -> None:
        added = added[-len(self.ever):]
        idx = (self.pos + np.arange(added.size)) % len(self.ever)
        self.ever[idx] = added
        self.pos = (self.pos + added.size) % len(self.ever)
        self.size = min(self.size + added.size, len(self.ever))

    def slots(self, buffer: ReplayBuffer) -> np.ndarray:
        """The buffer slots of the marked transitions the buffer still holds."""
        ever = self.ever[:self.size]
        return ever[buffer.held(ever)] % buffer.capacity


class HardStarts:
    """Failure replay: the training starts the evaluated network lost when probed, replayed as
    training starts (as in prioritised level replay, Jiang et al. 2021, with failure as the
    score). At each evaluation the kept starts are played again and those won at ``keep`` + 1
    refreshes on end are dropped, so with ``keep`` = 0 the pool holds the current failures, and
    with more it also holds the failures fixed in the last ``keep`` refreshes. A replayed start
    has blue's range from red scaled by ``1 + N(0, scale)``, along the line of sight, so a start
    on red's axis stays on it. The probes are drawn with :func:`starts`; the canonical suite is
    never among them."""

    def __init__(self, scale: float, rng: np.random.Generator, keep: int = 0):
        if keep < 0:
            raise ValueError(f"hard_keep must be >= 0, got {keep!r} (hard_keep={keep!r})")
        self.scale, self.rng, self.keep = scale, rng, keep
        self.pool = np.zeros((0, 6))
        self.wins = np.zeros(0, dtype=np.int64)  # refreshes on end each kept start was won

    def __len__(self) -> int:
        return len(self.pool)

    def refresh(self, policy, probe: np.ndarray, config: EngagementConfig, capacity: int) -> int:
        """Play the kept starts and the ``probe`` with ``policy``; keep those it does not win (at
        most ``capacity``, the latest); return how many of the probe it did not win."""
        states = np.concatenate([self.pool, probe])
        lost = rollout.play(states, policy, config).outcome != kernel.Outcome.BLUE_WIN
        wins = np.concatenate([np.where(lost[:len(self.pool)], 0, self.wins + 1),
                               np.where(lost[len(self.pool):], 0, self.keep + 1)])
        kept = wins <= self.keep  # the probe's won starts were never lost: never kept
        self.pool, self.wins = states[kept][-capacity:], wins[kept][-capacity:]
        return int(lost[len(states) - len(probe):].sum())

    def draw(self, k: int) -> np.ndarray:
        out = self.pool[self.rng.integers(0, len(self.pool), k)].copy()
        rel = out[:, 0:2] - out[:, 3:5]
        out[:, 0:2] = out[:, 3:5] + rel * (1.0 + self.rng.normal(0.0, self.scale, (k, 1)))
        return out


def off_the_tail(obs: np.ndarray) -> np.ndarray:
    """Rows whose blue is not dead astern of red (bearing within SIGNED_BEARING_TOLERANCE of
    +-pi): there the reversal tie-break makes red turn clockwise on both sides, so the mirror
    image of a transition would not be a transition of the game."""
    return np.abs(np.arctan2(obs[:, 1], obs[:, 0])) < math.pi - SIGNED_BEARING_TOLERANCE


def mirror_obs(obs: np.ndarray) -> np.ndarray:
    """The reflection y -> -y of paper-form observations: (x, y, th) -> (x, -y, -th mod 2 pi)."""
    out = obs.copy()
    out[:, 1] = -obs[:, 1]
    out[:, 2] = np.mod(-obs[:, 2], 2 * np.pi)
    return out


def mirror_actions(actions: np.ndarray) -> np.ndarray:
    """Blue's action under the reflection: the same speed, the opposite turn (k -> 4 - k)."""
    return (actions // 5) * 5 + 4 - actions % 5


def training_margin_configs(config: EngagementConfig, angle: float, distance: float):
    """``(blue's, red's)`` configurations whose firing tests judge training games with a
    margin: blue fires only with ``half_angle - angle`` and ``range - distance``, red
    already with ``half_angle + angle`` and ``range + distance``; ``None`` if both are 0.

    A line that wins under them wins under the true rules, no later: at each earlier step red
    could not fire even with the wider sector, and at the last blue can fire with the narrower.
    """
    for name, value in (("margin_angle", angle), ("margin_range", distance)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    if angle == 0 and distance == 0:
        return None
    half, reach = config.targeting_half_angle, config.targeting_range
    if not (angle < half and distance < reach):
        raise ValueError(f"margin_angle and margin_range must be below the targeting half-angle "
                         f"({half}) and range ({reach}), got {angle!r} and {distance!r}")
    blue = dataclasses.replace(config, targeting_half_angle=half - angle, targeting_range=reach - distance)
    red = dataclasses.replace(config, targeting_half_angle=min(half + angle, math.pi),
                              targeting_range=reach + distance)
    return blue, red


def blue_rewards(outcome: np.ndarray, loss_reward: float = 0.0, step_reward: float = 0.0) -> np.ndarray:
    """Blue's reward per game for the step that ended in the kernel's ``outcome``: 1 for a blue
    win, ``loss_reward`` for a red win (0: the paper's scheme; -1: zero-sum), 0 otherwise, plus
    ``step_reward`` at every step, the last included."""
    won = outcome == kernel.Outcome.BLUE_WIN
    return (np.where(outcome == kernel.Outcome.RED_WIN, loss_reward, won) + step_reward).astype(np.float32)


# ===================================================================== schedules, loss, target
def linear_schedule(start: float, end: float, duration: int, t: int) -> float:
    """``start`` at t = 0, linearly to ``end`` at t = duration, then ``end``."""
    if duration <= 0:
        return end
    return start + (end - start) * min(t / duration, 1.0)


def td_loss(q_network, target_network, batch, double_q: bool = True, loss: str = "huber",
            advantage_alpha: float = 0.0, weights: torch.Tensor | None = None,
            return_errors: bool = False, munchausen: tuple[float, float, float] | None = None,
            value_sigma: float = 0.75, next_actions: torch.Tensor | None = None):
    """TD loss of a batch of n-step transitions; the target is ``R + discount * Q'(s', a')``
    with ``a'`` from the online net (double DQN) or the target net, less
    ``advantage_alpha * (max_b Q'(s, b) - Q'(s, a))`` (advantage learning) if that is > 0.

    ``munchausen = (alpha, tau, clip)`` makes it Munchausen DQN's target instead:
    ``R + alpha * clip(tau * log pi'(a|s), clip, 0) + discount * sum_b pi'(b|s') (Q'(s', b)
    - tau * log pi'(b|s'))`` with ``pi' = softmax(Q' / tau)`` of the target net (for an
    n-step return the bonus is the first action's only).

    A network with ``value_bins`` (HL-Gauss) is trained by the cross-entropy of its bins for
    ``a`` against :func:`hl_gauss_probs` of the target (``value_sigma`` bin widths), not by
    ``loss``.

    A sixth tensor in ``batch`` is a lower bound on each target (:class:`ReturnBounds`): the
    target is the larger of the two.

    ``weights`` (prioritised replay's importance weights) weight each transition's loss in
    the mean; with ``return_errors`` the TD errors ``target - Q(s, a)`` come back too.

    A :class:`QEnsemble` is trained member by member on the whole batch, each against its own
    target net, with ``a'`` the ensemble's choice (its mean online values with double DQN, its
    mean target values without): the members all value the one policy that acts. The loss is
    the members' mean, the errors too. ``next_actions`` (N,) imposes ``a'`` on a single net."""
    obs, actions, returns, next_obs, discounts = batch[:5]
    if isinstance(q_network, QEnsemble):
        shared = None  # Munchausen's target uses no next action
        if munchausen is None:
            with torch.no_grad():
                shared = (q_network if double_q else target_network)(next_obs).argmax(1)
        parts = [td_loss(m, t, batch, double_q, loss, advantage_alpha, weights, True, munchausen,
                         value_sigma, next_actions=shared)
                 for m, t in zip(q_network.members, target_network.members)]
        value = torch.stack([v for v, _ in parts]).mean()
        if return_errors:
            return value, torch.stack([e for _, e in parts]).mean(0)
        return value
    # Two QNetworks on the same features share them: those of obs and next_obs in one call
    # (bitwise those computed apart when the batch is a multiple of 64 rows), next_obs's for
    # the online and the target net alike.
    shared = all(isinstance(m, QNetwork) and not m.value_bins and m.kind == q_network.kind
                 for m in (q_network, target_network))
    if shared:
        both = features(torch.cat([obs, next_obs]), q_network.kind)
        f_obs, f_next = both[:len(obs)], both[len(obs):]

    def here(net):  # Q(obs), Q(next_obs) of either network
        return net.from_features(f_obs) if shared else net(obs)

    def there(net):
        return net.from_features(f_next) if shared else net(next_obs)

    with torch.no_grad():
        next_q_target = there(target_network)
        # the target net's values here: for Munchausen's log-policy and advantage learning's gap
        q_target_here = here(target_network) if munchausen is not None or advantage_alpha > 0 else None
        if munchausen is not None:
            m_alpha, m_tau, m_clip = munchausen
            log_pi_next = F.log_softmax(next_q_target / m_tau, 1)
            soft_value = (log_pi_next.exp() * (next_q_target - m_tau * log_pi_next)).sum(1)
            log_pi = F.log_softmax(q_target_here / m_tau, 1).gather(1, actions[:, None]).squeeze(1)
            bonus = m_alpha * torch.clamp(m_tau * log_pi, min=m_clip, max=0.0)
            target = returns + bonus + discounts * soft_value
        else:
            if next_actions is not None:
                next_a = next_actions[:, None]
            elif double_q:
                next_a = there(q_network).argmax(1, keepdim=True)
            else:
                next_a = next_q_target.argmax(1, keepdim=True)
            target = returns + discounts * next_q_target.gather(1, next_a).squeeze(1)
        if advantage_alpha > 0:
            gap = q_target_here.max(1).values - q_target_here.gather(1, actions[:, None]).squeeze(1)
            target = target - advantage_alpha * gap
        if len(batch) > 5:  # a lower bound on the target (ReturnBounds)
            target = torch.maximum(target, batch[5])
    if getattr(q_network, "value_bins", 0):
        logits = q_network.logits(obs)[torch.arange(len(actions)), actions]
        support = q_network.support
        probs = hl_gauss_probs(target.clamp(float(support[0]), float(support[-1])), support, value_sigma)
        each = -(probs * F.log_softmax(logits, -1)).sum(1)
        q = (logits.softmax(-1) * support).sum(1)
    else:
        q = here(q_network).gather(1, actions[:, None]).squeeze(1)
        if loss == "huber":
            each = F.smooth_l1_loss(q, target, reduction="none")
        elif loss == "mse":
            each = F.mse_loss(q, target, reduction="none")
        else:
            raise ValueError(f"loss must be 'huber' or 'mse', got {loss!r}")
    value = each.mean() if weights is None else (each * weights).mean()
    if return_errors:
        return value, (target - q).detach()
    return value


def make_optimizer(q_network: nn.Module, args: Args) -> torch.optim.Adam:
    """Adam on the online network; ``foreach``: torch's multi-tensor implementation, the same
    arithmetic as its per-tensor loop in fewer, larger calls."""
    return torch.optim.Adam(q_network.parameters(), lr=args.learning_rate,
                            weight_decay=args.weight_decay, foreach=True)


@torch.no_grad()
def soft_update(target, source, tau: float) -> None:
    """Polyak averaging: ``target <- tau * source + (1 - tau) * target`` (tau = 1: a copy).

    ``target`` and ``source`` are modules, or lists of their parameters (a training loop
    lists them once: walking a module's parameters costs more than this update's arithmetic).
    The same two operations per tensor as a loop of ``mul_`` and ``add_``, applied by torch's
    multi-tensor kernels."""
    t = target if isinstance(target, list) else list(target.parameters())
    s = source if isinstance(source, list) else list(source.parameters())
    if len(t) != len(s):
        raise ValueError(f"soft_update needs as many target as source tensors, got {len(t)} and {len(s)}")
    torch._foreach_mul_(t, 1.0 - tau)
    torch._foreach_add_(t, s, alpha=tau)


# ===================================================================== evaluation
def evaluate(q_network: QNetwork, starts: np.ndarray, config: EngagementConfig) -> dict:
    """Greedy play of a suite (one batched rollout): wins, win rate, mean steps of the wins."""
    out = rollout.play(starts, GreedyPolicy(q_network), config)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return {"wins": int(win.sum()), "cases": int(win.size), "win_rate": float(win.mean()),
            "mean_steps": float(out.steps[win].mean()) if win.any() else float("nan"),
            "lost": " ".join(str(i + 1) for i in np.flatnonzero(~win))}


def validation_suite(args: Args, config: EngagementConfig) -> np.ndarray:
    """The starts models are selected on: ``suites.fair(validation_size, validation_seed)``
    and, with ``validation_grid``, the canonical suite's form (red at the origin heading 0 or
    pi, blue at (d, 0) heading k*pi/4) at the distances between the test's, 0.55 to 0.85.

    The grid matters: the test has blue exactly dead astern of red (cases 41-80), where red's
    pursuit turn switches side, and random starts never land there exactly.
    """
    starts = [suites.to_states(suites.fair(args.validation_size, args.validation_seed, config=config))]
    if args.validation_grid:
        grid = suites.to_states(suites.canonical(distances=(0.55, 0.65, 0.75, 0.85)))
        blue_fires, red_fires = kernel.can_fire(grid, config)
        starts.append(grid[~(blue_fires | red_fires)])
    return np.concatenate(starts)


def selection_key(result: dict) -> tuple:
    """Better validation result first by win rate, then by fewer steps to win."""
    steps = result["mean_steps"]
    return (result["win_rate"], -(steps if math.isfinite(steps) else 1e9))


def warm_up(args: Args, config: EngagementConfig) -> float:
    """Pay the process's one-off costs before the training clock starts; return their seconds.

    Building the first ``torch.optim.Adam`` imports ``torch._dynamo`` and sympy lazily (about
    4 s once per process on these machines); :func:`train` builds its optimiser before the
    clock starts, so that was never counted. This makes a first optimiser step and loads the
    kernel's rollout loops from numba's cache before the clock too (about 0.02 s). Nothing here
    touches the seeded RNGs.
    """
    start = time.perf_counter()
    scratch = nn.Parameter(torch.zeros(1))
    optimizer = torch.optim.Adam([scratch], lr=args.learning_rate, foreach=True)
    scratch.sum().backward()
    optimizer.step()
    rollout.play(suites.to_states(suites.canonical())[:1], _FixedAction(), config)
    return time.perf_counter() - start


class _FixedAction:
    side = "blue"

    def act(self, obs):
        return np.full(len(obs), 7, np.int64)

    def reset(self):
        pass


# ===================================================================== training loop
def train(args: Args, on_progress: Callable[[int, dict | None], None] | None = None,
          checkpoint_path=None, snapshot_dir=None) -> dict:
    """Train from ``args``; return ``{"log": [eval rows], "best": row, "best_network": net}``.

    ``on_progress(steps, eval_row_or_None)`` is called after every batch of transitions.
    The best network is the one with the best validation result (:func:`selection_key`);
    ``checkpoint_path``, if given, is rewritten each time it improves. ``snapshot_dir``, if
    given, keeps the evaluated network of every evaluation there, as ``step_<steps>.pt``.
    """
    torch.set_num_threads(args.torch_threads)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    cfg = make_config(args.preset)
    test_starts = suites.to_states(suites.canonical())
    validation_starts = validation_suite(args, cfg)

    if not (math.isfinite(args.munchausen_alpha) and args.munchausen_alpha >= 0):
        raise ValueError(f"munchausen_alpha must be finite and >= 0, got {args.munchausen_alpha!r}")
    if args.munchausen_alpha > 0 and not args.munchausen_tau > 0:
        raise ValueError(f"munchausen_tau must be > 0, got {args.munchausen_tau!r}")
    if args.value_bins and not (math.isfinite(args.value_sigma) and args.value_sigma > 0):
        raise ValueError(f"value_sigma must be finite and > 0, got {args.value_sigma!r}")
    if args.fourier_features < 0:
        raise ValueError(f"fourier_features must be >= 0, got {args.fourier_features!r}")
    if not math.isfinite(args.step_reward):
        raise ValueError(f"step_reward must be finite, got {args.step_reward!r}")
    if args.return_bound and args.step_reward != 0:
        raise ValueError("return_bound takes the reward at the end only: it cannot be used with "
                         f"step_reward={args.step_reward!r}")
    if not 0.0 <= args.hard_starts <= 1.0:
        raise ValueError(f"hard_starts must be in [0, 1], got {args.hard_starts!r}")
    if not 0.0 <= args.hard_symmetric <= 1.0:
        raise ValueError(f"hard_symmetric must be in [0, 1], got {args.hard_symmetric!r}")
    if args.hard_starts > 0 and (args.hard_probe < 1 or args.hard_pool < 1 or not args.hard_scale >= 0):
        raise ValueError(f"failure replay needs hard_probe >= 1, hard_pool >= 1 and hard_scale >= 0, got "
                         f"hard_probe={args.hard_probe!r}, hard_pool={args.hard_pool!r}, hard_scale={args.hard_scale!r}")
    if not 0.0 <= args.hard_batch < 1.0:
        raise ValueError(f"hard_batch must be in [0, 1), got {args.hard_batch!r}")
    if args.hard_batch > 0 and args.hard_starts > 0 and (args.prioritized or args.hard_marks < 1):
        raise ValueError("hard_batch draws from failure replay's games into a uniform replay: it needs "
                         f"prioritized off and hard_marks >= 1 (or hard_batch=0), got hard_batch={args.hard_batch!r}, "
                         f"prioritized={args.prioritized!r}, hard_marks={args.hard_marks!r}")
    if args.return_bound and (args.jitter_position > 0 or args.jitter_heading > 0):
        raise ValueError("return_bound needs deterministic training games: it cannot be used with "
                         f"jitter_position={args.jitter_position!r}, jitter_heading={args.jitter_heading!r}")
    munchausen = ((args.munchausen_alpha, args.munchausen_tau, args.munchausen_clip)
                  if args.munchausen_alpha > 0 else None)
    q_network = make_q_network(args.ensemble, kind=args.features, hidden=args.hidden,
                               dueling=args.dueling, value_bins=args.value_bins,
                               value_min=args.value_min, value_max=args.value_max,
                               fourier_features=args.fourier_features,
                               fourier_scale=args.fourier_scale, symmetric=args.symmetric)
    target_network = copy.deepcopy(q_network)
    eval_network = copy.deepcopy(q_network) if args.eval_ema > 0 else q_network
    optimizer = make_optimizer(q_network, args)
    online_params = list(q_network.parameters())
    target_params = list(target_network.parameters())
    eval_params = list(eval_network.parameters())
    if args.prioritized:
        buffer = PrioritizedReplayBuffer(args.buffer_size, args.per_alpha, args.per_eps,
                                         bounds=args.return_bound)
    else:
        buffer = ReplayBuffer(args.buffer_size, bounds=args.return_bound)
    collector = NStepCollector(args.num_games, args.n_step, args.gamma)
    bounds = ReturnBounds(args.gamma) if args.return_bound else None

    # The games: world states, step counters and outcomes, advanced in place by the kernel.
    n = args.num_games
    state = np.ascontiguousarray(starts(rng, n, cfg, args.axis_starts))
    t = np.zeros(n, np.int64)
    outcome = np.zeros(n, np.int8)
    blue_obs, red_obs = kernel.observe(state)
    margin_configs = training_margin_configs(cfg, args.margin_angle, args.margin_range)
    # failure replay draws from its own generator: the other draws are those of a run without it
    hard = (HardStarts(args.hard_scale, np.random.default_rng([args.seed, 1]), args.hard_keep)
            if args.hard_starts > 0 else None)
    marks = MarkedTransitions(args.hard_marks) if args.hard_batch > 0 and hard is not None else None
    replaying = np.zeros(n, bool)  # which games started from failure replay's pool
    hard_k = int(round(args.hard_batch * args.batch_size))

    if snapshot_dir is not None:
        snapshot_dir = Path(snapshot_dir)
        snapshot_dir.mkdir(parents=True, exist_ok=True)
    warm_up_seconds = warm_up(args, cfg)

    log, best, best_network = [], None, copy.deepcopy(eval_network)
    steps = updates = episodes = wins = 0
    recent = []  # outcomes of recent training episodes (1 = blue win)
    update_debt = 0.0
    last_loss = float("nan")
    start = time.perf_counter()
    cpu_start = time.process_time()
    next_eval = args.eval_every
    while steps < args.total_steps:
        # --- act: epsilon-greedy over all games with one forward pass
        epsilon = linear_schedule(args.start_epsilon, args.end_epsilon, args.exploration_steps, steps)
        with torch.no_grad():
            actions = q_network(torch.from_numpy(blue_obs.astype(np.float32))).argmax(1).numpy()
        explore = rng.random(n) < epsilon
        actions = np.where(explore, rng.integers(0, 10, n), actions).astype(np.int64)
        obs = blue_obs.copy()
        if args.jitter_position > 0 or args.jitter_heading > 0:
            # the recorded obs is the unjittered one: the jitter acts as noise in the transition
            state[:, 0:2] += rng.normal(0.0, args.jitter_position, (n, 2))
            state[:, 2] = np.mod(state[:, 2] + rng.normal(0.0, args.jitter_heading, n), 2 * math.pi)

        # --- step every game through the kernel (red: greedy shooter)
        kernel.step_actions_inplace(state, t, outcome, actions, cfg, blue_obs=blue_obs, red_obs=red_obs)
        if margin_configs is not None:
            # every game was running before this step: re-judge the new poses with the margin
            blue_fires, _ = kernel.can_fire(state, margin_configs[0])
            _, red_fires = kernel.can_fire(state, margin_configs[1])
            outcome[:] = kernel.outcomes(blue_fires, red_fires, t, cfg)
        terminated = (outcome == kernel.Outcome.BLUE_WIN) | (outcome == kernel.Outcome.RED_WIN)
        truncated = outcome == kernel.Outcome.DRAW
        won = outcome == kernel.Outcome.BLUE_WIN
        rewards = blue_rewards(outcome, args.loss_reward, args.step_reward)
        batch = collector.push(obs, actions, rewards, blue_obs, terminated, truncated)
        added = buffer.add(*batch)
        if bounds is not None:
            bounds.record(added, collector.games, collector.first_steps)
        if marks is not None:
            marks.add(added[replaying[collector.games]])
        if args.mirror:
            keep = off_the_tail(batch[0])
            o, a, ret, o2, disc = (x[keep] for x in batch)
            added = buffer.add(mirror_obs(o), mirror_actions(a), ret, mirror_obs(o2), disc)
            if bounds is not None:
                bounds.record(added, collector.games[keep], collector.first_steps[keep])
            if marks is not None:
                marks.add(added[replaying[collector.games[keep]]])
        if bounds is not None:
            bounds.finish(buffer, terminated | truncated, t, rewards, terminated)
        steps += n

        # --- autoreset finished games from the paper's training distribution
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            episodes += done.size
            wins += int(won[done].sum())
            recent = (recent + won[done].astype(float).tolist())[-500:]
            state[done] = starts(rng, done.size, cfg, args.axis_starts)
            replaying[done] = False
            if hard is not None and len(hard):
                replay = done[hard.rng.random(done.size) < args.hard_starts]
                state[replay] = hard.draw(replay.size)
                replaying[replay] = True
            t[done] = 0
            outcome[done] = 0
            blue_obs, red_obs = kernel.observe(state)

        # --- learn: one update per train_frequency transitions
        if steps >= args.learning_starts:
            update_debt += n / args.train_frequency
            lr = args.learning_rate * linear_schedule(1.0, args.lr_final_fraction, args.lr_decay_steps, steps)
            for group in optimizer.param_groups:
                group["lr"] = lr
            hard_slots = marks.slots(buffer) if marks is not None else None
            while update_debt >= 1.0:
                update_debt -= 1.0
                if args.prioritized:
                    beta = linear_schedule(args.per_beta, 1.0, args.per_beta_steps, steps)
                    sample, slots, weights = buffer.sample(args.batch_size, rng, beta)
                    loss, errors = td_loss(q_network, target_network, sample, args.double_q,
                                           args.loss, args.advantage_alpha, weights, True,
                                           munchausen=munchausen, value_sigma=args.value_sigma)
                    buffer.update(slots, errors.numpy())
                else:
                    loss = td_loss(q_network, target_network,
                                   buffer.sample(args.batch_size, rng, hard_slots, hard_k),
                                   args.double_q, args.loss, args.advantage_alpha,
                                   munchausen=munchausen, value_sigma=args.value_sigma)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                updates += 1
                if updates % args.target_sync_every == 0:
                    soft_update(target_params, online_params, args.tau)
                if args.eval_ema > 0:
                    soft_update(eval_params, online_params, args.eval_ema)
                last_loss = loss.item()

        # --- evaluate: validation (selection) and the canonical suite (test, logged only)
        row = None
        elapsed = time.perf_counter() - start
        out_of_time = args.budget_seconds > 0 and elapsed >= args.budget_seconds
        if steps >= next_eval or steps >= args.total_steps or out_of_time:
            next_eval += args.eval_every
            val = evaluate(eval_network, validation_starts, cfg)
            test = evaluate(eval_network, test_starts, cfg)
            row = {"steps": steps, "seconds": time.perf_counter() - start,
                   "cpu_seconds": time.process_time() - cpu_start, "updates": updates,
                   "episodes": episodes, "epsilon": epsilon, "loss": last_loss,
                   "train_win_rate": float(np.mean(recent)) if recent else float("nan"),
                   "val_win_rate": val["win_rate"], "val_mean_steps": val["mean_steps"],
                   "test_wins": test["wins"], "test_win_rate": test["win_rate"],
                   "test_mean_steps": test["mean_steps"], "test_lost": test["lost"]}
            if hard is not None:
                new_lost = hard.refresh(GreedyPolicy(eval_network), starts(hard.rng, args.hard_probe, cfg, 0.5, args.hard_symmetric),
                                        cfg, args.hard_pool)
                row.update(probe_lost=new_lost, hard_pool=len(hard))
            if snapshot_dir is not None:
                save_checkpoint(snapshot_dir / f"step_{steps:07d}.pt", eval_network, eval=row)
            val_key = selection_key(val)
            row["selected"] = best is None or val_key > best["_key"]
            if row["selected"]:
                best = dict(row, _key=val_key)
                best_network = copy.deepcopy(eval_network)
                if checkpoint_path is not None:
                    save_checkpoint(checkpoint_path, best_network, args=dataclasses.asdict(args),
                                    eval=row)
            log.append(row)
        if on_progress is not None:
            on_progress(steps, row)
        if out_of_time or (args.stop_at_test and row is not None and row["test_win_rate"] == 1.0):
            break
    best = {k: v for k, v in (best or {}).items() if k != "_key"}
    return {"log": log, "best": best, "best_network": best_network, "final_network": eval_network,
            "warm_up_seconds": warm_up_seconds}
