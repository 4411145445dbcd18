"""Blue plays red's own law: pure pursuit, turning toward red as far as it can, at fast speed.

Blue's turns are snapped to its five actions for the ``reference`` preset's turn step
(pi/24); on the ``paper`` track the same indices mean twice the turn, as for any policy
trained on one preset and scored on another.
"""

from gs_marl.policies import GreedyShooter


def make_policy():
    return GreedyShooter(side="blue", preset="reference", speed="fast")
