"""The DQN trained on the family of variants (domain randomisation), on ``baselines/dqn/dqn.py``.

Each of the ``num_games`` training games is bound to one variant of the family for the whole
run (:class:`FamilyGames`: the games are split into contiguous slots, slot v plays
``variants[v]``), and every step the kernel is called once per slot with that variant's
configuration. The network, its input and everything the learner does are ``dqn.py``'s
(:class:`dqn.ReplayBuffer`, :class:`dqn.NStepCollector`, :func:`dqn.td_loss`, the mirror
images, failure replay with :class:`dqn.HardStarts` kept per variant, the weight average);
what changes is where the transitions come from and what a checkpoint is selected on: the
mean validation win rate over the variants (each variant's :func:`dqn.validation_suite`
drawn under its own rules), then the fewer mean steps to win.

The observation is the paper-form observation only, as for every board policy: the policy
protocol (``act(obs[N, 3])``) never tells a policy which variant it plays, so the network is
trained without variant inputs, one robust policy for the whole family. Under a noisy
variant blue acts on, and red's greedy shooter aims from, noisy observations
(:func:`gs_marl.kernel.noisy_observations`, as :func:`gs_marl.rollout.play` plays them),
drawn from the trainer's own seeded generator; the stored transitions hold the true
observations, so the noise acts on the play, as ``dqn.py``'s pose jitter does, and not on the
targets.

Run as ``gs-marl train dqn_family --seed 0`` or ``python baselines/dqn_family/dqn_family.py --seed 0``.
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

from gs_marl import kernel, suites, training
from gs_marl.config import EngagementConfig
from gs_marl.variants import get_variant, list_variants

dqn = training.load_module(Path(__file__).resolve().parents[1] / "dqn" / "dqn.py")  # the DQN trainer

GreedyPolicy, QNetwork, save_checkpoint = dqn.GreedyPolicy, dqn.QNetwork, dqn.save_checkpoint


# ===================================================================== hyperparameters
@dataclass
class FamilyArgs(dqn.Args):
    """``dqn.Args`` (the defaults of ``dqn.py``'s recipe), and which variants to train on.

    ``preset`` is not used for training: each game plays its slot's variant; the canonical
    suite, scored for the log only, is played under ``reference``."""

    variants: str = "all"
    """comma-separated names of the variants to train on (gs_marl.variants), or 'all': the registered family"""
    total_steps: int = 1_000_000
    """stop after this many env transitions (all games together)"""
    validation_size: int = 200
    """cases of each variant's validation suite suites.fair(validation_size, validation_seed, config=variant)"""
    hard_probe: int = 512
    """failure replay: training starts (half on red's axis) of each variant played at each evaluation"""
    hard_pool: int = 1024
    """failure replay: at most this many lost starts kept per variant"""
    eval_every: int = 16_384
    """env transitions between evaluations"""


def variant_names(args: FamilyArgs) -> list[str]:
    """The names of the variants trained on, in the family's order for 'all'."""
    if args.variants == "all":
        return [v.name for v in list_variants()]
    names = [n.strip() for n in args.variants.split(",") if n.strip()]
    if not names:
        raise ValueError(f"variants must name at least one variant, got {args.variants!r}")
    for name in names:
        get_variant(name)  # a ValueError listing the known ones
    return names


# ===================================================================== the games
class FamilyGames:
    """``n`` games stepped together, game slots bound to variants: slot v is the contiguous
    block of games ``slices[v]`` and plays ``configs[v]`` (the blocks are as equal as
    ``np.array_split`` makes them). Arrays as ``dqn.train`` keeps them (states, step counters,
    outcomes, both sides' true observations), advanced in place by one kernel call per slot."""

    def __init__(self, configs: list[EngagementConfig], n: int, rng: np.random.Generator):
        if n < len(configs):
            raise ValueError(f"num_games={n} is below the number of variants, {len(configs)}")
        self.configs = list(configs)
        sizes = [len(block) for block in np.array_split(np.arange(n), len(configs))]
        edges = np.concatenate([[0], np.cumsum(sizes)])
        self.slices = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
        self.slot = np.repeat(np.arange(len(configs)), sizes)  # the variant slot of each game
        self.state = np.zeros((n, 6))
        for cfg, sl in zip(self.configs, self.slices):
            self.state[sl] = suites.training_starts(rng, sl.stop - sl.start, cfg)
        self.t = np.zeros(n, np.int64)
        self.outcome = np.zeros(n, np.int8)
        self.blue_obs, self.red_obs = kernel.observe(self.state)
        self.red_seen = self.red_obs.copy()

    def seen(self, noise: np.random.Generator) -> np.ndarray:
        """Blue's observations as blue sees them (a new array): the true ones, but noisy in
        the slots of noisy variants; red's of the same step are kept for :meth:`step`."""
        blue_seen = self.blue_obs.copy()
        self.red_seen[:] = self.red_obs
        for cfg, sl in zip(self.configs, self.slices):
            if cfg.observation_noise:
                blue_seen[sl], self.red_seen[sl] = kernel.noisy_observations(
                    self.blue_obs[sl], self.red_obs[sl], cfg, noise
                )
        return blue_seen

    def step(self, actions: np.ndarray) -> None:
        """One step of every game under its slot's configuration (red: the greedy shooter,
        which aims from its noisy observation under a noisy variant)."""
        for cfg, sl in zip(self.configs, self.slices):
            red_turn = kernel.greedy_red_actions(self.red_seen[sl], cfg) if cfg.observation_noise else None
            kernel.step_actions_inplace(
                self.state[sl],
                self.t[sl],
                self.outcome[sl],
                actions[sl],
                cfg,
                red_turn=red_turn,
                blue_obs=self.blue_obs[sl],
                red_obs=self.red_obs[sl],
            )

    def restart(self, done: np.ndarray, rng: np.random.Generator, hard: list | None, share: float):
        """Restart the games ``done`` (indices) from their variant's training starts, a share
        ``share`` of them from their variant's failure-replay pool; return which did."""
        replayed = np.zeros(done.size, bool)
        slots = self.slot[done]
        for v, cfg in enumerate(self.configs):
            mine = np.flatnonzero(slots == v)
            if not mine.size:
                continue
            games = done[mine]
            self.state[games] = suites.training_starts(rng, games.size, cfg)
            if hard is not None and len(hard[v]):
                pick = mine[hard[v].rng.random(games.size) < share]
                self.state[done[pick]] = hard[v].draw(pick.size)
                replayed[pick] = True
        self.t[done] = 0
        self.outcome[done] = 0
        self.blue_obs[:], self.red_obs[:] = kernel.observe(self.state)
        return replayed


def ended(outcome: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(terminated, truncated)``: a win, a loss or a tie (``ties="draw"``) ends the game;
    the time limit (a draw) truncates it and bootstraps."""
    terminated = np.isin(outcome, (kernel.Outcome.BLUE_WIN, kernel.Outcome.RED_WIN, kernel.Outcome.TIE))
    return terminated, outcome == kernel.Outcome.DRAW


# ===================================================================== evaluation
def evaluate_family(network, suites_by_variant: dict) -> dict:
    """``dqn.evaluate`` on each variant's suite, and their mean win rate and mean steps to win."""
    per = {name: dqn.evaluate(network, starts, cfg) for name, (starts, cfg) in suites_by_variant.items()}
    steps = [r["mean_steps"] for r in per.values() if math.isfinite(r["mean_steps"])]
    return {
        "per_variant": per,
        "win_rate": float(np.mean([r["win_rate"] for r in per.values()])),
        "mean_steps": float(np.mean(steps)) if steps else float("nan"),
    }


# ===================================================================== training loop
def train(
    args: FamilyArgs,
    on_progress: Callable[[int, dict | None], None] | None = None,
    checkpoint_path=None,
) -> dict:
    """Train from ``args`` on the family; return what ``dqn.train`` returns. Log rows carry
    ``val_win_rate``/``val_mean_steps`` (means over the variants), ``val_<variant>`` (each
    variant's validation win rate) and the canonical ``test_*`` figures (reference, log only)."""
    dqn.check_args(args)
    names = variant_names(args)
    configs = [get_variant(name).config() for name in names]
    torch.set_num_threads(args.torch_threads)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    noise = np.random.default_rng([args.seed, 2])  # blue's and red's observation noise
    reference = get_variant("reference").config()
    test_starts = suites.to_states(suites.canonical())
    validation = {name: (dqn.validation_suite(args, cfg), cfg) for name, cfg in zip(names, configs)}

    q_network = QNetwork(args.features, args.hidden)
    target_network = copy.deepcopy(q_network)
    eval_network = copy.deepcopy(q_network) if args.eval_ema > 0 else q_network
    optimizer = dqn.make_optimizer(q_network, args)
    online_params = list(q_network.parameters())
    target_params = list(target_network.parameters())
    eval_params = list(eval_network.parameters())
    buffer = dqn.ReplayBuffer(args.buffer_size)
    collector = dqn.NStepCollector(args.num_games, args.n_step, args.gamma)

    n = args.num_games
    games = FamilyGames(configs, n, rng)
    hard = (
        [dqn.HardStarts(args.hard_scale, np.random.default_rng([args.seed, 1, v])) for v in range(len(names))]
        if args.hard_starts > 0
        else None
    )
    marks = dqn.MarkedTransitions(args.hard_marks) if args.hard_batch > 0 and hard is not None else None
    replaying = np.zeros(n, bool)
    hard_k = int(round(args.hard_batch * args.batch_size))
    warm_up_seconds = dqn.warm_up(args, reference)

    save = None
    if checkpoint_path is not None:

        def save(kept, row):
            save_checkpoint(checkpoint_path, kept, args=dataclasses.asdict(args), eval=row)

    log, selection = [], training.Selection(eval_network, save)
    steps = updates = episodes = 0
    recent = []
    update_debt = 0.0
    last_loss = float("nan")
    start = time.perf_counter()
    cpu_start = time.process_time()
    next_eval = args.eval_every
    while steps < args.total_steps:
        # --- act: epsilon-greedy on what blue sees
        epsilon = dqn.linear_schedule(args.start_epsilon, args.end_epsilon, args.exploration_steps, steps)
        blue_seen = games.seen(noise)
        with torch.no_grad():
            actions = q_network(torch.from_numpy(blue_seen.astype(np.float32))).argmax(1).numpy()
        explore = rng.random(n) < epsilon
        actions = np.where(explore, rng.integers(0, 10, n), actions).astype(np.int64)
        obs = games.blue_obs.copy()

        # --- step each variant's games under its rules; store the n-step transitions
        games.step(actions)
        terminated, truncated = ended(games.outcome)
        won = games.outcome == kernel.Outcome.BLUE_WIN
        batch = collector.push(
            obs,
            actions,
            dqn.blue_rewards(games.outcome, args.loss_reward),
            games.blue_obs,
            terminated,
            truncated,
        )
        added = buffer.add(*batch)
        if marks is not None:
            marks.add(added[replaying[collector.games]])
        if args.mirror:
            keep = dqn.off_the_tail(batch[0])
            o, a, ret, o2, disc = (x[keep] for x in batch)
            added = buffer.add(dqn.mirror_obs(o), dqn.mirror_actions(a), ret, dqn.mirror_obs(o2), disc)
            if marks is not None:
                marks.add(added[replaying[collector.games[keep]]])
        steps += n

        # --- restart finished games from their variant's training starts (or failure replay)
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            episodes += done.size
            recent = (recent + won[done].astype(float).tolist())[-500:]
            replaying[done] = games.restart(done, rng, hard, args.hard_starts)

        # --- learn
        if steps >= args.learning_starts:
            update_debt += n / args.train_frequency
            lr = args.learning_rate * dqn.linear_schedule(
                1.0, args.lr_final_fraction, args.lr_decay_steps, steps
            )
            for group in optimizer.param_groups:
                group["lr"] = lr
            hard_slots = marks.slots(buffer) if marks is not None else None
            while update_debt >= 1.0:
                update_debt -= 1.0
                loss = dqn.td_loss(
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
                    dqn.soft_update(target_params, online_params, args.tau)
                if args.eval_ema > 0:
                    dqn.soft_update(eval_params, online_params, args.eval_ema)
                last_loss = loss.item()

        # --- evaluate: each variant's validation suite (selection), the canonical suite (log)
        row = None
        elapsed = time.perf_counter() - start
        out_of_time = args.budget_seconds > 0 and elapsed >= args.budget_seconds
        if steps >= next_eval or steps >= args.total_steps or out_of_time:
            next_eval += args.eval_every
            val = evaluate_family(eval_network, validation)
            test = dqn.evaluate(eval_network, test_starts, reference)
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
                **{f"val_{name}": r["win_rate"] for name, r in val["per_variant"].items()},
                "test_wins": test["wins"],
                "test_win_rate": test["win_rate"],
                "test_mean_steps": test["mean_steps"],
                "test_lost": test["lost"],
            }
            if hard is not None:
                lost = 0
                for pool, cfg in zip(hard, configs):
                    probe = dqn.probe_starts(pool.rng, args.hard_probe, cfg)
                    # the axis starts begin at 0.3 m, within reach of a longer range
                    probe = probe[~np.logical_or(*kernel.can_fire(probe, cfg))]
                    lost += pool.refresh(GreedyPolicy(eval_network), probe, cfg, args.hard_pool)
                row.update(probe_lost=lost, hard_pool=sum(len(pool) for pool in hard))
            selection.consider(row, dqn.selection_key(val), eval_network)
            log.append(row)
        if on_progress is not None:
            on_progress(steps, row)
        if out_of_time:
            break
    return {
        "log": log,
        "best": selection.best,
        "best_network": selection.network,
        "final_network": eval_network,
        "warm_up_seconds": warm_up_seconds,
    }


if __name__ == "__main__":  # the options of gs-marl train dqn_family
    import argparse

    cli = training.load_module(Path(__file__).resolve().parent / "train.py")
    parser = argparse.ArgumentParser(prog="dqn_family.py", description=cli.__doc__.strip().splitlines()[0])
    cli.configure(parser)
    raise SystemExit(cli.main(parser.parse_args()))
