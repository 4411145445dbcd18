"""DQN for blue against the greedy shooter, in one file (CleanRL's ``dqn.py`` is the model).

Top to bottom: the hyperparameters (:class:`Args`, one line of help each; the defaults are the
best recipe measured) and the named recipes (:data:`RECIPES`), the Q-network (``model.py``,
shared with ``policy.py``), the replay buffer with n-step returns and mirror images, failure
replay, the epsilon schedule, the loss and the soft target update, evaluation and selection,
and :func:`train`, the loop. Beyond the paper's DQN: ``num_games`` engagements step together
through the kernel (red plays the greedy shooter inside it); each transition is also stored
mirrored (y -> -y); failure replay (:class:`HardStarts`) restarts a share of the games from
starts the evaluated network lost; the checkpoint is selected on a validation suite, and the
canonical 80 cases (the test) are scored for the log only (``stop_at_test`` is the paper's
protocol, which stops at the first 80/80 test). Rewards at the end only: 1 for a blue win,
``loss_reward`` for a red win; a draw (the time limit) is a truncation and bootstraps.

Run as ``gs-marl train dqn --seed 0`` or ``python baselines/dqn/dqn.py --seed 0`` (the options
of ``train.py``).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from gs_marl import import_file, kernel, rollout, suites, training
from gs_marl.config import EngagementConfig, make_config
from gs_marl.policies import as_policy

model = import_file(Path(__file__).resolve().parent / "model.py")  # the network, shared with policy.py
GreedyPolicy, QNetwork, features, load_q_network, save_checkpoint = (
    model.GreedyPolicy,
    model.QNetwork,
    model.features,
    model.load_q_network,
    model.save_checkpoint,
)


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
    """network input (model.features): 'raw' (x, y, th), 'signed' (+ cos/sin th, range, both aim errors, red's bearing with the tie-break)"""
    hidden: tuple[int, ...] = (128, 128, 128)
    """hidden layer widths of the Q-network (ReLU)"""
    learning_rate: float = 1e-3
    """Adam learning rate at the start"""
    lr_final_fraction: float = 0.1
    """learning rate decays linearly to this fraction of the start ..."""
    lr_decay_steps: int = 300_000
    """... over this many env transitions, then stays there"""
    weight_decay: float = 0.0
    """L2 weight decay of Adam (the paper: 1e-5)"""
    loss_reward: float = -0.5
    """blue's training reward when red wins (the paper: 0); below 0, a sure win is worth more than a faster, riskier one"""
    gamma: float = 0.9
    """discount factor; with a terminal-only reward, Q(s, a) ~ gamma ** (steps to win - 1)"""
    n_step: int = 3
    """n-step returns"""
    double_q: bool = True
    """double DQN target: the online net picks the next action, the target net values it"""
    buffer_size: int = 1_000_000
    """replay capacity in transitions (each env step stores two with the mirror: 1M holds the last 500k steps)"""
    batch_size: int = 512
    """minibatch size of one update"""
    train_frequency: int = 8
    """one gradient update per this many env transitions"""
    learning_starts: int = 5_000
    """transitions collected before the first update"""
    hard_starts: float = 0.1
    """failure replay: share of training restarts drawn from the starts the evaluated network did not win at the last evaluation; 0: off"""
    hard_probe: int = 2048
    """failure replay: training starts (half of them on red's axis) played greedily at each evaluation to find losses"""
    hard_pool: int = 4096
    """failure replay: at most this many lost starts are kept (the latest)"""
    hard_scale: float = 0.005
    """failure replay: std of the random relative change of the range when a kept start is replayed (the line of sight stays)"""
    hard_batch: float = 0.2
    """failure replay: share of each batch drawn from the transitions of replayed games still held in replay; 0: uniform batches; no effect with hard_starts=0"""
    hard_marks: int = 50_000
    """hard_batch: how many of the latest transitions of replayed games (mirror images included) it draws from"""
    jitter_position: float = 0.0
    """training only: std (m) of a Gaussian jitter of blue's position before each step, so that knife-edge lines (a win by a millimetre) are worth less than safe ones"""
    jitter_heading: float = 0.0
    """training only: std (rad) of the same jitter of blue's heading"""
    mirror: bool = True
    """also store each transition's mirror image: the game is symmetric but for red's tie-break at an exact reversal"""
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
    stop_at_test: bool = False
    """the paper's protocol: stop at the first evaluation scoring 80/80 on the canonical suite"""
    torch_threads: int = 1
    """torch.set_num_threads"""


#: The paper's DQN (docs/rules.md, "The paper's DQN"): 3 -> 64 x4 ReLU -> 10 on the raw
#: observation, Adam 1e-4 with L2 1e-5, gamma 0.99, batch 32, a hard target copy every 1000
#: updates, epsilon 1 -> 0.02 over 100k steps, replay from 10k, one game, one update per step,
#: 1-step targets, no double DQN, a suite test every 25k steps, stop at 80/80. Replay capacity
#: 1e5 (the paper's Table 2; the companion code has 1e4). The loss is not stated; Huber is
#: DQN's usual one. None of this trainer's additions (mirror images, failure replay, average).
PAPER_DQN = dict(
    num_games=1,
    features="raw",
    hidden=(64, 64, 64, 64),
    learning_rate=1e-4,
    lr_final_fraction=1.0,
    weight_decay=1e-5,
    loss_reward=0.0,
    gamma=0.99,
    n_step=1,
    double_q=False,
    buffer_size=100_000,
    batch_size=32,
    train_frequency=1,
    learning_starts=10_000,
    tau=1.0,
    target_sync_every=1000,
    start_epsilon=1.0,
    end_epsilon=0.02,
    exploration_steps=100_000,
    eval_ema=0.0,
    eval_every=25_000,
    mirror=False,
    hard_starts=0.0,
    hard_batch=0.0,
    stop_at_test=True,
)

#: Named recipes, each a set of ``Args`` overrides, and the engagement preset it is for (None:
#: any). ``dqn`` and ``dqn_paper`` are the runs that made ``baselines/dqn/weights.pt`` and
#: ``baselines/dqn_paper/weights.pt`` (seed 0): the defaults of their time, a 200k replay, 0 for
#: a loss and no failure replay; ``dqn`` adds the training-only jitter of blue's pose.
RECIPES: dict[str, tuple[dict, str | None]] = {
    "default": ({}, None),
    "paper": (PAPER_DQN, None),
    "dqn": (
        dict(
            total_steps=491_520,
            buffer_size=200_000,
            loss_reward=0.0,
            hard_starts=0.0,
            jitter_position=0.003,
            jitter_heading=0.01,
        ),
        "reference",
    ),
    "dqn_paper": (dict(total_steps=491_520, buffer_size=200_000, loss_reward=0.0, hard_starts=0.0), "paper"),
}


def recipe_args(name: str = "default", **overrides) -> Args:
    """The :class:`Args` of recipe ``name`` with ``overrides`` on top; ValueError if the recipe
    is for another preset than ``overrides["preset"]``."""
    if name not in RECIPES:
        raise ValueError(f"recipe must be one of {sorted(RECIPES)}, got {name!r}")
    fields, preset = RECIPES[name]
    if preset is not None and overrides.get("preset", Args.preset) != preset:
        raise ValueError(
            f"recipe {name!r} trains on preset {preset!r} (the weights it made), "
            f"got preset {overrides.get('preset', Args.preset)!r}: give --preset {preset}"
        )
    return Args(**{**fields, **overrides})


def paper_args(**overrides) -> Args:
    """The paper's DQN (:data:`PAPER_DQN`) with ``overrides`` on top."""
    return recipe_args("paper", **overrides)


# ===================================================================== replay buffer
class ReplayBuffer:
    """Uniform replay of n-step transitions ``(obs, action, return, next_obs, discount)``.

    ``discount`` is ``gamma ** k`` for a return over k steps that bootstraps from
    ``next_obs``, and 0 where the game ended in a win or a loss within those k steps.
    """

    def __init__(self, capacity: int, obs_dim: int = 3):
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.returns = np.zeros(capacity, np.float32)
        self.discounts = np.zeros(capacity, np.float32)
        self.pos = 0
        self.size = 0
        self.added = 0  # transitions ever added: slot pos holds the added-th

    def add(self, obs, actions, returns, next_obs, discounts) -> np.ndarray:
        """Store the transitions; return the ever-added index of each (see :meth:`held`)."""
        k = len(actions)
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx], self.actions[idx], self.returns[idx] = obs, actions, returns
        self.next_obs[idx], self.discounts[idx] = next_obs, discounts
        self.pos = (self.pos + k) % self.capacity
        self.size = min(self.size + k, self.capacity)
        self.added += k
        return self.added - k + np.arange(k)

    def held(self, added: np.ndarray) -> np.ndarray:
        """Which of the transitions with ever-added indices ``added`` are still held (not
        overwritten since); slot ``added % capacity`` holds those."""
        return added >= self.added - self.size

    def sample(
        self,
        batch_size: int,
        rng: np.random.Generator,
        marked: np.ndarray | None = None,
        marked_count: int = 0,
    ):
        """A uniform batch; with ``marked`` slots (``MarkedTransitions.slots``), its last
        ``marked_count`` rows are drawn from those instead, once there are that many."""
        k = marked_count if marked is not None and marked.size >= marked_count else 0
        idx = rng.integers(0, self.size, batch_size - k)
        if k:
            idx = np.concatenate([idx, marked[rng.integers(0, marked.size, k)]])
        return self.batch(idx)

    def batch(self, idx: np.ndarray):
        """The transitions in slots ``idx`` as tensors (obs, action, return, next obs, discount)."""
        return (
            torch.from_numpy(self.obs[idx]),
            torch.from_numpy(self.actions[idx]),
            torch.from_numpy(self.returns[idx]),
            torch.from_numpy(self.next_obs[idx]),
            torch.from_numpy(self.discounts[idx]),
        )


class NStepCollector:
    """Turns the games' one-step transitions into n-step ones, game by game.

    Holds each game's last ``n`` (obs, action, reward). A running game with n of them emits
    its oldest as an n-step transition bootstrapping from the new observation; a finished game
    emits all it holds, each with the rest of its rewards, and starts empty. After each push,
    ``games`` says which game each emitted transition comes from.
    """

    def __init__(self, num_games: int, n: int, gamma: float):
        self.n, self.gamma = n, gamma
        self.obs = np.zeros((num_games, n, 3), np.float32)
        self.actions = np.zeros((num_games, n), np.int64)
        self.rewards = np.zeros((num_games, n), np.float32)
        self.length = np.zeros(num_games, np.int64)
        self.weights = gamma ** np.arange(n, dtype=np.float32)
        self.games = np.zeros(0, np.int64)

    def push(self, obs, actions, rewards, next_obs, terminated, truncated):
        """Append one step of every game; return the n-step transitions now complete."""
        for a in (self.obs, self.actions, self.rewards):
            a[:, :-1] = a[:, 1:]
        self.obs[:, -1], self.actions[:, -1], self.rewards[:, -1] = obs, actions, rewards
        self.length = np.minimum(self.length + 1, self.n)
        done = terminated | truncated
        full = np.flatnonzero((self.length == self.n) & ~done)
        out = [
            (
                self.obs[full, 0],
                self.actions[full, 0],
                self.rewards[full] @ self.weights,
                next_obs[full],
                np.full(full.size, self.gamma**self.n, np.float32),
            )
        ]
        games = [full]
        for g in np.flatnonzero(done):
            held = np.arange(self.n - self.length[g], self.n)
            for i in held.tolist():
                k = self.n - i
                ret = self.rewards[g, i:] @ self.weights[:k]
                disc = 0.0 if terminated[g] else self.gamma**k
                out.append(
                    (
                        self.obs[g, i][None],
                        self.actions[g, i][None],
                        np.array([ret]),
                        next_obs[g][None],
                        np.array([disc], np.float32),
                    )
                )
            games.append(np.full(held.size, g))
            self.length[g] = 0
        self.games = np.concatenate(games)
        return tuple(np.concatenate(parts) for parts in zip(*out))


def off_the_tail(obs: np.ndarray) -> np.ndarray:
    """Rows whose blue is not dead astern of red (bearing within SIGNED_BEARING_TOLERANCE of
    +-pi): there the reversal tie-break makes red turn clockwise on both sides, so the mirror
    image of a transition would not be a transition of the game."""
    return np.abs(np.arctan2(obs[:, 1], obs[:, 0])) < math.pi - model.SIGNED_BEARING_TOLERANCE


def mirror_obs(obs: np.ndarray) -> np.ndarray:
    """The reflection y -> -y of paper-form observations: (x, y, th) -> (x, -y, -th mod 2 pi)."""
    out = obs.copy()
    out[:, 1] = -obs[:, 1]
    out[:, 2] = np.mod(-obs[:, 2], 2 * np.pi)
    return out


def mirror_actions(actions: np.ndarray) -> np.ndarray:
    """Blue's action under the reflection: the same speed, the opposite turn (k -> 4 - k)."""
    return (actions // 5) * 5 + 4 - actions % 5


def blue_rewards(outcome: np.ndarray, loss_reward: float = 0.0) -> np.ndarray:
    """Blue's reward per game for the step that ended in the kernel's ``outcome``: 1 for a blue
    win, ``loss_reward`` for a red win (0: the paper's scheme), 0 otherwise."""
    won = outcome == kernel.Outcome.BLUE_WIN
    return np.where(outcome == kernel.Outcome.RED_WIN, loss_reward, won).astype(np.float32)


# ===================================================================== failure replay
def probe_starts(
    rng: np.random.Generator, n: int, config: EngagementConfig, axis_share: float = 0.5
) -> np.ndarray:
    """``n`` training starts (:func:`gs_marl.suites.training_starts`), of which a share
    ``axis_share`` is replaced by starts with blue exactly on red's axis, dead ahead or dead
    astern at U(0.3, 1.0) m, both headings uniform: the canonical suite's form.

    On red's tail the pursuit turn jumps (the reversal tie-break), and the paper's Gaussian
    starts never land on that line; the canonical suite's cases 41-80 all start on it.
    """
    out = suites.training_starts(rng, n, config)
    axis = np.flatnonzero(rng.random(n) < axis_share)
    k = axis.size
    red_heading = rng.uniform(0, 2 * math.pi, k)
    d = rng.uniform(0.3, 1.0, k) * np.where(rng.random(k) < 0.5, 1.0, -1.0)
    blue_heading = rng.uniform(0, 2 * math.pi, k)
    out[axis] = np.column_stack(
        [
            d * np.cos(red_heading),
            d * np.sin(red_heading),
            blue_heading,
            np.zeros(k),
            np.zeros(k),
            red_heading,
        ]
    )
    return out


class HardStarts:
    """Failure replay: the training starts the evaluated network lost when probed, replayed as
    training starts (as in prioritised level replay, Jiang et al. 2021, with failure as the
    score). At each evaluation the kept starts are played again with a fresh probe, and the
    pool becomes those not won. A replayed start has blue's range from red scaled by
    ``1 + N(0, scale)``, along the line of sight, so a start on red's axis stays on it. The
    probes are drawn with :func:`probe_starts`; the canonical suite is never among them."""

    def __init__(self, scale: float, rng: np.random.Generator):
        self.scale, self.rng = scale, rng
        self.pool = np.zeros((0, 6))

    def __len__(self) -> int:
        return len(self.pool)

    def refresh(self, policy, probe: np.ndarray, config: EngagementConfig, capacity: int) -> int:
        """Play the kept starts and the ``probe`` with ``policy``; keep those it does not win (at
        most ``capacity``, the latest); return how many of the probe it did not win."""
        states = np.concatenate([self.pool, probe])
        lost = rollout.play(states, policy, config).outcome != kernel.Outcome.BLUE_WIN
        self.pool = states[lost][-capacity:]
        return int(lost[len(states) - len(probe) :].sum())

    def draw(self, k: int) -> np.ndarray:
        out = self.pool[self.rng.integers(0, len(self.pool), k)].copy()
        rel = out[:, 0:2] - out[:, 3:5]
        out[:, 0:2] = out[:, 3:5] + rel * (1.0 + self.rng.normal(0.0, self.scale, (k, 1)))
        return out


class MarkedTransitions:
    """The ever-added replay indices of some transitions (the latest ``capacity``): those of
    failure replay's games, from which ``hard_batch`` draws a share of each batch."""

    def __init__(self, capacity: int):
        self.ever = np.zeros(capacity, np.int64)
        self.pos = self.size = 0

    def add(self, added: np.ndarray) -> None:
        added = added[-len(self.ever) :]
        idx = (self.pos + np.arange(added.size)) % len(self.ever)
        self.ever[idx] = added
        self.pos = (self.pos + added.size) % len(self.ever)
        self.size = min(self.size + added.size, len(self.ever))

    def slots(self, buffer: ReplayBuffer) -> np.ndarray:
        """The buffer slots of the marked transitions the buffer still holds."""
        ever = self.ever[: self.size]
        return ever[buffer.held(ever)] % buffer.capacity


# ===================================================================== schedules, loss, target
def linear_schedule(start: float, end: float, duration: int, t: int) -> float:
    """``start`` at t = 0, linearly to ``end`` at t = duration, then ``end``."""
    if duration <= 0:
        return end
    return start + (end - start) * min(t / duration, 1.0)


def td_loss(q_network: nn.Module, target_network: nn.Module, batch, double_q: bool = True):
    """Huber loss of a batch of n-step transitions against ``R + discount * Q'(s', a')``, with
    ``a'`` the online net's choice (double DQN) or the target net's."""
    obs, actions, returns, next_obs, discounts = batch
    # Two QNetworks on the same features share them: those of obs and next_obs in one call
    # (bitwise those computed apart when the batch is a multiple of 64 rows), next_obs's for
    # the online and the target net alike.
    shared = all(isinstance(m, QNetwork) and m.kind == q_network.kind for m in (q_network, target_network))
    if shared:
        both = features(torch.cat([obs, next_obs]), q_network.kind)
        f_obs, f_next = both[: len(obs)], both[len(obs) :]

    def here(net):  # Q(obs), Q(next_obs) of either network
        return net.from_features(f_obs) if shared else net(obs)

    def there(net):
        return net.from_features(f_next) if shared else net(next_obs)

    with torch.no_grad():
        next_q_target = there(target_network)
        next_a = (there(q_network) if double_q else next_q_target).argmax(1, keepdim=True)
        target = returns + discounts * next_q_target.gather(1, next_a).squeeze(1)
    q = here(q_network).gather(1, actions[:, None]).squeeze(1)
    return F.smooth_l1_loss(q, target, reduction="none").mean()


def make_optimizer(q_network: nn.Module, args: Args) -> torch.optim.Adam:
    """Adam on the online network; ``foreach``: torch's multi-tensor implementation, the same
    arithmetic as its per-tensor loop in fewer, larger calls."""
    return torch.optim.Adam(
        q_network.parameters(), lr=args.learning_rate, weight_decay=args.weight_decay, foreach=True
    )


@torch.no_grad()
def soft_update(target, source, tau: float) -> None:
    """Polyak averaging: ``target <- tau * source + (1 - tau) * target`` (tau = 1: a copy).

    ``target`` and ``source`` are modules, or lists of their parameters (the training loop
    lists them once: walking a module's parameters costs more than this update's arithmetic).
    The same two operations per tensor as a loop of ``mul_`` and ``add_``, applied by torch's
    multi-tensor kernels."""
    t = target if isinstance(target, list) else list(target.parameters())
    s = source if isinstance(source, list) else list(source.parameters())
    if len(t) != len(s):
        raise ValueError(f"soft_update needs as many target as source tensors, got {len(t)} and {len(s)}")
    torch._foreach_mul_(t, 1.0 - tau)
    torch._foreach_add_(t, s, alpha=tau)


# ===================================================================== evaluation, selection
def evaluate(q_network: nn.Module, starts: np.ndarray, config: EngagementConfig) -> dict:
    """Greedy play of a suite (one batched rollout): wins, win rate, mean steps of the wins."""
    out = rollout.play(starts, GreedyPolicy(q_network), config)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return {
        "wins": int(win.sum()),
        "cases": int(win.size),
        "win_rate": float(win.mean()),
        "mean_steps": float(out.steps[win].mean()) if win.any() else float("nan"),
        "lost": " ".join(str(i + 1) for i in np.flatnonzero(~win)),
    }


def validation_suite(args: Args, config: EngagementConfig) -> np.ndarray:
    """The starts models are selected on: ``suites.fair(validation_size, validation_seed)`` and
    the canonical suite's form at the distances between the test's (0.55 to 0.85), where a side
    cannot fire yet: the test has blue exactly dead astern of red (cases 41-80), where red's
    pursuit turn switches side, and random starts never land there exactly."""
    fair = suites.to_states(suites.fair(args.validation_size, args.validation_seed, config=config))
    grid = suites.to_states(suites.canonical(distances=(0.55, 0.65, 0.75, 0.85)))
    blue_fires, red_fires = kernel.can_fire(grid, config)
    return np.concatenate([fair, grid[~(blue_fires | red_fires)]])


def selection_key(result: dict) -> tuple:
    """Better validation result first by win rate, then by fewer steps to win."""
    steps = result["mean_steps"]
    return (result["win_rate"], -(steps if math.isfinite(steps) else 1e9))


def warm_up(args: Args, config: EngagementConfig) -> float:
    """Pay the process's one-off costs before the training clock starts; return their seconds:
    the first ``torch.optim.Adam`` imports ``torch._dynamo`` lazily (about 4 s), and numba's
    cached rollout loops load on the first play. Nothing here touches the seeded RNGs."""
    start = time.perf_counter()
    scratch = nn.Parameter(torch.zeros(1))
    optimizer = torch.optim.Adam([scratch], lr=args.learning_rate, foreach=True)
    scratch.sum().backward()
    optimizer.step()
    rollout.play(suites.to_states(suites.canonical())[:1], as_policy(lambda obs: 7, "blue"), config)
    return time.perf_counter() - start


def check_args(args: Args) -> None:
    """ValueError naming the field of a setting the loop cannot run."""
    if not 0.0 <= args.hard_starts <= 1.0:
        raise ValueError(f"hard_starts must be in [0, 1], got {args.hard_starts!r}")
    if args.hard_starts > 0 and (args.hard_probe < 1 or args.hard_pool < 1 or not args.hard_scale >= 0):
        raise ValueError(
            f"failure replay needs hard_probe >= 1, hard_pool >= 1 and hard_scale >= 0, got "
            f"hard_probe={args.hard_probe!r}, hard_pool={args.hard_pool!r}, hard_scale={args.hard_scale!r}"
        )
    if not 0.0 <= args.hard_batch < 1.0:
        raise ValueError(f"hard_batch must be in [0, 1), got {args.hard_batch!r}")
    if args.hard_batch > 0 and args.hard_starts > 0 and args.hard_marks < 1:
        raise ValueError(
            f"hard_batch needs hard_marks >= 1 (or hard_batch=0), got hard_marks={args.hard_marks!r}"
        )


# ===================================================================== training loop
def train(
    args: Args,
    on_progress: Callable[[int, dict | None], None] | None = None,
    checkpoint_path=None,
    snapshot_dir=None,
) -> dict:
    """Train from ``args``; return ``{"log": [eval rows], "best": row, "best_network": net,
    "final_network": net, "warm_up_seconds": s}``.

    ``on_progress(steps, eval_row_or_None)`` is called after every batch of transitions.
    The best network is the one with the best validation result (:func:`selection_key`);
    ``checkpoint_path``, if given, is rewritten each time it improves. ``snapshot_dir``, if
    given, keeps the evaluated network of every evaluation there, as ``step_<steps>.pt``.
    """
    check_args(args)
    torch.set_num_threads(args.torch_threads)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    cfg = make_config(args.preset)
    test_starts = suites.to_states(suites.canonical())
    validation_starts = validation_suite(args, cfg)

    q_network = QNetwork(args.features, args.hidden)
    target_network = copy.deepcopy(q_network)
    eval_network = copy.deepcopy(q_network) if args.eval_ema > 0 else q_network
    optimizer = make_optimizer(q_network, args)
    online_params = list(q_network.parameters())
    target_params = list(target_network.parameters())
    eval_params = list(eval_network.parameters())
    buffer = ReplayBuffer(args.buffer_size)
    collector = NStepCollector(args.num_games, args.n_step, args.gamma)

    # The games: world states, step counters and outcomes, advanced in place by the kernel.
    n = args.num_games
    state = np.ascontiguousarray(suites.training_starts(rng, n, cfg))
    t = np.zeros(n, np.int64)
    outcome = np.zeros(n, np.int8)
    blue_obs, red_obs = kernel.observe(state)
    # failure replay draws from its own generator: the other draws are those of a run without it
    hard = (
        HardStarts(args.hard_scale, np.random.default_rng([args.seed, 1])) if args.hard_starts > 0 else None
    )
    marks = MarkedTransitions(args.hard_marks) if args.hard_batch > 0 and hard is not None else None
    replaying = np.zeros(n, bool)  # which games started from failure replay's pool
    hard_k = int(round(args.hard_batch * args.batch_size))
    jitter = args.jitter_position > 0 or args.jitter_heading > 0

    if snapshot_dir is not None:
        snapshot_dir = Path(snapshot_dir)
        snapshot_dir.mkdir(parents=True, exist_ok=True)
    warm_up_seconds = warm_up(args, cfg)

    save = None
    if checkpoint_path is not None:

        def save(kept, row):
            save_checkpoint(checkpoint_path, kept, args=dataclasses.asdict(args), eval=row)

    log, selection = [], training.Selection(eval_network, save)
    steps = updates = episodes = 0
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
        if jitter:
            # the recorded obs is the unjittered one: the jitter acts as noise in the transition
            state[:, 0:2] += rng.normal(0.0, args.jitter_position, (n, 2))
            state[:, 2] = np.mod(state[:, 2] + rng.normal(0.0, args.jitter_heading, n), 2 * math.pi)

        # --- step every game through the kernel (red: greedy shooter); store the n-step transitions
        kernel.step_actions_inplace(state, t, outcome, actions, cfg, blue_obs=blue_obs, red_obs=red_obs)
        terminated = (outcome == kernel.Outcome.BLUE_WIN) | (outcome == kernel.Outcome.RED_WIN)
        truncated = outcome == kernel.Outcome.DRAW
        won = outcome == kernel.Outcome.BLUE_WIN
        batch = collector.push(
            obs, actions, blue_rewards(outcome, args.loss_reward), blue_obs, terminated, truncated
        )
        added = buffer.add(*batch)
        if marks is not None:
            marks.add(added[replaying[collector.games]])
        if args.mirror:
            keep = off_the_tail(batch[0])
            o, a, ret, o2, disc = (x[keep] for x in batch)
            added = buffer.add(mirror_obs(o), mirror_actions(a), ret, mirror_obs(o2), disc)
            if marks is not None:
                marks.add(added[replaying[collector.games[keep]]])
        steps += n

        # --- autoreset finished games from the paper's training distribution (or failure replay)
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            episodes += done.size
            recent = (recent + won[done].astype(float).tolist())[-500:]
            state[done] = suites.training_starts(rng, done.size, cfg)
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
                loss = td_loss(
                    q_network,
                    target_network,
                    buffer.sample(args.batch_size, rng, hard_slots, hard_k),
                    args.double_q,
                )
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
            row = {
                "steps": steps,
                "seconds": time.perf_counter() - start,
                "cpu_seconds": time.process_time() - cpu_start,
                "updates": updates,
                "episodes": episodes,
                "epsilon": epsilon,
                "loss": last_loss,
                "train_win_rate": float(np.mean(recent)) if recent else float("nan"),
                "val_win_rate": val["win_rate"],
                "val_mean_steps": val["mean_steps"],
                "test_wins": test["wins"],
                "test_win_rate": test["win_rate"],
                "test_mean_steps": test["mean_steps"],
                "test_lost": test["lost"],
            }
            if hard is not None:
                probe = probe_starts(hard.rng, args.hard_probe, cfg)
                row.update(
                    probe_lost=hard.refresh(GreedyPolicy(eval_network), probe, cfg, args.hard_pool),
                    hard_pool=len(hard),
                )
            if snapshot_dir is not None:
                save_checkpoint(snapshot_dir / f"step_{steps:07d}.pt", eval_network, eval=row)
            selection.consider(row, selection_key(val), eval_network)
            log.append(row)
        if on_progress is not None:
            on_progress(steps, row)
        if out_of_time or (args.stop_at_test and row is not None and row["test_win_rate"] == 1.0):
            break
    return {
        "log": log,
        "best": selection.best,
        "best_network": selection.network,
        "final_network": eval_network,
        "warm_up_seconds": warm_up_seconds,
    }


if __name__ == "__main__":  # python baselines/dqn/dqn.py: the options of gs-marl train dqn
    import argparse

    from gs_marl import training

    cli = training.load_module(Path(__file__).resolve().parent / "train.py")
    parser = argparse.ArgumentParser(prog="dqn.py", description=cli.__doc__.strip().splitlines()[0])
    cli.configure(parser)
    raise SystemExit(cli.main(parser.parse_args()))
