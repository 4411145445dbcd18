"""PPO for blue against the greedy shooter, in one file (CleanRL's ``ppo.py`` is the model).

Reading order: the hyperparameters (:class:`Args`, one line of help each), the network
(``model.py``: features, the actor-critic, the policy wrapper and checkpoints), evaluation,
generalised advantage estimation, the clipped loss, and :func:`train`, the loop, top to bottom.

How this trainer differs from a textbook single-env PPO:

* the vectorised kernel: ``num_games`` engagements advance together through
  ``gs_marl.kernel.step_actions_inplace`` (red plays the greedy shooter inside the kernel);
  finished games are restarted here from ``gs_marl.suites.training_starts`` (the paper's
  training distribution);
* time limits are truncations: the observation holds no clock, so a draw's last reward gets
  ``gamma * V(last observation)`` added (the bootstrap a time limit calls for), while a win
  or a loss ends the return;
* model selection on a *validation* suite, ``suites.fair(validation_size, validation_seed)``;
  the canonical 80 cases are the test, scored at every evaluation for the log and never
  used to choose a checkpoint. Evaluation plays the argmax action (deterministic).

Rewards are the paper's: 1 when blue wins, 0 otherwise, at the end only; the discount
``gamma`` is what makes a faster win worth more.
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

import numba
import numpy as np
import torch
import torch.nn as nn

from gs_marl import import_file, kernel, rollout, suites, training
from gs_marl.config import EngagementConfig, make_config


# ===================================================================== hyperparameters
@dataclass
class Args:
    seed: int = 0
    """seed of numpy, torch and the training starts"""
    preset: str = "reference"
    """engagement preset to train on (gs_marl.config.PRESETS)"""
    total_steps: int = 24_000_000
    """stop after this many env transitions (all games together)"""
    budget_seconds: float = 0.0
    """stop after this many wall-clock seconds (0: no time limit)"""
    num_games: int = 512
    """engagements stepped together by the vectorised kernel"""
    num_steps: int = 32
    """steps of every game per rollout; a rollout holds num_games * num_steps transitions"""
    features: str = "polar"
    """network input: 'raw' (x, y, th), 'cartesian' (x, y, cos th, sin th), 'polar' (+ range, both aim errors)"""
    hidden: tuple[int, ...] = (128, 128)
    """hidden layer widths of the actor and of the critic (tanh), separate networks"""
    learning_rate: float = 1e-3
    """Adam learning rate at the start"""
    anneal_lr: bool = True
    """decay the learning rate linearly to 0 over total_steps"""
    gamma: float = 0.95
    """discount factor; with a terminal-only reward, V(s) ~ gamma ** (steps to win - 1)"""
    gae_lambda: float = 0.95
    """lambda of generalised advantage estimation"""
    update_epochs: int = 4
    """passes over each rollout"""
    num_minibatches: int = 8
    """minibatches per pass"""
    norm_adv: bool = True
    """normalise advantages within each minibatch"""
    clip_coef: float = 0.2
    """PPO's surrogate clipping coefficient"""
    clip_vloss: bool = False
    """clip the value loss like the policy ratio"""
    ent_coef: float = 0.01
    """entropy bonus coefficient"""
    ent_final_fraction: float = 0.1
    """entropy coefficient decays linearly to this fraction of ent_coef over total_steps"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """gradient clipping norm"""
    target_kl: float = 0.0
    """stop an update's epochs early above this approximate KL (0: never)"""
    eval_every: int = 262_144
    """env transitions between evaluations"""
    validation_size: int = 500
    """cases of the validation suite suites.fair(validation_size, validation_seed) (selection)"""
    validation_seed: int = 20_240
    """seed of the validation suite; never the seed of a suite reported as a test"""
    torch_threads: int = 1
    """torch.set_num_threads"""
    kernel_threads: int = 1
    """numba.set_num_threads for the kernel's parallel loops (more threads spin against torch's)"""


# ===================================================================== network


network = import_file(Path(__file__).resolve().parent / "model.py")  # the network, shared with policy.py
FEATURE_SIZES, ActorCritic, ArgmaxPolicy, features, load_model, save_checkpoint = (
    network.FEATURE_SIZES,
    network.ActorCritic,
    network.ArgmaxPolicy,
    network.features,
    network.load_model,
    network.save_checkpoint,
)


# ===================================================================== evaluation
def evaluate(model: ActorCritic, starts: np.ndarray, config: EngagementConfig) -> dict:
    """Argmax play of a suite (one batched rollout): wins, win rate, mean steps of the wins."""
    out = rollout.play(starts, ArgmaxPolicy(model), config)
    win = out.outcome == kernel.Outcome.BLUE_WIN
    return {
        "wins": int(win.sum()),
        "cases": int(win.size),
        "win_rate": float(win.mean()),
        "mean_steps": float(out.steps[win].mean()) if win.any() else float("nan"),
    }


def selection_key(result: dict) -> tuple:
    """Better validation result first by win rate, then by fewer steps to win."""
    steps = result["mean_steps"]
    return (result["win_rate"], -(steps if math.isfinite(steps) else 1e9))


# ===================================================================== GAE and the loss
def gae(rewards, values, dones, next_value, gamma: float, lam: float):
    """Generalised advantage estimates and returns of a rollout (T, N).

    ``dones[t]`` is 1 where the game ended at step t (its next observation is a fresh
    start, so nothing is bootstrapped across it); ``next_value`` values the observations
    after the last step.
    """
    T = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for step in reversed(range(T)):
        following = next_value if step == T - 1 else values[step + 1]
        live = 1.0 - dones[step]
        delta = rewards[step] + gamma * following * live - values[step]
        last = delta + gamma * lam * live * last
        advantages[step] = last
    return advantages, advantages + values


def ppo_loss(model: ActorCritic, args: Args, obs, actions, old_logprob, advantages, returns, old_values):
    """CleanRL's PPO objective on one minibatch: ``(loss, stats)``."""
    _, logprob, entropy, value = model.act_and_value(obs, actions)
    log_ratio = logprob - old_logprob
    ratio = log_ratio.exp()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean()
        clipfrac = ((ratio - 1.0).abs() > args.clip_coef).float().mean()
    if args.norm_adv:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    pg_loss = torch.max(
        -advantages * ratio, -advantages * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)
    ).mean()
    if args.clip_vloss:
        clipped = old_values + (value - old_values).clamp(-args.clip_coef, args.clip_coef)
        v_loss = 0.5 * torch.max((value - returns) ** 2, (clipped - returns) ** 2).mean()
    else:
        v_loss = 0.5 * ((value - returns) ** 2).mean()
    ent = entropy.mean()
    loss = pg_loss - args.ent_coef * ent + args.vf_coef * v_loss
    return loss, {
        "pg_loss": pg_loss.item(),
        "v_loss": v_loss.item(),
        "entropy": ent.item(),
        "approx_kl": approx_kl.item(),
        "clipfrac": clipfrac.item(),
    }


# ===================================================================== training loop
def train(
    args: Args, on_progress: Callable[[int, dict | None], None] | None = None, checkpoint_path=None
) -> dict:
    """Train from ``args``; return ``{"log": [eval rows], "best": row, "best_model": model}``.

    ``on_progress(steps, eval_row_or_None)`` is called after every update. The best model is
    the one with the best validation result (:func:`selection_key`); ``checkpoint_path``, if
    given, is rewritten each time it improves.
    """
    torch.set_num_threads(args.torch_threads)
    # The kernel runs batches of 256 games or more on numba's thread pool; its idle workers
    # spin, and beside torch in one process that made every step 10-15x slower here.
    numba.set_num_threads(min(args.kernel_threads, numba.config.NUMBA_NUM_THREADS))
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    cfg = make_config(args.preset)
    test_starts = suites.to_states(suites.canonical())
    validation_starts = suites.to_states(suites.fair(args.validation_size, args.validation_seed, config=cfg))

    model = ActorCritic(args.features, args.hidden)
    optimizer = torch.optim.Adam(model.parameters(), lr=args.learning_rate, eps=1e-5)
    ent_coef0 = args.ent_coef
    run_args = copy.copy(args)  # its ent_coef follows the schedule

    # The games: world states, step counters and outcomes, advanced in place by the kernel.
    n, T = args.num_games, args.num_steps
    state = np.ascontiguousarray(suites.training_starts(rng, n, cfg))
    t = np.zeros(n, np.int64)
    outcome = np.zeros(n, np.int8)
    blue_obs, red_obs = kernel.observe(state)

    buf_obs = torch.zeros((T, n, 3))
    buf_actions = torch.zeros((T, n), dtype=torch.int64)
    buf_logprob = torch.zeros((T, n))
    buf_rewards = torch.zeros((T, n))
    buf_dones = torch.zeros((T, n))
    buf_values = torch.zeros((T, n))

    save = None
    if checkpoint_path is not None:

        def save(kept, row):
            save_checkpoint(checkpoint_path, kept, args=dataclasses.asdict(args), eval=row)

    log, selection = [], training.Selection(model, save)
    steps = updates = episodes = 0
    recent, recent_steps = [], []  # outcomes (1 = blue win) and lengths of recent episodes
    stats: dict = {}
    start = time.perf_counter()
    next_eval = args.eval_every
    while steps < args.total_steps:
        frac = 1.0 - steps / args.total_steps
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = args.learning_rate * frac
        run_args.ent_coef = ent_coef0 * (args.ent_final_fraction + (1 - args.ent_final_fraction) * frac)

        # --- collect a rollout of T steps of every game
        for step in range(T):
            obs = torch.from_numpy(blue_obs.astype(np.float32))
            with torch.no_grad():
                action, logprob, _, value = model.act_and_value(obs)
            buf_obs[step], buf_actions[step], buf_logprob[step], buf_values[step] = (
                obs,
                action,
                logprob,
                value,
            )
            actions = action.numpy().astype(np.int64)
            kernel.step_actions_inplace(state, t, outcome, actions, cfg, blue_obs=blue_obs, red_obs=red_obs)
            reward = (outcome == kernel.Outcome.BLUE_WIN).astype(np.float32)
            done = outcome != kernel.Outcome.NONE
            truncated = np.flatnonzero(outcome == kernel.Outcome.DRAW)
            if truncated.size:  # time limit: bootstrap from the last observation
                with torch.no_grad():
                    last = torch.from_numpy(blue_obs[truncated].astype(np.float32))
                    reward[truncated] += args.gamma * model.value(last).numpy()
            buf_rewards[step] = torch.from_numpy(reward)
            buf_dones[step] = torch.from_numpy(done.astype(np.float32))
            steps += n

            # --- autoreset finished games from the paper's training distribution
            ended = np.flatnonzero(done)
            if ended.size:
                episodes += ended.size
                recent = (recent + (outcome[ended] == kernel.Outcome.BLUE_WIN).tolist())[-2000:]
                recent_steps = (recent_steps + t[ended].tolist())[-2000:]
                state[ended] = suites.training_starts(rng, ended.size, cfg)
                t[ended] = 0
                outcome[ended] = 0
                blue_obs, red_obs = kernel.observe(state)

        # --- advantages
        with torch.no_grad():
            next_value = model.value(torch.from_numpy(blue_obs.astype(np.float32)))
        advantages, returns = gae(buf_rewards, buf_values, buf_dones, next_value, args.gamma, args.gae_lambda)

        # --- learn: update_epochs passes of shuffled minibatches, clipped objective
        b_obs, b_actions = buf_obs.reshape(-1, 3), buf_actions.reshape(-1)
        b_logprob, b_adv = buf_logprob.reshape(-1), advantages.reshape(-1)
        b_returns, b_values = returns.reshape(-1), buf_values.reshape(-1)
        batch = n * T
        minibatch = batch // args.num_minibatches
        for _ in range(args.update_epochs):
            order = torch.randperm(batch)
            for lo in range(0, batch, minibatch):
                idx = order[lo : lo + minibatch]
                loss, stats = ppo_loss(
                    model,
                    run_args,
                    b_obs[idx],
                    b_actions[idx],
                    b_logprob[idx],
                    b_adv[idx],
                    b_returns[idx],
                    b_values[idx],
                )
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), args.max_grad_norm)
                optimizer.step()
            if args.target_kl > 0 and stats["approx_kl"] > args.target_kl:
                break
        updates += 1

        # --- evaluate: validation (selection) and the canonical suite (test, logged only)
        row = None
        elapsed = time.perf_counter() - start
        out_of_time = args.budget_seconds > 0 and elapsed >= args.budget_seconds
        if steps >= next_eval or steps >= args.total_steps or out_of_time:
            next_eval += args.eval_every
            val = evaluate(model, validation_starts, cfg)
            test = evaluate(model, test_starts, cfg)
            won = [s for s, w in zip(recent_steps, recent) if w]
            row = {
                "steps": steps,
                "seconds": time.perf_counter() - start,
                "updates": updates,
                "episodes": episodes,
                "lr": optimizer.param_groups[0]["lr"],
                "ent_coef": run_args.ent_coef,
                **stats,
                "train_win_rate": float(np.mean(recent)) if recent else float("nan"),
                "train_mean_steps": float(np.mean(won)) if won else float("nan"),
                "val_win_rate": val["win_rate"],
                "val_mean_steps": val["mean_steps"],
                "test_wins": test["wins"],
                "test_win_rate": test["win_rate"],
                "test_mean_steps": test["mean_steps"],
            }
            selection.consider(row, selection_key(val), model)
            log.append(row)
        if on_progress is not None:
            on_progress(steps, row)
        if out_of_time:
            break
    return {"log": log, "best": selection.best, "best_model": selection.network, "final_model": model}
