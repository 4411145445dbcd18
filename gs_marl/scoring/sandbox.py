"""Validation and scoring in contained child processes: a bad policy gets a verdict.

The runner starts two fresh interpreters per submission (``python -c``, never a fork of the
runner), with a reduced environment and different ``PYTHONHASHSEED`` values. Each loads the
policy and plays every requested track through :func:`gs_marl.rollout.play`, every ``act``
call going through a guard: the first child plays each track twice, the second once, and
all three plays must give the same trajectories. The verdicts:

- ``VALID``: every check passed (the rows are returned);
- ``INVALID``: the policy ran but broke the contract: actions of the wrong shape, dtype or
  range, NaN, a side the tracks do not score, plays that differ (nondeterminism, within one process
  or across the two, compared by trajectory hash), a change to the board's files,
  processes left running after the play, or reported rows that do not replay;
- ``ERROR``: the policy could not be loaded, raised, ran out of memory, or its process died;
- ``TIMEOUT``: one ``act`` call took longer than ``Limits.call_s``, one play of a suite (the
  longest episode: all its cases run in one batch) spent more than ``Limits.episode_s`` in
  ``act``, or the process stopped answering.

Containment (:func:`run_contained`, the one entry point for "load this spec and do X in a
contained child"; scoring is one such task, and self-play, exploit or sweep tools that load
policies are meant to use it too): before the child imports anything of the submission's
it caps its memory (``RLIMIT_DATA``), becomes the reaper of every process the submission
starts (killed after the task; any left is a verdict) and, on Linux with Landlock, applies
the ruleset of :mod:`gs_marl.scoring.isolation` (reads limited to the submission, the
Python environment and gs_marl; writes to a scratch folder that is deleted afterwards; no
``execve``, no TCP). Everywhere, the board's files are copied before and compared after
(:class:`BoardGuard`, under the board's lock): a change is INVALID, the files are restored
and nothing of the run is kept. Each verdict says which protection applied
(``isolated (Landlock ABI N)`` or ``detected only``).

A red opponent that is a submission (a track whose ``red`` is a spec: ``--red SPEC``) and the
blue opponents of a red submission (:func:`gs_marl.scoring.tracks.red_field_track`) are
loaded in the same child after isolation, their files readable under it, and guarded the
same way (:class:`GuardedRed` for a red): a fault of theirs is a verdict whose message starts
with ``red opponent NAME:`` or ``blue opponent NAME:``. Rows carry red's actions where red is
not scripted, so the parent's replay runs no submission code.

Each verdict names the track, the first offending case (where one case is to blame) and the
step, with the message. The parent enforces the time limits from outside as well, killing a
child (and its process group) that hangs in native code, so nothing a policy does takes the
runner down. What a child reports travels as JSON, never as a pickle, and the runner
re-plays every returned row from its recorded actions (:func:`verify_by_replay`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import json
import os
import pickle
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gs_marl.actions import ActionError

VALID, INVALID, ERROR, TIMEOUT = "VALID", "INVALID", "ERROR", "TIMEOUT"
#: Seconds a fresh child may take to import gs_marl and report in.
STARTUP_S = 90.0
#: Extra seconds the parent grants a phase beyond its limit (kernel time, pickling, noise).
GRACE_S = 30.0


@dataclass(frozen=True)
class Limits:
    call_s: float = 30.0  #: one ``act`` call on the whole batch (up to 1,000 games)
    episode_s: float = 300.0  #: all ``act`` calls of one play of a suite
    memory_mb: float = 4096  #: memory (MiB) the child may add once started
    load_s: float = 120.0  #: importing and building the policy
    grace_s: float = GRACE_S  #: the parent's allowance beyond a phase's limit before it kills


@dataclass
class Verdict:
    status: str
    message: str = ""
    track: str | None = None
    case: int | None = None
    step: int | None = None
    #: which check decided: load, actions, time, memory, determinism, board, processes,
    #: isolation, process (the child died or stopped answering), or "" for VALID
    check: str = ""
    #: the protection the run had: ``isolated (Landlock ABI N)``, ``detected only``, or
    #: ``none`` (in-process, ``--no-sandbox``)
    protection: str = ""

    @property
    def ok(self) -> bool:
        return self.status == VALID

    def __str__(self) -> str:
        where = []
        if self.track:
            where.append(f"track {self.track}")
        if self.case is not None:
            where.append(f"case {self.case}")
        if self.step is not None:
            where.append(f"step {self.step}")
        text = self.status
        if where:
            text += f" ({', '.join(where)})"
        return f"{text}: {self.message}" if self.message else text


@dataclass
class SandboxResult:
    verdict: Verdict
    rows: pd.DataFrame | None = None  #: all tracks' rows when VALID and rows were asked for
    submission: dict[str, Any] | None = None  #: the submission's metadata, once loaded
    seconds: float = 0.0
    #: track -> seconds spent in the policy's ``act`` in each of the two plays
    act_seconds: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    #: track -> per-case trajectory hashes and encoded blue actions of the child's first play
    hashes: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    actions: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    #: what a task other than scoring returns (:func:`run_contained`), JSON-compatible
    value: Any = None


class PolicyFault(Exception):
    """Raised inside the child by the guard; carries the verdict."""

    def __init__(self, verdict: Verdict) -> None:
        super().__init__(str(verdict))
        self.verdict = verdict


class _CallTimeout(BaseException):
    """Raised by SIGALRM inside a policy call (BaseException: a bare ``except Exception``
    in the policy cannot swallow it)."""


# --------------------------------------------------------------------------- the guard
class GuardedPolicy:
    """Blue's policy seen through the checks: time per call and per play, actions' contract.
    ``who`` starts every message (an opponent's name: ``"blue opponent dqn: "``)."""

    side = "blue"

    def __init__(self, policy: Any, cases: np.ndarray, limits: Limits, track: str, who: str = "") -> None:
        self.policy = policy
        self.cases = np.asarray(cases)
        self.limits = limits
        self.track = track
        self.who = who
        self.step = 0
        self.act_seconds = 0.0

    def reset(self) -> None:
        self.step = 0
        self.act_seconds = 0.0
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            self._call(reset, "reset()")

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.step += 1
        start = time.perf_counter()
        out = self._call(lambda: self.policy.act(obs), "act()")
        elapsed = time.perf_counter() - start
        self.act_seconds += elapsed
        if elapsed > self.limits.call_s:
            self._fault(TIMEOUT, f"act() took {elapsed:.3g} s (limit {self.limits.call_s:g} s per call)")
        if self.act_seconds > self.limits.episode_s:
            self._fault(
                TIMEOUT,
                f"act() took {self.act_seconds:.3g} s over one play of the suite "
                f"(limit {self.limits.episode_s:g} s per episode)",
            )
        return self._check(out, obs.shape[0])

    def _call(self, fn: Callable[[], Any], what: str) -> Any:
        limit = self.limits.call_s
        previous = _arm_alarm(limit)
        try:
            return fn()
        except _CallTimeout:
            self._fault(TIMEOUT, f"{what} did not return within {limit:g} s (limit per call)")
        except ActionError as exc:
            self._fault(INVALID, f"{what}: {exc}", exc.game, check="actions")
        except MemoryError as exc:
            self._fault(
                ERROR,
                f"{what} ran out of memory (limit {self.limits.memory_mb:g} MiB "
                f"above the sandbox's start): {exc}",
                check="memory",
            )
        except (Exception, SystemExit) as exc:
            self._fault(ERROR, f"{what} raised {type(exc).__name__}: {exc}")
        finally:
            _disarm_alarm(previous)

    def _check(self, out: Any, n: int) -> np.ndarray:
        try:
            a = np.asarray(out)
        except Exception as exc:
            self._fault(INVALID, f"act() returned {type(out).__name__}, not an array: {exc}", check="actions")
        if a.shape != (n,):
            self._fault(
                INVALID,
                f"act() returned shape {a.shape}, expected ({n},) for {n} observations",
                check="actions",
            )
        if a.dtype.kind == "f":
            nan = np.flatnonzero(~np.isfinite(a))
            if nan.size:
                i = int(nan[0])
                self._fault(
                    INVALID, f"act() returned {a[i].item()!r}, not a finite action", i, check="actions"
                )
        if a.dtype.kind not in "iu":
            first = 0
            if a.dtype.kind == "f":
                fractional = np.flatnonzero(a != np.round(a))
                first = int(fractional[0]) if fractional.size else 0
            value = a[first].item() if a.size else None
            self._fault(
                INVALID,
                f"act() returned dtype {a.dtype} (first value {value!r}); "
                "blue's actions must be integers in 0..9",
                first if a.size else None,
                check="actions",
            )
        bad = np.flatnonzero((a < 0) | (a > 9))
        if bad.size:
            i = int(bad[0])
            self._fault(INVALID, f"act() returned action {a[i].item()!r}, outside 0..9", i, check="actions")
        return np.ascontiguousarray(a, dtype=np.int64)

    def _fault(self, status: str, message: str, game: int | None = None, check: str = ""):
        case = int(self.cases[game]) if game is not None and game < len(self.cases) else None
        check = check or {TIMEOUT: "time", ERROR: "error"}.get(status, "actions")
        raise PolicyFault(Verdict(status, self.who + message, self.track, case, self.step, check=check))


class GuardedRed(GuardedPolicy):
    """A red policy seen through the same checks, against red's contract under ``config``
    (docs/rules.md, "Red's action"): shape (N,), a turn finite and within
    ``[-red_turn_limit, red_turn_limit]``, or an integer index of a discrete form."""

    side = "red"

    def __init__(self, policy: Any, cases, limits: Limits, track: str, config, who: str = "") -> None:
        super().__init__(policy, cases, limits, track, who)
        self.config = config

    def _check(self, out: Any, n: int) -> np.ndarray:
        try:
            a = np.asarray(out)
        except Exception as exc:
            self._fault(INVALID, f"act() returned {type(out).__name__}, not an array: {exc}", check="actions")
        if a.shape != (n,):
            self._fault(
                INVALID,
                f"act() returned shape {a.shape}, expected ({n},) for {n} observations",
                check="actions",
            )
        count = self.config.red_action_count
        if count is not None:
            if a.dtype.kind not in "iu":
                value = a[0].item() if a.size else None
                self._fault(
                    INVALID,
                    f"act() returned dtype {a.dtype} (first value {value!r}); red's actions "
                    f"must be integers in 0..{count - 1} (red_actions={self.config.red_actions!r})",
                    0 if a.size else None,
                    check="actions",
                )
            bad = np.flatnonzero((a < 0) | (a >= count))
            if bad.size:
                i = int(bad[0])
                self._fault(
                    INVALID,
                    f"act() returned action {a[i].item()!r}, outside 0..{count - 1}",
                    i,
                    check="actions",
                )
            return np.ascontiguousarray(a, dtype=np.int64)
        if a.dtype.kind not in "fiu":
            value = a[0].item() if a.size else None
            self._fault(
                INVALID,
                f"act() returned dtype {a.dtype} (first value {value!r}); red's turns must be real numbers",
                0 if a.size else None,
                check="actions",
            )
        r = a.astype(np.float64)
        limit = self.config.red_turn_limit
        bad = np.flatnonzero(~(np.abs(r) <= limit))  # NaN and infinity included
        if bad.size:
            i = int(bad[0])
            what = "not a finite turn" if not np.isfinite(r[i]) else f"outside [-{limit:.6g}, {limit:.6g}]"
            self._fault(INVALID, f"act() returned turn {r[i].item()!r}, {what}", i, check="actions")
        return np.ascontiguousarray(r)


def _on_alarm(signum, frame):
    raise _CallTimeout()


def _arm_alarm(seconds: float):
    if not hasattr(signal, "setitimer"):
        return None
    try:
        previous = signal.signal(signal.SIGALRM, _on_alarm)
    except ValueError:  # not the main thread: rely on the after-the-fact check
        return None
    signal.setitimer(signal.ITIMER_REAL, max(seconds, 1e-3))
    return previous


def _disarm_alarm(previous) -> None:
    if previous is None:
        return
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, previous)


# --------------------------------------------------------------------------- the plays
def load_guarded(spec: str, limits: Limits, side: str | None = None):
    """``(submission, None)`` or ``(None, verdict)``: the spec loaded under the load limit
    (``side``: the side it must play, as :func:`~gs_marl.scoring.loading.load_submission`)."""
    from gs_marl.scoring.loading import SubmissionError, load_submission

    previous = _arm_alarm(limits.load_s)
    try:
        return load_submission(spec, side=side), None
    except _CallTimeout:
        return None, Verdict(TIMEOUT, f"loading took longer than {limits.load_s:g} s", check="time")
    except MemoryError as exc:
        return None, Verdict(ERROR, f"loading ran out of memory: {exc}", check="memory")
    except SubmissionError as exc:
        return None, Verdict(ERROR, f"cannot load: {exc}" + _where(exc.__cause__), check="load")
    except (Exception, SystemExit) as exc:
        return None, Verdict(
            ERROR, f"cannot load {spec}: {type(exc).__name__}: {exc}" + _where(exc), check="load"
        )
    finally:
        _disarm_alarm(previous)


def play_tracks(
    sub,
    tracks: Sequence,
    limits: Limits,
    report: Callable[..., None] = lambda *a: None,
    want_rows: bool = True,
    plays: int = 2,
    suites_by_track: dict | None = None,
) -> SandboxResult:
    """Play each track ``plays`` times with the loaded submission ``sub`` (guarded); the
    plays must agree. The first play's hashes and actions are returned per track.

    A blue submission plays tracks whose red is scripted or a red spec (loaded here, once);
    a red submission plays tracks with a blue opponent's spec and ``red = ""``
    (:func:`gs_marl.scoring.tracks.red_field_track`)."""
    from gs_marl.scoring import evaluate

    meta = sub.metadata()
    wrong = [t.name for t in tracks if (sub.side == "red") != (not t.red and bool(t.blue))]
    if wrong:
        scored = "a blue submission's" if sub.side == "red" else "a red submission's"
        return SandboxResult(
            Verdict(
                INVALID,
                f"side {sub.side!r}: track {wrong[0]} scores {scored} play; a red submission "
                "is scored against the blue submissions on the board (gs-marl submit DIR, "
                'its manifest saying side = "red")',
                check="actions",
            ),
            submission=meta,
        )
    opponents: dict[str, Any] = {}

    def opponent(spec: str, side: str, track_name: str):
        if spec not in opponents:
            report("phase", f"load {side} opponent", limits.load_s)
            loaded, verdict = load_guarded(spec, limits, side=side)
            if loaded is None:
                verdict.message = f"{side} opponent {spec}: {verdict.message}"
                verdict.track = track_name
                raise PolicyFault(verdict)
            opponents[spec] = loaded
        return opponents[spec]

    frames, timings, hashes, actions = [], {}, {}, {}
    for track in tracks:
        try:
            suite = (suites_by_track or {}).get(track.name)
            suite = track.load_suite() if suite is None else suite
            cases = suite["case"].to_numpy()
            config = track.config()
            red_meta = blue_meta = None
            if sub.side == "red":
                blue_sub = opponent(track.blue, "blue", track.name)
                blue_meta = blue_sub.metadata()
            elif not track.red_is_scripted:
                red_sub = opponent(track.red, "red", track.name)
                red_meta = red_sub.metadata()
            results, act_times = [], []
            for attempt in range(1, plays + 1):
                report("phase", f"{track.name} play {attempt}", limits.episode_s)
                if sub.side == "red":
                    who = f"blue opponent {blue_sub.name}: "
                    blue = GuardedPolicy(blue_sub.policy, cases, limits, track.name, who)
                    guard = red = GuardedRed(sub.policy, cases, limits, track.name, config)
                else:
                    guard = blue = GuardedPolicy(sub.policy, cases, limits, track.name)
                    red = None
                    if red_meta is not None:
                        who = f"red opponent {red_meta['name']}: "
                        red = GuardedRed(red_sub.policy, cases, limits, track.name, config, who)
                _, rollout = evaluate.play_track(blue, track, suite, red=red)
                results.append((rollout, evaluate.trajectory_hashes(rollout)))
                act_times.append(guard.act_seconds)
            first, h1 = results[0]
            for second, h2 in results[1:]:
                if h1 != h2:
                    i = next(k for k in range(len(h1)) if h1[k] != h2[k])
                    step = _divergence(first, second, i)
                    return SandboxResult(
                        Verdict(
                            INVALID,
                            "nondeterministic: two plays of the suite in one process gave "
                            f"different trajectories (first difference after step {step}); seed any "
                            "randomness in reset()",
                            track.name,
                            int(cases[i]),
                            step,
                            check="determinism",
                        ),
                        submission=meta,
                    )
            if want_rows:
                frames.append(evaluate.rows(suite, first, track, meta, h1, red=red_meta, blue=blue_meta))
            hashes[track.name] = h1
            actions[track.name] = [
                evaluate.encode_actions(first.blue_actions[: int(first.steps[i]), i])
                for i in range(len(cases))
            ]
            timings[track.name] = tuple(act_times)
            report("done", track.name, len(cases))
        except PolicyFault as fault:
            return SandboxResult(fault.verdict, submission=meta)
        except ActionError as exc:  # a check of gs_marl.rollout.play (red's, or blue's)
            case = int(cases[exc.game]) if exc.game is not None else None
            return SandboxResult(
                Verdict(INVALID, str(exc), track.name, case, check="actions"), submission=meta
            )
        except MemoryError as exc:
            return SandboxResult(
                Verdict(ERROR, f"out of memory: {exc}", track.name, check="memory"), submission=meta
            )
        except Exception as exc:
            return SandboxResult(
                Verdict(ERROR, f"{type(exc).__name__}: {exc}" + _where(exc), track.name, check="error"),
                submission=meta,
            )
    table = pd.concat(frames, ignore_index=True) if frames else None
    return SandboxResult(
        Verdict(VALID, f"{len(tracks)} track(s) played {plays} times, identically"),
        rows=table,
        submission=meta,
        act_seconds=timings,
        hashes=hashes,
        actions=actions,
    )


def check_and_score(
    spec: str,
    tracks: Sequence,
    limits: Limits,
    report: Callable[..., None] = lambda *a: None,
    want_rows: bool = True,
    board_dir: str | Path | None = None,
) -> SandboxResult:
    """The whole validation in the current process (``--no-sandbox``): load, then play each
    track twice. The same checks as the sandbox's first child, but no isolation, no memory
    cap, no cross-process replay and no protection against a hang in native code; with
    ``board_dir`` the board is still guarded (:class:`BoardGuard`)."""
    start = time.perf_counter()
    with BoardGuard(board_dir) as board:
        report("phase", "load", limits.load_s)
        sub, verdict = load_guarded(spec, limits)
        result = (
            SandboxResult(verdict) if sub is None else play_tracks(sub, tracks, limits, report, want_rows)
        )
        board.judge(result)
    result.verdict.protection = "none" if board_dir is None else "detected only"
    result.seconds = time.perf_counter() - start
    return result


def _divergence(a, b, i: int) -> int:
    n = min(a.states.shape[0], b.states.shape[0])
    differ = np.flatnonzero(np.any(a.states[:n, i] != b.states[:n, i], axis=1))
    return int(differ[0]) if differ.size else int(min(a.steps[i], b.steps[i]))


def _where(exc: BaseException | None) -> str:
    """`` [file:line]`` of the innermost frame that raised ``exc``, if any."""
    if exc is None:
        return ""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    # Prefer the submission's own code over library frames (torch, numpy, gs_marl.scoring).
    library = (sys.prefix, sys.base_prefix, str(Path(__file__).parent))
    own = [f for f in tb if not f.filename.startswith(library)]
    frame = (own or tb)[-1]
    return f" [{frame.filename}:{frame.lineno}]"


# --------------------------------------------------------------------------- the scoring task
def score_task(sub, prepared: dict, limits: Limits, report: Callable[..., None]) -> SandboxResult:
    """The sandbox's scoring, as a :func:`run_contained` task."""
    return play_tracks(
        sub, prepared["tracks"], limits, report, prepared["want_rows"], prepared["plays"], prepared["suites"]
    )


def _prepare_score(payload: dict) -> dict:
    """Before isolation (trusted): the tracks rebuilt, their suites read (a CSV suite may be
    anywhere) and the kernel compiled or loaded from numba's cache by one play of each suite
    with a fixed policy, so nothing needs writing to gs_marl's cache afterwards."""
    from gs_marl import suites as suites_module
    from gs_marl.rollout import play
    from gs_marl.scoring.tracks import Track

    tracks = [Track(**t) for t in payload["tracks"]]
    loaded = {}
    for track in tracks:
        suite = track.load_suite()
        loaded[track.name] = suite
        starts = suites_module.to_states(suite)
        # a red that is a submission must not run before isolation: the greedy shooter warms up
        red = track.red_policy() if track.red_is_scripted else None
        play(starts, _Straight(), track.config(), red=red, rng=track.noise_seed)
    return {"tracks": tracks, "suites": loaded, "want_rows": payload["want_rows"], "plays": payload["plays"]}


def _score_reads(payload: dict) -> list[Path]:
    """What the opponents the tracks load in the child may read (red specs, blue opponents)."""
    from gs_marl.scoring.loading import submission_reads
    from gs_marl.scoring.tracks import Track

    specs = set()
    for fields in payload["tracks"]:
        track = Track(**fields)
        if track.red and not track.red_is_scripted:
            specs.add(track.red)
        if track.blue:
            specs.add(track.blue)
    return [path for spec in sorted(specs) for path in submission_reads(spec)]


score_task.prepare = _prepare_score  # type: ignore[attr-defined]
score_task.reads = _score_reads  # type: ignore[attr-defined]


class _Straight:
    """Blue flying straight at its slow speed (the kernel's warm-up)."""

    side = "blue"

    def act(self, obs):
        return np.full(np.asarray(obs).shape[0], 1, np.int64)


# --------------------------------------------------------------------------- the child
#: Environment variables a child keeps (speed or locale only); everything else is dropped.
KEPT_ENVIRONMENT = (
    "PATH",
    "LANG",
    "LC_ALL",
    "LC_CTYPE",
    "SYSTEMROOT",
    "PYTHONPATH",
    "OMP_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "NUMBA_THREADING_LAYER",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "OMP_WAIT_POLICY",
)
_PR_SET_CHILD_SUBREAPER = 36


def child_main() -> None:
    """A contained child: the request (pickled by the trusted parent) on stdin, messages as
    JSON lines on the original stdout; the policy's own prints go to stderr."""
    channel = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    request = pickle.load(sys.stdin.buffer)

    def send(*msg):
        channel.write(json.dumps(msg) + "\n")

    try:
        result = _contained_task(request, send)
    except BaseException as exc:  # the last line of defence: report, never hang the parent
        result = SandboxResult(
            Verdict(ERROR, f"sandbox failure: {type(exc).__name__}: {exc}", check="process")
        )
    send("result", result_to_json(result))
    channel.close()
    os._exit(0)  # no interpreter shutdown: atexit hooks and threads of the submission's


def _contained_task(request: dict, send: Callable[..., None]) -> SandboxResult:
    limits = Limits(**request["limits"])
    scratch = request["scratch"]
    _become_reaper()
    module, _, name = request["task"].partition(":")
    task = getattr(importlib.import_module(module), name)
    prepare = getattr(task, "prepare", None)
    prepared = prepare(request["payload"]) if prepare is not None else request["payload"]
    _read_only_numba_cache(scratch)
    protection = "detected only"
    if request["isolate"]:
        from gs_marl.scoring import isolation
        from gs_marl.scoring.loading import SubmissionError, submission_reads

        try:
            reads = submission_reads(request["spec"])
            # A task that loads further specs in the child (an opponent) names what they read.
            task_reads = getattr(task, "reads", None)
            if task_reads is not None:
                reads = [*reads, *task_reads(request["payload"])]
        except SubmissionError as exc:
            return SandboxResult(Verdict(ERROR, f"cannot load: {exc}", check="load", protection=protection))
        version = isolation.abi()
        try:
            isolation.restrict(isolation.ruleset(reads, scratch), version)
            protection = isolation.describe(version)
        except OSError as exc:
            if request["isolate"] == "require":
                return SandboxResult(
                    Verdict(
                        ERROR,
                        f"isolation required but unavailable: {exc}",
                        check="isolation",
                        protection=protection,
                    )
                )
    _cap_memory(limits.memory_mb)
    send("phase", "load", limits.load_s)
    try:
        sub, verdict = load_guarded(request["spec"], limits)
        result = SandboxResult(verdict) if sub is None else task(sub, prepared, limits, send)
    finally:
        leftover = _kill_descendants()
    if leftover and result.verdict.ok:
        result = SandboxResult(
            Verdict(
                INVALID,
                f"the submission started {leftover} process(es) that were still running "
                "after its play (killed)",
                check="processes",
            ),
            submission=result.submission,
        )
    result.verdict.protection = protection
    return result


def _become_reaper() -> None:
    """On Linux, the reaper of every orphaned descendant, so that a process the submission
    forks cannot slip away (the child also leads its own session: the parent kills the
    group)."""
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).prctl(*map(ctypes.c_long, (_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)))


def _children() -> list[int]:
    pids = []
    for task_dir in Path(f"/proc/{os.getpid()}/task").glob("*"):
        with contextlib.suppress(OSError):
            pids += [int(p) for p in (task_dir / "children").read_text().split()]
    return pids


def _kill_descendants() -> int:
    """SIGKILL every process below this one (orphans come back to this reaper); how many."""
    killed = set()
    for _ in range(100):
        pids = _children()
        if not pids:
            break
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
            killed.add(pid)
        for pid in pids:
            with contextlib.suppress(OSError):
                os.waitpid(pid, 0)
    return len(killed)


def _read_only_numba_cache(scratch: str) -> None:
    """numba's cache is read, never written, from here on (gs_marl's cached kernels are
    loaded by the task's ``prepare``; a submission's own cache goes to the scratch folder)."""
    os.environ["NUMBA_CACHE_DIR"] = os.path.join(scratch, "numba")
    numba = sys.modules.get("numba")
    if numba is None:
        return
    numba.get_num_threads()  # starts the threading layer now: it takes a lock in /dev/shm
    numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
    from numba.core import caching

    caching.Cache.save_overload = lambda self, sig, data: None


def _cap_memory(memory_mb: float) -> None:
    """Cap the data segment (``RLIMIT_DATA``: private writable memory, which Linux counts
    since 4.7) at what the process holds now plus ``memory_mb``. Not ``RLIMIT_AS``: thread
    stacks and malloc arenas reserve address space by the gigabyte on many-core machines
    without using it."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return
    try:
        with open("/proc/self/status") as f:
            held = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmData:"))
    except (OSError, StopIteration):
        held = 0
    limit = int(held + memory_mb * 2**20)
    soft, hard = resource.getrlimit(resource.RLIMIT_DATA)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_DATA, (limit, hard))


# --------------------------------------------------------------------------- results as JSON
def result_to_json(result: SandboxResult) -> dict:
    rows = None
    if result.rows is not None:
        rows = {c: result.rows[c].tolist() for c in result.rows.columns}
    return {
        "verdict": dataclasses.asdict(result.verdict),
        "rows": rows,
        "submission": result.submission,
        "seconds": result.seconds,
        "act_seconds": {k: list(v) for k, v in result.act_seconds.items()},
        "hashes": result.hashes,
        "actions": result.actions,
        "value": result.value,
    }


def result_from_json(data: dict) -> SandboxResult:
    """A child's report, read as plain data (a compromised child can lie, never run code
    here). Fields of the wrong type make the report a process ERROR."""
    verdict = Verdict(
        **{
            k: data["verdict"].get(k)
            for k in ("status", "message", "track", "case", "step", "check", "protection")
            if k in data["verdict"]
        }
    )
    if verdict.status not in (VALID, INVALID, ERROR, TIMEOUT):
        raise ValueError(f"unknown verdict {verdict.status!r}")
    rows = pd.DataFrame(data["rows"]) if data.get("rows") is not None else None
    return SandboxResult(
        verdict,
        rows=rows,
        submission=data.get("submission"),
        seconds=float(data.get("seconds") or 0.0),
        act_seconds={k: tuple(v) for k, v in (data.get("act_seconds") or {}).items()},
        hashes=dict(data.get("hashes") or {}),
        actions=dict(data.get("actions") or {}),
        value=data.get("value"),
    )


# --------------------------------------------------------------------------- the board guard
class BoardGuard:
    """The board's files copied before a submission runs and checked after, under the
    board's lock. :meth:`judge` turns a change into an INVALID verdict (rows dropped) and
    restores every file from the copy kept here. ``None`` guards nothing."""

    def __init__(self, board_dir: str | Path | None) -> None:
        self.board_dir = Path(board_dir) if board_dir is not None else None
        self.copy: dict[str, bytes] = {}
        self._lock = None

    def __enter__(self) -> BoardGuard:
        if self.board_dir is None or not self.board_dir.is_dir():
            self.board_dir = None
            return self
        from gs_marl.scoring import board

        self._lock = board.lock(self.board_dir)
        self._lock.acquire()
        self.copy = self._files()
        return self

    def __exit__(self, *exc) -> None:
        if self._lock is not None:
            self._lock.release()

    def _files(self) -> dict[str, bytes]:
        from gs_marl.scoring import board

        out = {}
        for path in sorted(self.board_dir.rglob("*")):
            if path.is_file() and path.name != board.LOCK:
                with contextlib.suppress(OSError):
                    out[path.relative_to(self.board_dir).as_posix()] = path.read_bytes()
        return out

    def changed(self) -> list[str]:
        if self.board_dir is None:
            return []
        now = self._files()  # the copy holds the bytes themselves: compare them, no digest needed
        return sorted(k for k in set(now) | set(self.copy) if now.get(k) != self.copy.get(k))

    def restore(self, names: Sequence[str]) -> None:
        from gs_marl.scoring import board

        for name in names:
            path = self.board_dir / name
            if name in self.copy:
                board.atomic_write(path, self.copy[name])
            elif path.exists() or path.is_symlink():
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                else:
                    path.unlink()

    def judge(self, result: SandboxResult) -> SandboxResult:
        """INVALID, with the files restored, if the board changed during the run."""
        changed = self.changed()
        if changed:
            self.restore(changed)
            result.verdict = Verdict(
                INVALID, f"the submission modified the board: {', '.join(changed)} (restored)", check="board"
            )
            result.rows = None
        return result


# --------------------------------------------------------------------------- the parent
#: The two children's hash seeds: two plays under different string-hash orders.
HASH_SEEDS = (1, 2)


def child_environment(scratch: str, hash_seed: int) -> dict[str, str]:
    """The reduced environment of a child: locale, paths and thread counts, a scratch
    ``HOME``/``TMPDIR``, and its own ``PYTHONHASHSEED``."""
    env = {k: os.environ[k] for k in KEPT_ENVIRONMENT if k in os.environ}
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # spin-waiting threads collapse when shared
    env.update(
        HOME=scratch,
        TMPDIR=scratch,
        PYTHONHASHSEED=str(hash_seed),
        PYTHONDONTWRITEBYTECODE="1",
        PYTHONNOUSERSITE="1",
        MPLBACKEND="Agg",
        XDG_CACHE_HOME=os.path.join(scratch, ".cache"),
    )
    return env


def isolation_available() -> bool:
    from gs_marl.scoring import isolation

    return isolation.abi() > 0


def run_contained(
    spec: str,
    task: str,
    payload: Any = None,
    limits: Limits = Limits(),
    *,
    isolation: str = "auto",
    hash_seed: int = HASH_SEEDS[0],
    progress: Callable[[tuple], None] | None = None,
    cancel: threading.Event | None = None,
) -> SandboxResult:
    """Load ``spec`` in a contained child and run ``task`` on it: the one entry point for
    anything that runs a submission's code (scoring; self-play, exploit and sweep tools).

    ``task`` is ``"module:function"``, a trusted function ``(submission, payload, limits,
    report) -> SandboxResult`` (its ``value`` JSON-compatible), with an optional
    ``function.prepare(payload)`` run before isolation (it reads what the submission may
    not) and an optional ``function.reads(payload)``, the paths the ruleset lets it read
    besides the submission's (the opponents it loads after isolation). ``isolation``:
    ``"auto"`` (Landlock where available, else detection only), ``"require"`` (an ERROR
    verdict where unavailable) or ``"off"``. Never raises for the policy's faults.
    """
    start = time.monotonic()
    scratch = tempfile.mkdtemp(prefix="gs-marl-sandbox-")
    absolute = _absolute(str(spec))
    request = {
        "spec": absolute,
        "task": task,
        "payload": payload,
        "limits": dataclasses.asdict(limits),
        "scratch": scratch,
        "isolate": {"auto": True, "require": "require", "off": False}[isolation],
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", "from gs_marl.scoring.sandbox import child_main; child_main()"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        cwd=scratch,
        env=child_environment(scratch, hash_seed),
        start_new_session=True,
    )
    messages: queue.Queue = queue.Queue()

    def read() -> None:
        for line in proc.stdout:
            messages.put(line)
        messages.put(None)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        proc.stdin.write(pickle.dumps(request))
        proc.stdin.close()
    except OSError:
        pass
    result = _supervise(proc, messages, limits, progress, cancel)
    reader.join(5.0)
    _kill_group(proc.pid)  # whatever of its group is left
    shutil.rmtree(scratch, ignore_errors=True)
    if absolute != str(spec):
        result.verdict.message = result.verdict.message.replace(absolute, str(spec))
    if result.submission is not None:
        result.submission["spec"] = str(spec)
        if result.rows is not None:
            result.rows["spec"] = str(spec)
    result.seconds = time.monotonic() - start
    return result


def _supervise(proc, messages: queue.Queue, limits: Limits, progress, cancel) -> SandboxResult:
    deadline = time.monotonic() + STARTUP_S
    phase = "start-up"
    result: SandboxResult | None = None
    try:
        while result is None:
            if cancel is not None and cancel.is_set():
                result = SandboxResult(Verdict(ERROR, "cancelled", check="process"))
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                result = SandboxResult(
                    Verdict(TIMEOUT, f"the sandbox stopped answering during {phase} (killed)", check="time")
                )
                break
            try:
                line = messages.get(timeout=min(remaining, 0.25))
            except queue.Empty:
                continue
            if line is None:  # the channel closed without a result
                proc.wait(5.0)
                result = SandboxResult(_death(proc, phase))
                break
            try:
                msg = json.loads(line)
                if msg[0] == "phase":
                    phase = str(msg[1])
                    deadline = time.monotonic() + float(msg[2]) + limits.grace_s
                elif msg[0] == "result":
                    result = result_from_json(msg[1])
                    break
                if progress is not None:
                    progress(tuple(msg))
            except (ValueError, TypeError, KeyError, IndexError) as exc:
                result = SandboxResult(
                    Verdict(
                        ERROR, f"the sandbox sent an unreadable report during {phase}: {exc}", check="process"
                    )
                )
    finally:
        if proc.poll() is None and result is not None and result.verdict.check not in ("time",):
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(10.0)  # it has answered: let it exit
        if proc.poll() is None:
            _kill_group(proc.pid)
            proc.kill()
            proc.wait(5.0)
    return result


def _kill_group(pgid: int) -> None:
    """SIGKILL the child's process group (it leads a session of its own), where POSIX."""
    if hasattr(os, "killpg"):
        with contextlib.suppress(OSError):
            os.killpg(pgid, signal.SIGKILL)


def _absolute(spec: str) -> str:
    """Path specs made absolute: the child's working directory is its scratch folder."""
    from gs_marl.scoring.loading import split_spec

    if Path(spec).exists():
        return str(Path(spec).resolve())
    head, attr = split_spec(spec)
    if attr and Path(head).exists():
        return f"{Path(head).resolve()}:{attr}"
    return spec


def run(
    spec: str,
    tracks: Sequence,
    limits: Limits = Limits(),
    want_rows: bool = True,
    progress: Callable[[tuple], None] | None = None,
    *,
    isolation: str = "auto",
    board_dir: str | Path | None = None,
) -> SandboxResult:
    """Validate (and score) ``spec`` on ``tracks`` in two contained children; never raises
    for the policy's faults. ``progress`` receives the first child's ``("phase", name,
    limit)`` and ``("done", track, n)`` messages. ``board_dir``: the board guarded during
    the run (:class:`BoardGuard`)."""
    start = time.monotonic()
    # the child runs in a scratch folder: opponents' path specs made absolute
    sent = [
        dataclasses.replace(
            t,
            red=t.red if t.red_is_scripted or not t.red else _absolute(t.red),
            blue=_absolute(t.blue) if t.blue else "",
        )
        for t in tracks
    ]
    track_dicts = [dataclasses.asdict(t) for t in sent]
    cancel = threading.Event()
    outcomes: dict[int, SandboxResult] = {}

    def child(index: int, plays: int, rows: bool, report) -> None:
        payload = {"tracks": track_dicts, "want_rows": rows, "plays": plays}
        outcome = run_contained(
            spec,
            f"{__name__}:score_task",
            payload,
            limits,
            isolation=isolation,
            hash_seed=HASH_SEEDS[index],
            progress=report,
            cancel=cancel,
        )
        outcomes[index] = outcome
        if index == 0 and not outcome.verdict.ok:
            cancel.set()  # the replay is moot

    with BoardGuard(board_dir) as board:
        second = threading.Thread(target=child, args=(1, 1, False, None), daemon=True)
        second.start()
        child(0, 2, want_rows, progress)
        second.join()
        result = outcomes[0]
        replay = outcomes[1]
        if result.verdict.ok and not replay.verdict.ok:
            result = replay
            result.verdict.message = (
                f"in the second process (PYTHONHASHSEED={HASH_SEEDS[1]}): {result.verdict.message}"
            )
        elif result.verdict.ok:
            result.verdict.message = (
                f"{len(tracks)} track(s) played twice in one process and once in another, identically"
            )
            _compare_processes(result, replay, tracks)
        if result.verdict.ok and result.rows is not None:
            verify_by_replay(result, tracks)
            # the red specs as given, not as sent
            red_by_track = {t.name: t.red for t in tracks if t.red}
            result.rows["red"] = [
                red_by_track.get(t, r) for t, r in zip(result.rows["track"], result.rows["red"])
            ]
        for given, absolute in zip(tracks, sent):
            for spec, abs_spec in ((given.red, absolute.red), (given.blue, absolute.blue)):
                if abs_spec and abs_spec != spec:
                    result.verdict.message = result.verdict.message.replace(abs_spec, spec)
        protection = result.verdict.protection
        board.judge(result)
        result.verdict.protection = protection
    result.seconds = time.monotonic() - start
    return result


def verify_by_replay(result: SandboxResult, tracks: Sequence) -> None:
    """Re-play every returned row here from its recorded actions (no submission code runs)
    and check its outcome, steps and trajectory hash: a child that reports games it did not
    play is INVALID."""
    from gs_marl.scoring import evaluate

    rows = result.rows
    for track in tracks:
        mine = rows[rows["track"] == track.name]
        suite = track.load_suite()
        if list(mine["case"]) != list(suite["case"]):
            problem = "its rows do not list the track's cases"
        else:
            red = None
            if not track.red_is_scripted:
                red = evaluate.RecordedActions.red_from_rows(list(mine["red_actions"]), track.config())
            blue = evaluate.RecordedActions.blue_from_rows(list(mine["blue_actions"]))
            _, rollout = evaluate.play_track(blue, track, suite, red=red)
            hashes = evaluate.trajectory_hashes(rollout)
            outcomes = [evaluate.OUTCOME_NAMES[int(o)] for o in rollout.outcome]
            bad = [
                k
                for k in range(len(hashes))
                if hashes[k] != mine["trajectory_hash"].iloc[k]
                or outcomes[k] != mine["outcome"].iloc[k]
                or int(rollout.steps[k]) != int(mine["steps"].iloc[k])
            ]
            problem = f"case {int(suite['case'].iloc[bad[0]])} does not replay" if bad else ""
        if problem:
            result.verdict = Verdict(
                INVALID,
                f"the sandbox's report does not check out: {problem} from its recorded actions",
                track.name,
                check="report",
                protection=result.verdict.protection,
            )
            result.rows = None
            return


def _compare_processes(first: SandboxResult, second: SandboxResult, tracks: Sequence) -> None:
    for track in tracks:
        h1, h2 = first.hashes.get(track.name), second.hashes.get(track.name)
        if h1 == h2:
            continue
        cases = track.load_suite()["case"].to_numpy()
        i = next((k for k in range(min(len(h1 or []), len(h2 or []))) if h1[k] != h2[k]), 0)
        a1, a2 = first.actions[track.name][i], second.actions[track.name][i]
        step = next(
            (k + 1 for k in range(min(len(a1), len(a2))) if a1[k] != a2[k]), min(len(a1), len(a2)) + 1
        )
        first.verdict = Verdict(
            INVALID,
            "nondeterministic across processes: the plays under PYTHONHASHSEED="
            f"{HASH_SEEDS[0]} and {HASH_SEEDS[1]} differ (first different action at step "
            f"{step}); do not depend on string hashing, set iteration order, the process or "
            "the clock",
            track.name,
            int(cases[i]),
            step,
            check="determinism",
            protection=first.verdict.protection,
        )
        first.rows = None
        return


def _death(proc, phase: str) -> Verdict:
    code = proc.returncode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        how = f"was killed by {name}"
        if -code == signal.SIGKILL:
            how += " (out of memory?)"
    else:
        how = f"exited with code {code}"
    return Verdict(ERROR, f"the policy's process {how} during {phase}", check="process")
