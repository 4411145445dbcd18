"""Stable-Baselines3 DQN or PPO on the engagement, blue or red, then onto the board.

    python examples/sb3_train.py --algo dqn --side blue --steps 200000 --out runs/sb3_dqn_blue
    python examples/sb3_train.py --algo ppo --side red --steps 200000 --out runs/sb3_ppo_red
    gs-marl submit runs/sb3_dqn_blue          # the directory it leaves is a ready submission

Trains on N games stepped in one kernel call (``--vec native``:
:class:`gs_marl.integrations.sb3.GreedyShooterSB3VecEnv`), or on SB3's ``make_vec_env`` over
the Gymnasium env (``--vec gymnasium``: ``gs_marl/GreedyShooter-v0`` for blue,
``gs_marl/GreedyShooterRed-v0`` for red), writes OUT as a submission directory
(:func:`gs_marl.integrations.sb3.write_sb3_submission`) and scores it on the canonical suite
as ``gs-marl evaluate OUT`` does. Blue learns against the greedy shooter, red against
``BrakeAndTurn`` (the red env's default blue); ``--red-actions discrete`` gives red the
9-turn discrete form (the ``red-discrete`` variant), which DQN needs. ``--smoke`` is a run of
a few seconds (the test suite's). Needs ``pip install "gs-marl[sb3]"``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gs_marl.integrations import require


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=["dqn", "ppo"], default="ppo")
    p.add_argument("--side", choices=["blue", "red"], default="blue")
    p.add_argument("--red-actions", choices=["turn", "discrete"], default=None, help="red's action form")
    p.add_argument("--vec", choices=["native", "gymnasium"], default="native", help="which VecEnv")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=200_000, help="env transitions to train on")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="the submission directory (default runs/sb3_ALGO_SIDE)")
    p.add_argument("--name", default=None, help="board name (default sb3-ALGO-SIDE-seedN)")
    p.add_argument("--smoke", action="store_true", help="a run of a few seconds")
    args = p.parse_args(argv)
    if args.red_actions is None:
        args.red_actions = "discrete" if args.algo == "dqn" and args.side == "red" else "turn"
    if args.algo == "dqn" and args.side == "red" and args.red_actions != "discrete":
        p.error("DQN needs discrete actions: red learns with --red-actions discrete")
    if args.smoke:
        args.steps, args.num_envs = 1024, 8
    args.out = Path(args.out or f"runs/sb3_{args.algo}_{args.side}")
    args.name = args.name or f"sb3-{args.algo}-{args.side}-seed{args.seed}"
    return args


def make_env(args):
    overrides = {"red_actions": args.red_actions} if args.red_actions == "discrete" else {}
    if args.vec == "native":
        from gs_marl.integrations.sb3 import GreedyShooterSB3VecEnv

        return GreedyShooterSB3VecEnv(args.num_envs, side=args.side, seed=args.seed, **overrides)
    from stable_baselines3.common.env_util import make_vec_env

    import gs_marl  # noqa: F401  (registers the ids)

    env_id = "gs_marl/GreedyShooter-v0" if args.side == "blue" else "gs_marl/GreedyShooterRed-v0"
    return make_vec_env(env_id, n_envs=args.num_envs, seed=args.seed, env_kwargs=overrides)


def make_model(args, env):
    sb3 = require("stable_baselines3", "examples/sb3_train.py")
    common = dict(seed=args.seed, device="cpu", verbose=0)
    if args.algo == "ppo":
        n_steps = 32 if args.smoke else 128
        return sb3.PPO("MlpPolicy", env, n_steps=n_steps, batch_size=256, gamma=0.98, **common)
    return sb3.DQN(
        "MlpPolicy",
        env,
        learning_starts=256 if args.smoke else 5_000,
        buffer_size=100_000,
        exploration_fraction=0.3,
        train_freq=1,
        gradient_steps=1,
        target_update_interval=1_000,
        gamma=0.98,
        **common,
    )


def main(argv=None) -> int:
    args = parse_args(argv)
    require("stable_baselines3", "examples/sb3_train.py")
    torch = require("torch", "examples/sb3_train.py")
    torch.set_num_threads(1)
    from gs_marl import cli
    from gs_marl.integrations.sb3 import write_sb3_submission

    env = make_env(args)
    model = make_model(args, env)
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    seconds = time.perf_counter() - start
    print(f"trained {args.algo} ({args.side}, {args.vec} VecEnv) for {args.steps} steps in {seconds:.1f} s")
    variant = "red-discrete" if args.red_actions == "discrete" else None
    directory = write_sb3_submission(
        args.out,
        model,
        name=args.name,
        side=args.side,
        variant=variant,
        description=f"Stable-Baselines3 {args.algo.upper()} ({args.side}, {args.steps} steps, seed {args.seed})",
        overwrite=True,
    )
    print(f"submission: {directory} (gs-marl submit {directory})")
    if args.side == "blue":  # a red submission is scored against the board's blues by gs-marl submit
        evaluate = ["evaluate", str(directory)]
        return cli.main(evaluate + (["--variant", variant] if variant else []))
    import gs_marl
    from gs_marl import rollout, suites
    from gs_marl.policies import BrakeAndTurn

    config = gs_marl.get_variant(variant or "reference").config()
    red = gs_marl.load_policy(directory, side="red")
    out = rollout.play(suites.canonical(), BrakeAndTurn(config=config), config, red=red)
    wins = int((out.outcome == gs_marl.Outcome.RED_WIN).sum())
    print(f"red wins {wins}/80 canonical cases against BrakeAndTurn (its training opponent)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
