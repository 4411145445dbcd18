"""The engagement's environments, thin views over :mod:`gs_marl.kernel`.

- :mod:`gs_marl.envs.parallel`: PettingZoo ``parallel_env()`` / ``env()`` (``blue_0`` vs ``red_0``)
- :mod:`gs_marl.envs.wrappers`: play one side with a policy, leave a one-agent ParallelEnv
- :mod:`gs_marl.envs.gymnasium_env`: Gymnasium ``GreedyShooterEnv`` (blue vs a scripted red)
- :mod:`gs_marl.envs.vector`: native ``GreedyShooterVectorEnv`` (N games per kernel call)
- :mod:`gs_marl.envs.red`: Gymnasium ``GreedyShooterRedEnv`` (red vs a blue policy) and its
  native ``GreedyShooterRedVectorEnv`` (blue asked once per step for all N games)
"""

from gs_marl.envs.parallel import GreedyShooterParallelEnv, env, parallel_env, raw_env

__all__ = ["GreedyShooterParallelEnv", "env", "parallel_env", "raw_env"]
