"""pytest plugin (entry point ``pytest11: gs_marl``): ``pytest --gs-policy SPEC``.

With ``--gs-policy SPEC`` the plugin adds the acceptance checks of ``gs-marl submit`` as
collected tests, so the command answers "will it be accepted?" on its own (no test file
needed)::

    gs-policy[SPEC]::load                       the spec loads in the sandbox (manifest, entry
                                                point, side blue)
    gs-policy[SPEC]::play[TRACK]                two sandboxed plays of the track run to the end
                                                (no error, time limit, board change or process
                                                left behind)
    gs-policy[SPEC]::actions[TRACK]             every action was valid
    gs-policy[SPEC]::determinism[TRACK]         the plays agree, in one process and across two
                                                (different PYTHONHASHSEED)

``--gs-tracks`` narrows the tracks (comma-separated; default ``all``: every track submit
scores). With ``--gs-policy`` pytest runs these checks and the tests that use the fixtures
below, nothing else, wherever it is invoked: a test file that never names a ``gs_policy``
fixture is not collected, and a collected test that uses none is deselected (run from the
folder above a clone, it used to run the clone's own suite too). A failure is reported as the sandbox's verdict; the checks of a track that cannot
be reached (its play failed) are skipped with the reason.

For users who write their own tests, the fixtures stay: ``gs_policy_spec`` (the SPEC; tests
using it are skipped without the option), ``gs_policy`` (the policy loaded from it, in this
process) and ``gs_policy_valid`` (the verdict of the submit validation; the test fails
unless VALID). See :mod:`gs_marl.testing`.
"""

from __future__ import annotations

import pytest

from gs_marl.scoring.tracks import board_tracks, get_track
from gs_marl.submissions.loading import load_policy
from gs_marl.testing import check_policy, load_in_sandbox

#: Which acceptance item reports a failed check (Verdict.check); any other is the play's.
_ITEM_OF_CHECK = {"actions": "actions", "determinism": "determinism"}


def pytest_addoption(parser) -> None:
    group = parser.getgroup("gs_marl", "gs-marl submission checks")
    group.addoption(
        "--gs-policy",
        action="store",
        default=None,
        metavar="SPEC",
        help="run the gs-marl acceptance checks on SPEC (package.module:attr, "
        "FILE.py[:attr] or a submission directory) and give it to the "
        "gs_policy fixtures",
    )
    group.addoption(
        "--gs-tracks",
        action="store",
        default="all",
        metavar="T[,T]",
        help="tracks the acceptance checks play (comma-separated; default 'all': "
        "every track gs-marl submit scores)",
    )


def _tracks(config) -> list[str]:

    option = config.getoption("--gs-tracks")
    if option == "all":
        return list(board_tracks())
    return [t.strip() for t in option.split(",") if t.strip()]


class AcceptanceFailure(Exception):
    """A rejected check; its text is the sandbox's verdict."""


class AcceptanceItem(pytest.Item):
    """One acceptance check of ``--gs-policy SPEC`` (see the module docstring)."""

    def __init__(self, *, spec: str, check: str, track: str | None, results: dict, **kwargs):
        super().__init__(**kwargs)
        self.spec, self.check, self.track, self.results = spec, check, track, results

    def runtest(self) -> None:

        if self.check == "load":
            verdict = self.results.setdefault("load", load_in_sandbox(self.spec))
            if not verdict.ok:
                raise AcceptanceFailure(f"{self.spec} does not load: {verdict}")
            return
        loaded = self.results.get("load")
        if loaded is not None and not loaded.ok:
            pytest.skip("not reached: the submission does not load")
        verdict = self._track_verdict()
        owner = _ITEM_OF_CHECK.get(verdict.check, "play") if not verdict.ok else None
        if owner == self.check:
            raise AcceptanceFailure(f"{self.spec} would be rejected: {verdict}")
        order = ("play", "actions", "determinism")
        if owner is not None and order.index(owner) < order.index(self.check):
            pytest.skip(f"not reached: the {owner} check of track {self.track} failed")

    def _track_verdict(self):

        key = ("track", self.track)
        if key not in self.results:
            self.results[key] = check_policy(self.spec, [self.track])
        return self.results[key]

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, AcceptanceFailure):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.path, None, self.name


#: the fixtures a user's own check of the policy asks for
FIXTURES = ("gs_policy", "gs_policy_spec", "gs_policy_valid")


def pytest_ignore_collect(collection_path, config):
    """Under ``--gs-policy``, collect only the test files that name a ``gs_policy`` fixture
    (and walk folders): another project's suite is neither imported nor run."""
    if not config.getoption("--gs-policy") or collection_path.is_dir():
        return None
    if collection_path.suffix == ".py":
        try:
            if "gs_policy" in collection_path.read_text(errors="replace"):
                return None
        except OSError:
            return None
    return True


@pytest.hookimpl(tryfirst=True)  # before -k/-m deselection, so those select checks too
def pytest_collection_modifyitems(session, config, items) -> None:
    spec = config.getoption("--gs-policy")
    if not spec:
        return
    others = [i for i in items if not set(FIXTURES) & set(getattr(i, "fixturenames", ()))]
    if others:
        config.hook.pytest_deselected(items=others)
        items[:] = [i for i in items if i not in others]

    tracks = _tracks(config)
    for name in tracks:
        get_track(name)  # an unknown track is a usage error, before anything runs
    results: dict = {}
    prefix = f"gs-policy[{spec}]"

    def item(name: str, check: str, track: str | None):
        return AcceptanceItem.from_parent(
            session,
            name=name,
            nodeid=f"{prefix}::{name}",
            spec=spec,
            check=check,
            track=track,
            results=results,
        )

    items.append(item("load", "load", None))
    for track in tracks:
        for check in ("play", "actions", "determinism"):
            items.append(item(f"{check}[{track}]", check, track))


@pytest.fixture(scope="session")
def gs_policy_spec(request) -> str:
    spec = request.config.getoption("--gs-policy")
    if not spec:
        pytest.skip("no --gs-policy SPEC given")
    return spec


@pytest.fixture(scope="session")
def gs_policy(gs_policy_spec):

    return load_policy(gs_policy_spec)


@pytest.fixture(scope="session")
def gs_policy_valid(request, gs_policy_spec):
    """The verdict of the submit validation; the test fails unless it is VALID."""

    verdict = check_policy(gs_policy_spec, _tracks(request.config))
    if not verdict.ok:
        pytest.fail(f"{gs_policy_spec} would be rejected: {verdict}", pytrace=False)
    return verdict
