"""A scripted red submission: lead pursuit (`gs_marl.policies.LeadPursuitRed`)."""

from gs_marl.policies import LeadPursuitRed


def make_policy():
    return LeadPursuitRed()
