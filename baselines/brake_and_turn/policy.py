"""Brake and turn: slow-speed lead pursuit, fast only to close from behind red (`gs_marl.policies.BrakeAndTurn`; the law is in its docstring)."""

from gs_marl.policies import BrakeAndTurn


def make_policy():
    return BrakeAndTurn()
