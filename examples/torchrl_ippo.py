"""TorchRL: independent PPO (IPPO) for blue and red through ``PettingZooWrapper``.

    python examples/torchrl_ippo.py --iterations 30
    python examples/torchrl_ippo.py --smoke          # two small iterations (the test suite's)

``PettingZooWrapper`` over ``gs_marl.parallel_env()`` with an explicit ``group_map`` (the
groups ``blue`` = [``blue_0``] and ``red`` = [``red_0``]), so every key of a game's
TensorDict is per group: ``("blue", "observation")``, ``("red", "action")``,
``("blue", "reward")``, ``("red", "done")``. Red flies the discrete form (``red_actions=
"discrete"``: 9 turns over [-R, R]), so both groups have a categorical actor; each group has
its own actor, critic, GAE and clipped PPO loss (independent learners, each the other's
environment), and the rewards are zero-sum. Each iteration prints both groups' mean reward
per step and the games decided; at the end blue's actor plays the canonical suite against
the greedy shooter. Needs ``pip install "gs-marl[torchrl]"``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gs_marl.integrations import require

GROUPS = {"blue": ["blue_0"], "red": ["red_0"]}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--frames", type=int, default=2000, help="env steps per iteration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--smoke", action="store_true", help="two small iterations")
    args = p.parse_args(argv)
    if args.smoke:
        args.iterations, args.frames = 2, 400
    return args


def make_env(seed: int):
    from torchrl.envs import DoubleToFloat, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import gs_marl

    game = gs_marl.parallel_env(preset="reference", red_actions="discrete", reward_scheme="zero_sum")
    env = PettingZooWrapper(env=game, group_map=GROUPS, categorical_actions=True, use_mask=False, seed=seed)
    return TransformedEnv(env, DoubleToFloat())  # the observations are float64


def make_group(env, group: str):
    """The group's actor (a categorical policy), critic and clipped PPO loss."""
    import torch
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor, ValueOperator
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    obs_key, logits_key = (group, "observation"), (group, "logits")
    n_actions = env.full_action_spec[group, "action"].space.n

    def mlp(out: int) -> nn.Module:
        return nn.Sequential(nn.Linear(3, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, out))

    actor = ProbabilisticActor(
        TensorDictModule(mlp(n_actions), in_keys=[obs_key], out_keys=[logits_key]),
        in_keys={"logits": logits_key},
        out_keys=[(group, "action")],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=(group, "sample_log_prob"),
    )
    critic = ValueOperator(mlp(1), in_keys=[obs_key], out_keys=[(group, "state_value")])
    loss = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=0.01, normalize_advantage=True)
    loss.set_keys(
        reward=(group, "reward"),
        action=(group, "action"),
        sample_log_prob=(group, "sample_log_prob"),
        value=(group, "state_value"),
        done=(group, "done"),
        terminated=(group, "terminated"),
        advantage=(group, "advantage"),
        value_target=(group, "value_target"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.98, lmbda=0.95)
    return actor, loss, torch.optim.Adam(loss.parameters(), lr=3e-4)


class ActorPolicy:
    """A group's actor as a gs-marl policy: its most probable action for every row."""

    def __init__(self, actor, group: str) -> None:
        self.net, self.group = actor.module[0].module, group

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            logits = self.net(torch.as_tensor(obs, dtype=torch.float32))
        return logits.argmax(-1).numpy().astype(np.int64)


def main(argv=None) -> int:
    args = parse_args(argv)
    torch = require("torch", "examples/torchrl_ippo.py")
    require("torchrl", "examples/torchrl_ippo.py")
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    from tensordict.nn import TensorDictSequential

    try:  # TorchRL 0.11+ names the single-process collector Collector
        from torchrl.collectors import Collector
    except ImportError:
        from torchrl.collectors import SyncDataCollector as Collector

    import gs_marl
    from gs_marl import rollout, suites

    env = make_env(args.seed)
    groups = {group: make_group(env, group) for group in GROUPS}
    policy = TensorDictSequential(*(actor for actor, _, _ in groups.values()))
    collector = Collector(
        env, policy, frames_per_batch=args.frames, total_frames=args.frames * args.iterations
    )
    start = time.perf_counter()
    for i, data in enumerate(collector):
        figures = []
        for group, (_, loss, optimizer) in groups.items():
            with torch.no_grad():
                loss.value_estimator(
                    data, params=loss.critic_network_params, target_params=loss.target_critic_network_params
                )
            flat = data.reshape(-1)
            for _ in range(4):  # epochs
                for idx in torch.randperm(flat.numel()).split(max(flat.numel() // 4, 1)):
                    terms = loss(flat[idx])
                    total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
                    optimizer.zero_grad()
                    total.backward()
                    torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                    optimizer.step()
            figures.append(f"{group} reward/step {data['next', group, 'reward'].mean().item():+.4f}")
        collector.update_policy_weights_()
        decided = int((data["next", "blue", "reward"] != 0).sum())
        print(
            f"iteration {i + 1}: {', '.join(figures)}, {decided} games decided  [{time.perf_counter() - start:.1f} s]"
        )
    collector.shutdown()

    config = gs_marl.make_config("reference", red_actions="discrete")
    blue = ActorPolicy(groups["blue"][0], "blue")
    out = rollout.play(suites.canonical(), blue, config)
    wins = int((out.outcome == gs_marl.Outcome.BLUE_WIN).sum())
    print(f"canonical: blue's actor vs the greedy shooter (discrete red form) {wins}/80")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
