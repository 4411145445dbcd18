"""RLlib (new API stack): blue and red as two policies learning against each other.

    python examples/rllib_selfplay.py --iterations 20
    python examples/rllib_selfplay.py --smoke        # two small iterations (the test suite's)

The PettingZoo ``gs_marl.parallel_env()`` under RLlib's ``ParallelPettingZooEnv``; the
``policy_mapping_fn`` sends ``blue_0`` to the module ``blue`` (``Discrete(10)``) and ``red_0``
to ``red`` (the continuous turn, ``Box(-R, R, (1,))``), and PPO trains both on every
iteration, each against the other as it is now (RLlib's learned-vs-learned pattern). Each
iteration prints both modules' mean episode return (zero-sum rewards: +1 win, -1 loss). At
the end both modules are played as gs-marl policies on the canonical suite: blue against
the greedy shooter, and blue against the learned red.

RLlib's wrapper renders with ``par_env.render(self.render_mode)``, but a PettingZoo env's
``render()`` takes no argument (the mode is fixed at construction): the wrapper below
renders without one. Needs ``pip install "gs-marl[rllib]"``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from gs_marl.integrations import require

ENV_NAME = "gs_marl_parallel"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--batch", type=int, default=4000, help="env steps per iteration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--smoke", action="store_true", help="two small iterations")
    args = p.parse_args(argv)
    if args.smoke:
        args.iterations, args.batch = 2, 400
    return args


def make_env(env_config: dict):
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import gs_marl

    class GreedyShooterRLlibEnv(ParallelPettingZooEnv):
        def render(self):
            return self.par_env.render()

    return GreedyShooterRLlibEnv(gs_marl.parallel_env(**env_config))


def policy_of(agent_id, episode=None, **kwargs) -> str:
    """``blue_0`` -> module ``blue``, ``red_0`` -> ``red``."""
    return agent_id.split("_")[0]


def build_config(args):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"preset": "reference", "reward_scheme": "zero_sum"})
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .multi_agent(policies={"blue", "red"}, policy_mapping_fn=policy_of)
        .rl_module(
            model_config=DefaultModelConfig(fcnet_hiddens=[64, 64]),
            rl_module_spec=MultiRLModuleSpec(rl_module_specs={"blue": RLModuleSpec(), "red": RLModuleSpec()}),
        )
        .training(
            train_batch_size_per_learner=args.batch,
            minibatch_size=min(args.batch, 500),
            num_epochs=5,
            gamma=0.98,
            lr=3e-4,
        )
        .debugging(seed=args.seed)
    )


class ModulePolicy:
    """An RLlib module as a gs-marl policy: the most probable action for every row (blue: an
    index of ``Discrete(10)``; red: the Gaussian's mean turn, clipped to the limit)."""

    def __init__(self, module, side: str, limit: float = 0.0) -> None:
        self.module, self.side, self.limit = module, side, limit

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)})
        logits = out["action_dist_inputs"].numpy()
        if self.side == "blue":
            return logits.argmax(1).astype(np.int64)
        return np.clip(logits[:, 0].astype(np.float64), -self.limit, self.limit)


def main(argv=None) -> int:
    args = parse_args(argv)
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    ray = require("ray", "examples/rllib_selfplay.py")
    torch = require("torch", "examples/rllib_selfplay.py")
    torch.set_num_threads(1)
    from ray.tune.registry import register_env

    import gs_marl
    from gs_marl import rollout, suites

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        register_env(ENV_NAME, make_env)
        algo = build_config(args).build_algo()
        start = time.perf_counter()
        for i in range(args.iterations):
            result = algo.train()
            returns = result["env_runners"].get("module_episode_returns_mean", {})
            print(
                f"iteration {i + 1}: {result['num_env_steps_sampled_lifetime']} steps, "
                f"blue return {returns.get('blue', float('nan')):+.3f}, "
                f"red return {returns.get('red', float('nan')):+.3f}  [{time.perf_counter() - start:.1f} s]"
            )
        config = gs_marl.make_config("reference")
        blue = ModulePolicy(algo.get_module("blue"), "blue")
        red = ModulePolicy(algo.get_module("red"), "red", config.red_turn_limit)
        canonical = suites.canonical()
        vs_greedy = rollout.play(canonical, blue, config)
        vs_learned = rollout.play(canonical, blue, config, red=red)
        blue_win = int(gs_marl.Outcome.BLUE_WIN)
        print(
            f"canonical: learned blue vs the greedy shooter {int((vs_greedy.outcome == blue_win).sum())}/80"
        )
        print(f"canonical: learned blue vs learned red {int((vs_learned.outcome == blue_win).sum())}/80")
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
