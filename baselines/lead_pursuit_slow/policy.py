"""Lead pursuit at slow speed: aim at red's straight-line intercept point (`gs_marl.policies.LeadPursuit`; the law is in its docstring)."""

from gs_marl.policies import LeadPursuit


def make_policy():
    return LeadPursuit(speed="slow")
