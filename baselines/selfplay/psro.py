"""Self-play by PSRO (Lanctot et al. 2017): two pools, blue and red, grown by DQN best responses.

Top to bottom: the settings (:class:`Args`), the pool members (a Q-network playing either
side, scripted reds), the DQN oracle (:func:`train_best_response`: one side's network against
a mixture of the other side's pool, every game drawing its opponent from the mixture, all
games stepped together through the kernel), the empirical payoff matrix on a fixed suite, the
meta-strategies (Nash of the matrix, uniform, latest), snapshots written as submission
directories, and :func:`run`, the loop.

The oracle reuses the pieces of ``baselines/dqn/dqn.py`` (replay buffer, n-step returns,
double-DQN loss, soft target update, mirror images) and its network (``model.py``); its loop
is written here because the opponent is a mixture and the learner may be red. On the
reference preset red's oracle chooses among ``linspace(-R, R, 9)`` and plays by outputting
that turn (red's continuous form); under a discrete form it outputs the index, under the
``symmetric`` variant one of blue's ten actions.

Payoffs are blue's: ``P(blue wins) - P(red wins)`` over the suite (a draw or a tie is 0), so
the meta-game is zero-sum with blue the row player.
"""

from __future__ import annotations

import copy
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gs_marl import import_file, kernel, rollout, suites, training
from gs_marl.config import PRESETS, EngagementConfig
from gs_marl.policies import GreedyShooter, LeadPursuitRed
from gs_marl.submissions.writing import write_submission

HERE = Path(__file__).resolve().parent
DQN_DIR = HERE.parent / "dqn"
dqn = training.load_module(DQN_DIR / "dqn.py")  # the trainer's pieces: buffer, n-step, loss, mirror
model = import_file(DQN_DIR / "model.py")  # the network, shared with every snapshot's policy.py
SIDES = ("blue", "red")
#: red's turn count for its oracle where red's action is a continuous turn
RED_TURNS = 9


# ===================================================================== settings
@dataclass
class Args:
    seed: int = 0
    """seed of numpy, torch and every oracle's starts"""
    preset: str = "reference"
    """engagement preset or variant name (gs_marl.get_variant), e.g. reference, symmetric"""
    iterations: int = 12
    """PSRO iterations; each trains one best response per side"""
    meta: str = "nash"
    """meta-strategy over each pool: nash (of the payoff matrix), uniform (fictitious play), latest (naive self-play)"""
    budget_minutes: float = 0.0
    """no new iteration starts after this many minutes (0: no limit); the iterations run are deterministic"""
    blue_start: str = "dqn"
    """blue's first pool member: dqn (the shipped baselines/dqn network) or fresh (a DQN best response to red's scripted pool)"""
    oracle_steps: int = 50_000
    """env transitions of each oracle (all games together)"""
    first_oracle_steps: int = 200_000
    """env transitions of an oracle trained from scratch (no earlier network of its side)"""
    blue_anchor: float = 0.25
    """share of blue's oracle games against the greedy shooter whatever the meta-strategy (0: pure PSRO), so that no blue forgets the benchmark's opponent"""
    warm_start: bool = True
    """start each oracle from the latest network of its side (else from scratch)"""
    num_games: int = 64
    """engagements stepped together in an oracle"""
    axis_share: float = 0.5
    """share of training starts with blue on red's axis (the canonical suite's form, dqn.probe_starts)"""
    hidden: tuple[int, ...] = (128, 128, 128)
    """hidden widths of a fresh Q-network (signed features)"""
    learning_rate: float = 1e-3
    """Adam learning rate"""
    gamma: float = 0.9
    """discount factor"""
    n_step: int = 3
    """n-step returns"""
    loss_reward: float = -0.5
    """the learner's reward when the opponent wins (1 for its own win, 0 for a draw or tie)"""
    buffer_size: int = 200_000
    """replay capacity in transitions"""
    batch_size: int = 512
    """minibatch size"""
    train_frequency: int = 8
    """one gradient update per this many env transitions"""
    learning_starts: int = 5_000
    """transitions before the first update"""
    tau: float = 0.01
    """soft target update rate per update"""
    start_epsilon: float = 1.0
    """epsilon of a fresh oracle at its start, decaying linearly to end_epsilon"""
    warm_epsilon: float = 0.2
    """epsilon of a warm-started oracle at its start"""
    end_epsilon: float = 0.02
    """final epsilon"""
    exploration_steps: int = 30_000
    """env transitions of the epsilon decay"""
    eval_ema: float = 0.002
    """rate of the Polyak average of the online weights that is evaluated and kept (0: the online net)"""
    eval_every: int = 16_384
    """env transitions between an oracle's evaluations against its opponent mixture"""
    validation_size: int = 300
    """oracle selection suite: suites.fair(validation_size, validation_seed) and the canonical form at 0.55-0.85 m"""
    validation_seed: int = 20_240
    """seed of the oracle selection suite"""
    payoff_size: int = 200
    """the payoff suite: suites.fair(payoff_size, payoff_seed) plus the canonical 80"""
    payoff_seed: int = 7_321
    """seed of the payoff suite"""
    exploit_every: int = 1
    """search the best-response red of the newest blue every this many iterations (0: never; needs gs_marl.exploit)"""
    exploit_max_states: int = 1_000
    """the best-response search's cap on states per step (cheaper than the reference 60,000)"""
    torch_threads: int = 1
    """torch.set_num_threads"""


def check_args(args: Args) -> None:
    if args.meta not in META_SOLVERS:
        raise ValueError(f"meta must be one of {sorted(META_SOLVERS)}, got {args.meta!r}")
    if args.blue_start not in ("dqn", "fresh"):
        raise ValueError(f"blue_start must be dqn or fresh, got {args.blue_start!r}")
    if not 0.0 <= args.blue_anchor <= 1.0:
        raise ValueError(f"blue_anchor must be in [0, 1], got {args.blue_anchor!r}")
    if args.iterations < 0 or args.oracle_steps < 1 or args.first_oracle_steps < 1:
        raise ValueError("iterations must be >= 0 and the oracle steps >= 1")


def engagement(name: str) -> EngagementConfig:
    """A preset (gs_marl.config.PRESETS) or a registered variant's configuration."""
    from gs_marl.config import PRESETS, make_config

    if name in PRESETS:
        return make_config(name)
    from gs_marl import get_variant

    return get_variant(name).config()


# ===================================================================== pool members
def red_action_values(config: EngagementConfig) -> tuple[int, np.ndarray | None]:
    """Red's oracle: its action count and, where red's action is a turn, the turn of each
    index (``linspace(-R, R, 9)``); None where red's actions are indices already."""
    count = config.red_action_count
    if count is None:
        return RED_TURNS, np.linspace(-config.red_turn_limit, config.red_turn_limit, RED_TURNS)
    return count, None


class QPolicy:
    """A Q-network playing one side: ``act(obs[N, 3])`` is ``argmax_a Q(obs, a)``, as int64,
    or red's turn of that index (float64) where ``turns`` is given. Stateless: any rows of a
    batch may be asked on their own."""

    def __init__(self, q_network, side: str, turns: np.ndarray | None = None):
        self.q_network, self.side = q_network.eval(), side
        self.turns = None if turns is None else np.asarray(turns, np.float64)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, 3))
        index = self.q_network(o).argmax(1).numpy().astype(np.int64)
        return index if self.turns is None else self.turns[index]

    def reset(self) -> None:
        pass


class SnappedRed:
    """A turn-emitting red snapped to red's action form: the index whose turn is nearest
    (a discrete form: ``linspace(-R, R, K)``; blue's set: the fast actions 5..9)."""

    side = "red"

    def __init__(self, policy, config: EngagementConfig):
        self.policy, self.config = policy, config
        count = config.red_action_count
        if config.red_actions == "blue":
            self.first, turns = 5, (np.arange(5) - 2) * config.blue_turn_step
        else:
            self.first, turns = 0, np.linspace(-config.red_turn_limit, config.red_turn_limit, count)
        self.turns = np.asarray(turns)

    def act(self, obs: np.ndarray) -> np.ndarray:
        turn = np.asarray(self.policy.act(obs), np.float64)
        return self.first + np.abs(turn[:, None] - self.turns[None]).argmin(1).astype(np.int64)

    def reset(self) -> None:
        self.policy.reset()


@dataclass
class Member:
    """One pool entry: a name, its policy, and its Q-network if it has one (snapshots)."""

    name: str
    side: str
    policy: object
    network: object | None = None


def scripted_reds(config: EngagementConfig) -> list[Member]:
    """Red's first pool: the greedy shooter and lead pursuit (snapped to a discrete form)."""
    lead = LeadPursuitRed(config=config)
    if config.red_action_count is not None:
        lead = SnappedRed(lead, config)
    return [
        Member("greedy", "red", GreedyShooter("red", config=config)),
        Member("lead_pursuit", "red", lead),
    ]


def shipped_dqn() -> Member:
    net = model.load_q_network(DQN_DIR / "weights.pt")
    return Member("dqn", "blue", QPolicy(net, "blue"), net)


def member_of(network, side: str, name: str, config: EngagementConfig) -> Member:
    turns = red_action_values(config)[1] if side == "red" else None
    return Member(name, side, QPolicy(network, side, turns), network)


# ===================================================================== mixtures and play
def mixed_actions(members: list[Member], assignment: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Each game's action from the member ``assignment[i]`` plays it, as float64 (the kernel
    takes red's turns or indices as float64; blue's are cast to int64 by the caller)."""
    out = np.zeros(len(assignment), np.float64)
    for j in np.unique(assignment).tolist():
        rows = np.flatnonzero(assignment == j)
        out[rows] = members[j].policy.act(obs[rows])
    return out


def utility(outcome: np.ndarray) -> float:
    """Blue's payoff of a batch of finished games: P(blue wins) - P(red wins)."""
    return float(np.mean(outcome == kernel.Outcome.BLUE_WIN) - np.mean(outcome == kernel.Outcome.RED_WIN))


def play_pair(blue: Member, red: Member, starts: np.ndarray, config: EngagementConfig) -> np.ndarray:
    return rollout.play(starts, blue.policy, config, red=red.policy).outcome


def mixture_utility(
    learner: Member, opponents: list[Member], weights: np.ndarray, starts, config
) -> tuple[float, float]:
    """Blue's expected payoff and mean steps of the learner's wins with ``learner`` against the
    mixture ``weights`` over ``opponents``."""
    total, steps, wins = 0.0, 0.0, 0.0
    for member, w in zip(opponents, weights):
        if w <= 1e-9:
            continue
        blue, red = (learner, member) if learner.side == "blue" else (member, learner)
        out = rollout.play(starts, blue.policy, config, red=red.policy)
        won = out.outcome == (kernel.Outcome.BLUE_WIN if learner.side == "blue" else kernel.Outcome.RED_WIN)
        total += w * utility(out.outcome)
        steps += w * float(out.steps[won].sum())
        wins += w * float(won.sum())
    return total, (steps / wins if wins > 0 else float("nan"))


# ===================================================================== the DQN oracle
def validation_starts(args: Args, config: EngagementConfig) -> np.ndarray:
    """The oracle's selection suite (as dqn.validation_suite, with this run's sizes)."""
    fair = suites.to_states(suites.fair(args.validation_size, args.validation_seed, config=config))
    grid = suites.to_states(suites.canonical(distances=(0.55, 0.65, 0.75, 0.85)))
    blue_fires, red_fires = kernel.can_fire(grid, config)
    return np.concatenate([fair, grid[~(blue_fires | red_fires)]])


def mirror_actions(actions: np.ndarray, side: str, config: EngagementConfig) -> np.ndarray:
    """The learner's action under the reflection y -> -y: the opposite turn."""
    if side == "blue" or config.red_actions == "blue":
        return dqn.mirror_actions(actions)
    return red_action_values(config)[0] - 1 - actions


def train_best_response(
    side: str,
    opponents: list[Member],
    weights: np.ndarray,
    config: EngagementConfig,
    args: Args,
    seed,
    steps_total: int,
    init_network=None,
    on_progress: Callable[[int], None] | None = None,
) -> dict:
    """A DQN best response for ``side`` against the mixture ``weights`` over ``opponents``.

    Every game draws its opponent from the mixture at each (re)start. The evaluated network
    (the Polyak average, or the online one) is scored against the mixture on the validation
    suite every ``eval_every`` transitions; the best is returned. ``init_network`` warm-starts
    the online and target networks. Returns ``{"network", "utility", "log"}`` (utility: the
    learner's expected payoff on the validation suite, its own sign)."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(int(rng.integers(2**31)))
    n_actions = 10 if side == "blue" else red_action_values(config)[0]
    turns = red_action_values(config)[1] if side == "red" else None
    if init_network is not None:
        q_network = copy.deepcopy(init_network).train()
    else:
        q_network = model.QNetwork("signed", args.hidden, n_actions=n_actions)
    target_network = copy.deepcopy(q_network)
    eval_network = copy.deepcopy(q_network) if args.eval_ema > 0 else q_network
    optimizer = torch.optim.Adam(q_network.parameters(), lr=args.learning_rate, foreach=True)
    online, target, evaluated = (list(m.parameters()) for m in (q_network, target_network, eval_network))
    buffer = dqn.ReplayBuffer(args.buffer_size)
    collector = dqn.NStepCollector(args.num_games, args.n_step, args.gamma)
    val = validation_starts(args, config)
    weights = np.asarray(weights, np.float64) / np.sum(weights)
    sign = 1.0 if side == "blue" else -1.0
    own_win = kernel.Outcome.BLUE_WIN if side == "blue" else kernel.Outcome.RED_WIN
    their_win = kernel.Outcome.RED_WIN if side == "blue" else kernel.Outcome.BLUE_WIN

    n = args.num_games
    state = np.ascontiguousarray(dqn.probe_starts(rng, n, config, args.axis_share))
    t = np.zeros(n, np.int64)
    outcome = np.zeros(n, np.int8)
    assignment = rng.choice(len(opponents), n, p=weights)
    blue_obs, red_obs = kernel.observe(state)
    eps0 = args.start_epsilon if init_network is None else args.warm_epsilon
    best, best_network, log = None, copy.deepcopy(eval_network), []
    steps = updates = 0
    debt = 0.0
    next_eval = args.eval_every
    while steps < steps_total:
        own_obs, their_obs = (blue_obs, red_obs) if side == "blue" else (red_obs, blue_obs)
        epsilon = dqn.linear_schedule(eps0, args.end_epsilon, args.exploration_steps, steps)
        with torch.no_grad():
            actions = q_network(torch.from_numpy(own_obs.astype(np.float32))).argmax(1).numpy()
        explore = rng.random(n) < epsilon
        actions = np.where(explore, rng.integers(0, n_actions, n), actions).astype(np.int64)
        obs = own_obs.copy()
        other = mixed_actions(opponents, assignment, their_obs)
        if side == "blue":
            blue_a, red_a = actions, other
        else:
            blue_a = other.astype(np.int64)
            red_a = turns[actions] if turns is not None else actions.astype(np.float64)
        kernel.step_actions_inplace(
            state, t, outcome, blue_a, config, red_turn=red_a, blue_obs=blue_obs, red_obs=red_obs
        )
        decided = (outcome != kernel.Outcome.NONE) & (outcome != kernel.Outcome.DRAW)
        truncated = outcome == kernel.Outcome.DRAW
        reward = np.where(outcome == their_win, args.loss_reward, outcome == own_win).astype(np.float32)
        new_obs = blue_obs if side == "blue" else red_obs
        batch = collector.push(obs, actions, reward, new_obs, decided, truncated)
        buffer.add(*batch)
        keep = dqn.off_the_tail(batch[0])
        o, a, ret, o2, disc = (x[keep] for x in batch)
        buffer.add(dqn.mirror_obs(o), mirror_actions(a, side, config), ret, dqn.mirror_obs(o2), disc)
        steps += n

        done = np.flatnonzero(decided | truncated)
        if done.size:
            state[done] = dqn.probe_starts(rng, done.size, config, args.axis_share)
            assignment[done] = rng.choice(len(opponents), done.size, p=weights)
            t[done] = 0
            outcome[done] = 0
            blue_obs, red_obs = kernel.observe(state)

        if steps >= args.learning_starts:
            debt += n / args.train_frequency
            while debt >= 1.0:
                debt -= 1.0
                loss = dqn.td_loss(q_network, target_network, buffer.sample(args.batch_size, rng), True)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                updates += 1
                dqn.soft_update(target, online, args.tau)
                if args.eval_ema > 0:
                    dqn.soft_update(evaluated, online, args.eval_ema)

        if steps >= next_eval or steps >= steps_total:
            next_eval += args.eval_every
            learner = member_of(eval_network, side, "candidate", config)
            u, win_steps = mixture_utility(learner, opponents, weights, val, config)
            eval_network.train()
            key = (sign * u, -(win_steps if math.isfinite(win_steps) else 1e9))
            row = {"steps": steps, "utility": sign * u, "win_steps": win_steps, "epsilon": epsilon}
            log.append(row)
            if best is None or key > best:
                best, best_network = key, copy.deepcopy(eval_network)
        if on_progress is not None:
            on_progress(n)
    return {"network": best_network.eval(), "utility": best[0], "log": log}


# ===================================================================== meta-strategies
def nash(payoff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A Nash equilibrium of the zero-sum game ``payoff`` (blue, the row player, maximises)."""
    from gs_marl.gametheory import solve_matrix_game

    eq = solve_matrix_game(payoff)
    return np.asarray(eq.row, float), np.asarray(eq.col, float)


def uniform(payoff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m, k = payoff.shape
    return np.full(m, 1.0 / m), np.full(k, 1.0 / k)


def latest(payoff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m, k = payoff.shape
    return np.eye(m)[-1], np.eye(k)[-1]


META_SOLVERS = {"nash": nash, "uniform": uniform, "latest": latest}


def anchored(red_meta: np.ndarray, anchor: float) -> np.ndarray:
    """Blue's oracle mixture: red's meta-strategy with a share ``anchor`` moved to red's first
    pool member, the greedy shooter."""
    out = (1.0 - anchor) * np.asarray(red_meta, float)
    out[0] += anchor
    return out


def payoff_starts(args: Args, config: EngagementConfig) -> np.ndarray:
    """The fixed suite of the payoff matrix: ``fair(payoff_size, payoff_seed)`` + canonical 80."""
    fair = suites.to_states(suites.fair(args.payoff_size, args.payoff_seed, config=config))
    return np.concatenate([fair, suites.to_states(suites.canonical())])


def extend_payoff(payoff, blues, reds, starts, config) -> np.ndarray:
    """The matrix over the pools with the entries of ``payoff`` kept and the new ones played."""
    out = np.full((len(blues), len(reds)), np.nan)
    out[: payoff.shape[0], : payoff.shape[1]] = payoff
    for i, b in enumerate(blues):
        for j, r in enumerate(reds):
            if np.isnan(out[i, j]):
                out[i, j] = utility(play_pair(b, r, starts, config))
    return out


# ===================================================================== snapshots
SNAPSHOT_POLICY = HERE / "snapshot_policy.py"


def snapshot_name(args: Args, side: str, iteration: int) -> str:
    """The board name (and folder) of a run's snapshot: the side, the run's seed and the
    iteration (``selfplay_blue_s0_it3``), never a shipped entry's name (``selfplay_blue``)."""
    return f"selfplay_{side}_s{args.seed}_it{iteration}"


def write_snapshot(directory: Path, member: Member, config_name: str, description: str) -> Path:
    """A submission directory, written by :func:`gs_marl.submissions.writing.write_submission`
    (not checked: the payoff matrix has just played it): submission.toml, policy.py
    (``snapshot_policy.py``), model.py (``baselines/dqn/model.py``, the network's one source)
    and weights.pt."""
    directory = Path(directory)
    net = member.network
    turns = getattr(member.policy, "turns", None)
    preset, variant = (config_name, None) if config_name in PRESETS else ("reference", config_name)
    with tempfile.TemporaryDirectory() as scratch:
        weights = Path(scratch) / "weights.pt"  # the name torch records in the archive
        torch.save(
            {
                "spec": net.spec(),
                "n_actions": int(net.head.out_features),
                "side": member.side,
                "turns": None if turns is None else [float(x) for x in turns],
                "state_dict": net.state_dict(),
            },
            weights,
        )
        return write_submission(
            directory,
            name=directory.name,
            policy_file=SNAPSHOT_POLICY,
            side=member.side,
            weights=weights,
            files=[Path(model.__file__)],
            description=description,
            authors=["gs-marl user"],  # a run's snapshot is its user's, not the shipped entry's
            preset=preset,
            variant=variant,
            overwrite=True,
            check=False,
        )


# ===================================================================== the loop
def canonical_wins(blue: Member, red: Member, config, side: str) -> int:
    out = play_pair(blue, red, suites.to_states(suites.canonical()), config)
    return int(np.sum(out == (kernel.Outcome.BLUE_WIN if side == "blue" else kernel.Outcome.RED_WIN)))


def exploit_losses(blue: Member, config: EngagementConfig, args: Args) -> tuple[float, float]:
    """Canonical cases the newest blue loses to the best-response red search of
    :func:`gs_marl.exploit.best_response` (its default moves and grid, at most
    ``exploit_max_states`` states per start per step) and the mean steps of red's wins. The
    snapshots are stateless, so every line found is what the policy does in play."""
    from gs_marl.exploit import SearchSettings, best_response

    settings = SearchSettings(max_states=args.exploit_max_states)
    result = best_response(suites.to_states(suites.canonical()), blue.policy, config, "blue", settings)
    steps = np.asarray([line.steps for line in result.lines if line.steps is not None], float)
    return float(steps.size), float(steps.mean()) if steps.size else float("nan")


def run(
    args: Args,
    out: Path,
    progress: Callable[[int], None] | None = None,
    log_row: Callable[[dict], None] | None = None,
) -> dict:
    """Grow both pools for ``args.iterations`` (or until the budget); write the snapshots,
    ``log.csv`` rows (via ``log_row``) and return ``{"rows", "payoff", "blues", "reds"}``."""
    check_args(args)
    torch.set_num_threads(args.torch_threads)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    config = engagement(args.preset)
    out = Path(out)
    start = time.perf_counter()
    starts = payoff_starts(args, config)
    solve = META_SOLVERS[args.meta]
    reds = scripted_reds(config)
    dqn_blue = shipped_dqn() if config.red_actions == "turn" else None
    seeds = np.random.SeedSequence(args.seed)

    def oracle(side, opponents, weights, init, label):
        steps = args.oracle_steps if init is not None and args.warm_start else args.first_oracle_steps
        init = init if args.warm_start else None
        return train_best_response(
            side, opponents, weights, config, args, seeds.spawn(1)[0], steps, init, progress
        )

    if args.blue_start == "dqn":
        blues = [shipped_dqn()]
    else:
        first = oracle("blue", reds, np.full(len(reds), 1.0 / len(reds)), None, "blue_00")
        blues = [member_of(first["network"], "blue", "blue_00", config)]
    payoff = extend_payoff(np.zeros((0, 0)), blues, reds, starts, config)
    rows = []
    for it in range(1, args.iterations + 1):
        elapsed = time.perf_counter() - start
        if args.budget_minutes > 0 and it > 1:
            per_iteration = elapsed / (it - 1)
            if elapsed + per_iteration > 60 * args.budget_minutes:
                break
        blue_meta, red_meta = solve(payoff)
        value = float(blue_meta @ payoff @ red_meta)
        last_red = next((m.network for m in reversed(reds) if m.network is not None), None)
        last_blue = blues[-1].network
        red_br = oracle("red", blues, blue_meta, last_red, f"red_{it:02d}")
        blue_br = oracle("blue", reds, anchored(red_meta, args.blue_anchor), last_blue, f"blue_{it:02d}")
        new_red = member_of(red_br["network"], "red", f"red_{it:02d}", config)
        new_blue = member_of(blue_br["network"], "blue", f"blue_{it:02d}", config)
        old_shape = payoff.shape
        blues.append(new_blue)
        reds.append(new_red)
        payoff = extend_payoff(payoff, blues, reds, starts, config)
        blue_gain = float(payoff[-1, : old_shape[1]] @ red_meta) - value
        red_gain = value - float(blue_meta @ payoff[: old_shape[0], -1])
        next_blue, next_red = solve(payoff)
        greedy = reds[0]
        row = {
            "iteration": it,
            "seconds": time.perf_counter() - start,
            "meta_value": value,
            "blue_gain": blue_gain,
            "red_gain": red_gain,
            "nash_conv": blue_gain + red_gain,
            "new_meta_value": float(next_blue @ payoff @ next_red),
            "blue_canonical_vs_greedy": canonical_wins(new_blue, greedy, config, "blue"),
            "red_canonical_vs_dqn": (
                canonical_wins(dqn_blue, new_red, config, "red") if dqn_blue is not None else -1
            ),
            "blue_meta": " ".join(f"{x:.4f}" for x in next_blue),
            "red_meta": " ".join(f"{x:.4f}" for x in next_red),
            "payoff": ";".join(" ".join(f"{x:.4f}" for x in r) for r in payoff),
            "blue_names": " ".join(m.name for m in blues),
            "red_names": " ".join(m.name for m in reds),
        }
        if args.exploit_every and it % args.exploit_every == 0:
            row["blue_exploit_losses"], row["blue_exploit_steps"] = exploit_losses(new_blue, config, args)
        else:
            row["blue_exploit_losses"], row["blue_exploit_steps"] = float("nan"), float("nan")
        row["seconds_with_exploit"] = time.perf_counter() - start
        desc = f"PSRO self-play ({args.preset}, seed {args.seed}, meta {args.meta}) iteration {it}"
        write_snapshot(out / "pool" / snapshot_name(args, "blue", it), new_blue, args.preset, desc)
        write_snapshot(out / "pool" / snapshot_name(args, "red", it), new_red, args.preset, desc)
        rows.append(row)
        if log_row is not None:
            log_row(row)
    return {"rows": rows, "payoff": payoff, "blues": blues, "reds": reds, "args": asdict(args)}
