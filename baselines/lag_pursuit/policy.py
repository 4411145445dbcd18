"""Lag pursuit at fast speed: aim 3 steps behind red on its track (`gs_marl.policies.LagPursuit`; the law is in its docstring)."""

from gs_marl.policies import LagPursuit


def make_policy():
    return LagPursuit(speed="fast")
