"""Each verdict, from a deliberately broken policy; the runner survives every one.

Contract checks run in-process (``check_and_score``: the very code the sandbox child runs);
what needs a real child (memory cap, a process that dies, a hang the child cannot
interrupt, the runner surviving a crash) spawns one. Suites are three cases.
"""

import textwrap

import pytest

from gs_marl import sandbox, suites
from gs_marl.sandbox import ERROR, INVALID, TIMEOUT, VALID, Limits
from gs_marl.scoring.tracks import csv_track

CASES = [1, 25, 41]

POLICIES = """
import os, signal, time
import numpy as np

class Base:
    side = "blue"
    def reset(self):
        self.calls = 0
    def act(self, obs):
        self.calls = getattr(self, "calls", 0) + 1
        return self.out(np.asarray(obs))

class Raises(Base):
    def out(self, obs):
        if self.calls == 3:
            raise RuntimeError("kaboom")
        return np.full(len(obs), 7)

class WrongShape(Base):
    def out(self, obs):
        return np.zeros((len(obs), 2), dtype=np.int64)

class OutOfRange(Base):
    def out(self, obs):
        a = np.full(len(obs), 7)
        a[1] = 10          # the second game: case 25
        return a

class NaN(Base):
    def out(self, obs):
        a = np.full(len(obs), 7.0)
        a[2] = np.nan      # the third game: case 41
        return a

class FloatActions(Base):
    def out(self, obs):
        return np.full(len(obs), 7.0)

class Sleeps(Base):
    def out(self, obs):
        time.sleep(30)
        return np.full(len(obs), 7)

class SlowEpisode(Base):
    def out(self, obs):
        time.sleep(0.05)
        return np.full(len(obs), 2)

class Nondeterministic(Base):
    rng = np.random.default_rng()      # never reseeded: the second play differs
    def out(self, obs):
        return self.rng.integers(0, 10, len(obs))

class Leaks(Base):
    hoard = []
    def out(self, obs):
        self.hoard.append(np.ones(2**23))          # 64 MiB a call, touched
        return np.full(len(obs), 7)

class Exits(Base):
    def out(self, obs):
        os._exit(3)

class HangsUninterruptibly(Base):
    def out(self, obs):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(60)

class Fine(Base):
    def out(self, obs):
        return np.full(len(obs), 7)
"""


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = tmp_path_factory.mktemp("sandbox")
    (root / "policies.py").write_text(textwrap.dedent(POLICIES))
    suite = suites.canonical()
    path = suites.save_csv(suite[suite["case"].isin(CASES)], root / "three.csv")
    return root / "policies.py", csv_track(path)


def inproc(env, name, **limits):
    path, track = env
    return sandbox.check_and_score(f"{path}:{name}", [track], Limits(**limits)).verdict


def spawned(env, name, **limits):
    path, track = env
    return sandbox.run(f"{path}:{name}", [track], Limits(**limits))


def test_valid(env):
    v = inproc(env, "Fine")
    assert v.status == VALID and v.ok


def test_raises_is_error_with_step(env):
    v = inproc(env, "Raises")
    assert (v.status, v.step) == (ERROR, 3)
    assert "RuntimeError: kaboom" in v.message and v.track.startswith("csv:")


def test_wrong_shape_is_invalid(env):
    v = inproc(env, "WrongShape")
    assert v.status == INVALID and "shape (3, 2)" in v.message and v.step == 1


def test_out_of_range_names_first_offending_case(env):
    v = inproc(env, "OutOfRange")
    assert (v.status, v.case, v.step) == (INVALID, 25, 1)
    assert "outside 0..9" in v.message


def test_nan_names_the_case(env):
    v = inproc(env, "NaN")
    assert (v.status, v.case) == (INVALID, 41) and "nan" in v.message


def test_float_dtype_is_invalid(env):
    v = inproc(env, "FloatActions")
    assert v.status == INVALID and "dtype float64" in v.message


def test_sleep_past_call_limit_is_timeout(env):
    v = inproc(env, "Sleeps", call_s=0.2)
    assert v.status == TIMEOUT and "per call" in v.message and v.step == 1


def test_episode_limit_is_timeout(env):
    v = inproc(env, "SlowEpisode", call_s=1.0, episode_s=0.3)
    assert v.status == TIMEOUT and "per episode" in v.message


def test_nondeterminism_is_invalid(env):
    v = inproc(env, "Nondeterministic")
    assert v.status == INVALID and "nondeterministic" in v.message
    assert v.case in CASES and v.step is not None


def test_unloadable_is_error(env):
    path, track = env
    v = sandbox.check_and_score(f"{path}:Missing", [track], Limits()).verdict
    assert v.status == ERROR and "no attribute 'Missing'" in v.message


# ------------------------------------------------------------------ in a real child process
def test_child_valid_returns_rows_and_survives_raise(env):
    ok = spawned(env, "Fine")
    assert ok.verdict.status == VALID
    assert sorted(ok.rows["case"]) == CASES and ok.submission["name"] == "policies"
    bad = spawned(env, "Raises")
    assert bad.verdict.status == ERROR and "kaboom" in bad.verdict.message and bad.rows is None


def test_child_memory_leak_is_error(env):
    r = spawned(env, "Leaks", memory_mb=300)
    assert r.verdict.status == ERROR and "memory" in r.verdict.message


def test_child_that_dies_is_error(env):
    r = spawned(env, "Exits")
    assert r.verdict.status == ERROR and "exited with code 3" in r.verdict.message


def test_child_hang_is_killed_as_timeout(env):
    r = spawned(env, "HangsUninterruptibly", call_s=0.2, episode_s=0.5, grace_s=1.0)
    assert r.verdict.status == TIMEOUT and "killed" in r.verdict.message
    assert r.seconds < 30


# ------------------------------------------------------------------ plain callables: strict
CALLABLES = """
import math
import numpy as np

def rounds_down(obs):
    return 2.7

def rounds_up(obs):
    return 9.99

def whole_float(obs):
    return 7.0

def not_a_number(obs):
    return math.nan

def boolean(obs):
    return True

def second_game_floats(obs):
    return 2.5 if obs[0] == SECOND else 7

def fine(obs):
    return np.int64(7)
"""


@pytest.fixture(scope="module")
def callables(env, tmp_path_factory):
    root = tmp_path_factory.mktemp("callables")
    second = suites.to_states(suites.canonical().set_index("case").loc[[25]].reset_index())
    from gs_marl import kernel

    obs, _ = kernel.observe(second)
    path = root / "callables.py"
    path.write_text(CALLABLES.replace("SECOND", repr(float(obs[0, 0]))))
    return path, env[1]


@pytest.mark.parametrize(
    "name, value",
    [
        ("rounds_down", "2.7"),
        ("rounds_up", "9.99"),
        ("whole_float", "7.0"),
        ("not_a_number", "nan"),
        ("boolean", "True"),
    ],
)
def test_plain_callable_returns_are_never_cast(callables, name, value):
    path, track = callables
    v = sandbox.check_and_score(f"{path}:{name}", [track], Limits()).verdict
    assert (v.status, v.check, v.case, v.step) == (INVALID, "actions", CASES[0], 1)
    assert f"returned {value}" in v.message and "integers in 0..9" in v.message
    assert "-9223372036854775808" not in v.message


def test_plain_callable_names_the_game_that_returned_a_float(callables):
    path, track = callables
    v = sandbox.check_and_score(f"{path}:second_game_floats", [track], Limits()).verdict
    assert (v.status, v.case, v.step) == (INVALID, 25, 1) and "returned 2.5" in v.message


def test_plain_callable_strict_in_the_child_too(callables):
    path, track = callables
    r = sandbox.run(f"{path}:rounds_up", [track])
    assert (r.verdict.status, r.verdict.case, r.verdict.step) == (INVALID, CASES[0], 1)
    assert "returned 9.99" in r.verdict.message and r.rows is None
    assert sandbox.run(f"{path}:fine", [track]).verdict.ok


def test_fractional_float_array_names_its_case(env, tmp_path):
    path = tmp_path / "frac.py"
    path.write_text(
        "import numpy as np\nclass P:\n    def act(self, obs):\n"
        "        a = np.full(len(obs), 7.0)\n        a[1] = 2.5\n        return a\n"
        "policy = P()\n"
    )
    v = sandbox.check_and_score(str(path), [env[1]], Limits()).verdict
    assert (v.status, v.case) == (INVALID, 25) and "first value 2.5" in v.message


def test_verdict_json_round_trip():
    result = sandbox.SandboxResult(
        sandbox.Verdict(INVALID, "x", "canonical", 3, 4, check="actions", protection="detected only"),
        hashes={"canonical": ["ab"]},
        actions={"canonical": ["77"]},
    )
    back = sandbox.result_from_json(sandbox.result_to_json(result))
    assert back.verdict == result.verdict and back.hashes == result.hashes


def test_reported_rows_are_checked_by_replay(env):
    path, track = env
    good = sandbox.check_and_score(f"{path}:Fine", [track], Limits())
    sandbox.verify_by_replay(good, [track])
    assert good.verdict.ok
    forged = sandbox.check_and_score(f"{path}:Fine", [track], Limits())
    forged.rows.loc[1, "outcome"] = "blue_win" if forged.rows.loc[1, "outcome"] != "blue_win" else "draw"
    sandbox.verify_by_replay(forged, [track])
    assert (forged.verdict.status, forged.verdict.check) == (INVALID, "report")
    assert "case 25 does not replay" in forged.verdict.message and forged.rows is None


def test_replay_check_passes_on_every_kind_of_track():
    from gs_marl.scoring.tracks import board_tracks

    tracks = [
        t
        for name, t in board_tracks().items()
        if name in ("lead-pursuit", "held-out@noisy", "held-out@red-discrete")
    ]
    r = sandbox.run("baselines/pure_pursuit", tracks)
    assert r.verdict.ok, r.verdict
