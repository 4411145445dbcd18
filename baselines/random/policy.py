"""The floor: blue picks one of its ten actions uniformly at random, from a seeded stream.

``reset()`` restarts the stream, so two plays of a suite are identical (the board checks).
"""

from gs_marl.policies import RandomPolicy


def make_policy():
    return RandomPolicy(side="blue", seed=0)
