"""Proportional navigation (gain 3) at fast speed, pure pursuit when red is abeam or behind (`gs_marl.policies.ProportionalNavigation`; the law is in its docstring)."""

from gs_marl.policies import ProportionalNavigation


def make_policy():
    return ProportionalNavigation(gain=3.0, speed="fast")
