"""pytest plugin (entry point ``pytest11: gs_marl``): ``pytest --gs-policy SPEC``.

Fixtures: ``gs_policy_spec`` (the SPEC given; tests using it are skipped without the
option) and ``gs_policy`` (the policy loaded from it). ``gs_policy_valid`` runs the submit
validation once per session on the headline track and fails the test with the verdict.
See :mod:`gs_marl.testing`.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser) -> None:
    group = parser.getgroup("gs_marl", "gs-marl submission checks")
    group.addoption("--gs-policy", action="store", default=None, metavar="SPEC",
                    help="a gs-marl policy spec (package.module:attr, FILE.py[:attr] or a "
                         "submission directory) for the gs_policy fixtures")
    group.addoption("--gs-tracks", action="store", default="canonical", metavar="T[,T]",
                    help="tracks gs_policy_valid checks (comma-separated; 'all' for every "
                         "board track, as submit does; default canonical)")


@pytest.fixture(scope="session")
def gs_policy_spec(request) -> str:
    spec = request.config.getoption("--gs-policy")
    if not spec:
        pytest.skip("no --gs-policy SPEC given")
    return spec


@pytest.fixture(scope="session")
def gs_policy(gs_policy_spec):
    from gs_marl.scoring.loading import load_policy

    return load_policy(gs_policy_spec)


@pytest.fixture(scope="session")
def gs_policy_valid(request, gs_policy_spec):
    """The verdict of the submit validation; the test fails unless it is VALID."""
    from gs_marl.testing import check_policy

    option = request.config.getoption("--gs-tracks")
    tracks = None if option == "all" else [t.strip() for t in option.split(",") if t.strip()]
    verdict = check_policy(gs_policy_spec, tracks)
    if not verdict.ok:
        pytest.fail(f"{gs_policy_spec} would be rejected: {verdict}", pytrace=False)
    return verdict
