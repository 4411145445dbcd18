"""gs_marl.testing and the pytest plugin: the checks users run on their own work."""

import textwrap
from pathlib import Path

import pytest

from gs_marl import make_config
from gs_marl.testing import assert_policy_valid, check_env, check_policy

pytest_plugins = ["pytester"]


def test_check_policy_is_the_submit_validation(tmp_path):
    assert check_policy("baselines/pure_pursuit", tracks=["canonical"]).ok
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy as np\ndef policy(obs):\n    return np.nan\n")
    verdict = check_policy(str(bad), tracks=["canonical"], sandboxed=False)
    assert verdict.status == "INVALID" and verdict.case == 1
    with pytest.raises(AssertionError, match="would be rejected: INVALID"):
        assert_policy_valid(str(bad), tracks=["canonical"])


def test_check_env_on_a_custom_configuration():
    cfg = make_config("paper", red_speed=0.12, max_steps=30, reward_scheme="zero_sum")
    passed = check_env(cfg, num_cycles=60)
    assert passed == [
        "pettingzoo.parallel_api_test",
        "pettingzoo.api_test",
        "gymnasium.check_env",
        "vector env round",
    ]
    assert check_env({"targeting_range": 0.3}, num_cycles=20, max_steps=10)


def test_pytest_plugin_option_and_fixtures(pytester):
    pytester.makepyfile(
        test_mine=textwrap.dedent("""
        def test_loaded(gs_policy, gs_policy_spec):
            assert gs_policy_spec.endswith("pure_pursuit")
            assert gs_policy.act([[0.5, 0.0, 0.0]]).shape == (1,)

        def test_valid(gs_policy_valid):
            assert gs_policy_valid.ok
    """)
    )
    spec = str(Path(__file__).resolve().parents[1] / "baselines" / "pure_pursuit")
    result = pytester.runpytest("--gs-policy", spec, "--gs-tracks", "canonical", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=2 + 4)  # the user's two tests and the acceptance checks
    skipped = pytester.runpytest("-p", "no:cacheprovider")
    skipped.assert_outcomes(skipped=2)


def test_gs_policy_runs_only_the_policys_checks_wherever_invoked(pytester):
    """Issue 30, item 5: run from the folder above a clone, `pytest --gs-policy FILE` also
    ran the clone's own suite. Now only the checks and the tests using the fixtures run."""
    pytester.makepyfile(
        test_mine="def test_loaded(gs_policy):\n    assert gs_policy\n\ndef test_plain():\n    assert True\n",
        test_unrelated="def test_other():\n    assert True\n",
    )
    clone_tests = pytester.mkdir("clone").joinpath("tests")
    clone_tests.mkdir()
    (clone_tests / "test_suite.py").write_text("def test_of_the_clone():\n    assert False\n")
    spec = str(Path(__file__).resolve().parents[1] / "baselines" / "pure_pursuit")
    result = pytester.runpytest("--gs-policy", spec, "--gs-tracks", "canonical", "-p", "no:cacheprovider")
    # test_unrelated and the clone's suite are not collected; test_plain is, and uses no fixture
    result.assert_outcomes(passed=1 + 4, deselected=1)
    assert "test_of_the_clone" not in result.stdout.str()


def test_pytest_plugin_runs_the_acceptance_checks_itself(pytester):
    """No test file: `pytest --gs-policy SPEC` collects the checks, named, and fails with
    the verdict (it used to collect nothing and exit 5)."""
    spec = str(Path(__file__).resolve().parents[1] / "baselines" / "pure_pursuit")
    good = pytester.runpytest(
        "--gs-policy", spec, "--gs-tracks", "canonical,paper", "-v", "-p", "no:cacheprovider"
    )
    good.assert_outcomes(passed=7)
    good.stdout.fnmatch_lines(
        [
            "*::load PASSED*",
            "*::play?canonical? PASSED*",
            "*::actions?paper? PASSED*",
            "*::determinism?paper? PASSED*",
        ]
    )
    bad = pytester.path / "rounds.py"
    bad.write_text("def policy(obs):\n    return 2.7\n")
    rejected = pytester.runpytest(
        "--gs-policy", str(bad), "--gs-tracks", "canonical", "-p", "no:cacheprovider"
    )
    rejected.assert_outcomes(passed=2, failed=1, skipped=1)
    rejected.stdout.fnmatch_lines(
        ["*would be rejected: INVALID (track canonical, case 1, step 1)*returned 2.7 (float)*"]
    )
    assert rejected.ret == 1
    broken = pytester.path / "broken.py"
    broken.write_text("raise ImportError('no such weights')\n")
    failed = pytester.runpytest(
        "--gs-policy", str(broken), "--gs-tracks", "canonical", "-p", "no:cacheprovider"
    )
    failed.assert_outcomes(failed=1, skipped=3)
    failed.stdout.fnmatch_lines(["*does not load: ERROR*no such weights*"])
