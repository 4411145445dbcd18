"""Pure pursuit at slow speed: nose on red, snapped to blue's turns (`gs_marl.policies.PurePursuit`; the law is in its docstring)."""

from gs_marl.policies import PurePursuit


def make_policy():
    return PurePursuit(speed="slow")
