"""Policies: the batched protocol and scripted policies (greedy shooter, pursuit laws, random)."""

from gs_marl.policies.base import (
    PerObservationPolicy,
    Policy,
    as_policy,
    policy_side,
    reset_policy,
)
from gs_marl.policies.pursuit import (
    BrakeAndTurn,
    LagPursuit,
    LeadPursuit,
    LeadPursuitRed,
    ProportionalNavigation,
    PurePursuit,
)
from gs_marl.policies.scripted import GreedyShooter, RandomPolicy

__all__ = [
    "BrakeAndTurn",
    "LagPursuit",
    "LeadPursuit",
    "LeadPursuitRed",
    "ProportionalNavigation",
    "PurePursuit",
    "GreedyShooter",
    "PerObservationPolicy",
    "Policy",
    "RandomPolicy",
    "as_policy",
    "policy_side",
    "reset_policy",
]
