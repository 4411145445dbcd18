"""The engagement's environments, thin views over :mod:`gs_marl.kernel`.

- :mod:`gs_marl.envs.parallel`: PettingZoo ``parallel_env()`` / ``env()`` (``blue_0`` vs ``red_0``)
- :mod:`gs_marl.envs.wrappers`: play one side with a policy, leave a one-agent ParallelEnv
- :mod:`gs_marl.envs.gymnasium_env`: Gymnasium ``GreedyShooterEnv`` (blue vs a scripted red)
- :mod:`gs_marl.envs.vector`: native ``GreedyShooterVectorEnv`` (N games per kernel call)
"""

from gs_marl.envs.parallel import GreedyShooterParallelEnv, env, parallel_env, raw_env

__all__ = ["GreedyShooterParallelEnv", "env", "parallel_env", "raw_env"]
