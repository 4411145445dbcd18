"""Validation and scoring in a separate process, under limits: a bad policy gets a verdict.

The runner starts one child process per submission (multiprocessing, ``forkserver`` or
``spawn``: a fresh interpreter, never a fork of the runner) that loads
the policy and plays each requested track twice through :func:`gs_marl.rollout.play`, every
``act`` call going through a guard. The verdicts:

- ``VALID``: every check passed (the rows are returned);
- ``INVALID``: the policy ran but broke the contract: actions of the wrong shape, dtype or
  range, NaN, a side other than blue, or two plays of a suite that differ (nondeterminism,
  compared by trajectory hash);
- ``ERROR``: the policy could not be loaded, raised, ran out of memory, or its process died;
- ``TIMEOUT``: one ``act`` call took longer than ``Limits.call_s``, one play of a suite (the
  longest episode: all its cases run in one batch) spent more than ``Limits.episode_s`` in
  ``act``, or the process stopped answering.

Each verdict names the track, the first offending case (where one case is to blame) and the
step, with the message. The child's memory is capped with ``resource.setrlimit(RLIMIT_DATA)``
(``Limits.memory_mb`` above what it holds at start); the parent enforces the time limits
from outside as well, killing a child that hangs in native code, so nothing a policy does
takes the runner down.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd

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
    """Blue's policy seen through the checks: time per call and per play, actions' contract."""

    side = "blue"

    def __init__(self, policy: Any, cases: np.ndarray, limits: Limits, track: str) -> None:
        self.policy = policy
        self.cases = np.asarray(cases)
        self.limits = limits
        self.track = track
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
            self._fault(TIMEOUT, f"act() took {self.act_seconds:.3g} s over one play of the suite "
                                 f"(limit {self.limits.episode_s:g} s per episode)")
        return self._check(out, obs.shape[0])

    def _call(self, fn: Callable[[], Any], what: str) -> Any:
        limit = self.limits.call_s
        previous = _arm_alarm(limit)
        try:
            return fn()
        except _CallTimeout:
            self._fault(TIMEOUT, f"{what} did not return within {limit:g} s (limit per call)")
        except MemoryError as exc:
            self._fault(ERROR, f"{what} ran out of memory (limit {self.limits.memory_mb:g} MiB "
                               f"above the sandbox's start): {exc}")
        except (Exception, SystemExit) as exc:
            self._fault(ERROR, f"{what} raised {type(exc).__name__}: {exc}")
        finally:
            _disarm_alarm(previous)

    def _check(self, out: Any, n: int) -> np.ndarray:
        try:
            a = np.asarray(out)
        except Exception as exc:
            self._fault(INVALID, f"act() returned {type(out).__name__}, not an array: {exc}")
        if a.shape != (n,):
            self._fault(INVALID, f"act() returned shape {a.shape}, expected ({n},) for {n} "
                                 "observations")
        if a.dtype.kind == "f":
            nan = np.flatnonzero(~np.isfinite(a))
            if nan.size:
                i = int(nan[0])
                self._fault(INVALID, f"act() returned {a[i].item()!r}, not a finite action", i)
        if a.dtype.kind not in "iu":
            self._fault(INVALID, f"act() returned dtype {a.dtype}; blue's actions must be "
                                 "integers in 0..9")
        bad = np.flatnonzero((a < 0) | (a > 9))
        if bad.size:
            i = int(bad[0])
            self._fault(INVALID, f"act() returned action {a[i].item()!r}, outside 0..9", i)
        return np.ascontiguousarray(a, dtype=np.int64)

    def _fault(self, status: str, message: str, game: int | None = None):
        case = int(self.cases[game]) if game is not None else None
        raise PolicyFault(Verdict(status, message, self.track, case, self.step))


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


# --------------------------------------------------------------------------- the child's work
def check_and_score(spec: str, tracks: Sequence, limits: Limits,
                    report: Callable[..., None] = lambda *a: None,
                    want_rows: bool = True) -> SandboxResult:
    """The whole validation, in the current process: load, then play each track twice.

    The sandbox child runs this; it is also the in-process path (``--no-sandbox``), which has
    the same checks but no memory cap and no protection against a hang in native code.
    """
    from gs_marl.scoring import evaluate
    from gs_marl.scoring.loading import SubmissionError, load_submission

    start = time.perf_counter()
    report("phase", "load", limits.load_s)
    previous = _arm_alarm(limits.load_s)
    try:
        sub = load_submission(spec)
    except _CallTimeout:
        return SandboxResult(Verdict(TIMEOUT, f"loading took longer than {limits.load_s:g} s"))
    except MemoryError as exc:
        return SandboxResult(Verdict(ERROR, f"loading ran out of memory: {exc}"))
    except SubmissionError as exc:
        return SandboxResult(Verdict(ERROR, f"cannot load: {exc}" + _where(exc.__cause__)))
    except Exception as exc:
        return SandboxResult(Verdict(ERROR, f"cannot load {spec}: {type(exc).__name__}: {exc}"
                                     + _where(exc)))
    finally:
        _disarm_alarm(previous)
    meta = sub.metadata()
    if sub.side != "blue":
        return SandboxResult(Verdict(INVALID, f"side {sub.side!r}: every track scores a blue "
                                     "policy against a scripted red"), submission=meta)
    frames = []
    timings: dict[str, tuple] = {}
    for track in tracks:
        try:
            suite = track.load_suite()
            cases = suite["case"].to_numpy()
            plays, act_times = [], []
            for attempt in (1, 2):
                report("phase", f"{track.name} play {attempt}", limits.episode_s)
                guard = GuardedPolicy(sub.policy, cases, limits, track.name)
                _, rollout = evaluate.play_track(guard, track, suite)
                plays.append((rollout, evaluate.trajectory_hashes(rollout)))
                act_times.append(guard.act_seconds)
            (first, h1), (second, h2) = plays
            if h1 != h2:
                i = next(k for k in range(len(h1)) if h1[k] != h2[k])
                step = _divergence(first, second, i)
                return SandboxResult(Verdict(
                    INVALID, "nondeterministic: two plays of the suite gave different "
                    f"trajectories (first difference after step {step}); seed any randomness "
                    "in reset()", track.name, int(cases[i]), step), submission=meta)
            if want_rows:
                frames.append(evaluate.rows(suite, first, track, meta, h1))
            timings[track.name] = tuple(act_times)
            report("done", track.name, len(cases))
        except PolicyFault as fault:
            return SandboxResult(fault.verdict, submission=meta)
        except MemoryError as exc:
            return SandboxResult(Verdict(ERROR, f"out of memory: {exc}", track.name), submission=meta)
        except Exception as exc:
            return SandboxResult(Verdict(ERROR, f"{type(exc).__name__}: {exc}" + _where(exc),
                                         track.name), submission=meta)
    table = pd.concat(frames, ignore_index=True) if frames else None
    return SandboxResult(Verdict(VALID, f"{len(tracks)} track(s) played twice, identically"),
                         rows=table, submission=meta, seconds=time.perf_counter() - start,
                         act_seconds=timings)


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


def _child_main(conn, spec: str, track_dicts: list[dict], limits_dict: dict, want_rows: bool) -> None:
    from gs_marl.scoring.tracks import Track

    limits = Limits(**limits_dict)
    # Spin-waiting OpenMP threads (numba's default layer) collapse on a shared machine, and
    # the 1,000-game tracks run the kernel in parallel; the setting only changes speed.
    # Read when the threading layer starts, at the child's first parallel call.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    _cap_memory(limits.memory_mb)

    def report(*msg):
        conn.send(msg)

    try:
        tracks = [Track(**t) for t in track_dicts]
        result = check_and_score(spec, tracks, limits, report, want_rows)
    except BaseException as exc:  # the last line of defence: report, never hang the parent
        result = SandboxResult(Verdict(ERROR, f"sandbox failure: {type(exc).__name__}: {exc}"))
    try:
        conn.send(("result", result))
    except MemoryError:
        conn.send(("result", SandboxResult(Verdict(ERROR, "out of memory sending the results"))))
    conn.close()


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


# --------------------------------------------------------------------------- the parent
def _context():
    """A fresh-interpreter start method: ``forkserver`` where there is one (a clean server
    process that has imported gs_marl once forks each child, so a child starts in well
    under a second), else ``spawn``. Never plain ``fork``: the child must not inherit the
    runner's state."""
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["gs_marl.scoring.sandbox", "gs_marl.scoring.evaluate"])
        return ctx
    return mp.get_context("spawn")


def _absolute(spec: str) -> str:
    """Path specs made absolute: the child's working directory is not guaranteed."""
    from gs_marl.scoring.loading import _split

    if Path(spec).exists():
        return str(Path(spec).resolve())
    head, attr = _split(spec)
    if attr and Path(head).exists():
        return f"{Path(head).resolve()}:{attr}"
    return spec


def run(spec: str, tracks: Sequence, limits: Limits = Limits(), want_rows: bool = True,
        progress: Callable[[tuple], None] | None = None) -> SandboxResult:
    """Validate (and score) ``spec`` on ``tracks`` in a child process; never raises for the
    policy's faults. ``progress`` receives the child's ``("phase", name, limit)`` and
    ``("done", track, n)`` messages."""
    start = time.monotonic()
    ctx = _context()
    receiver, sender = ctx.Pipe(duplex=False)
    absolute = _absolute(str(spec))
    proc = ctx.Process(target=_child_main, name=f"gs-marl-sandbox[{spec}]", daemon=True,
                       args=(sender, absolute, [dataclasses.asdict(t) for t in tracks],
                             dataclasses.asdict(limits), want_rows))
    proc.start()
    sender.close()
    deadline = time.monotonic() + STARTUP_S
    phase = "start-up"
    result: SandboxResult | None = None
    unresponsive = False
    try:
        while result is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                result = SandboxResult(Verdict(TIMEOUT, f"the sandbox stopped answering during "
                                               f"{phase} (killed)"))
                unresponsive = True
                break
            try:
                ready = receiver.poll(min(remaining, 0.25))
                msg = receiver.recv() if ready else None
            except (EOFError, OSError):
                msg, ready = None, False
                proc.join(2.0)
                result = SandboxResult(_death(proc, phase))
                break
            if msg is None:
                if not proc.is_alive() and not receiver.poll(0.05):
                    result = SandboxResult(_death(proc, phase))
                continue
            if msg[0] == "phase":
                phase = msg[1]
                deadline = time.monotonic() + float(msg[2]) + limits.grace_s
            elif msg[0] == "result":
                result = msg[1]
            if progress is not None and msg[0] != "result":
                progress(msg)
    finally:
        if proc.is_alive() and not unresponsive:
            proc.join(10.0)  # it has answered: let it exit cleanly
        if proc.is_alive():
            proc.kill()
            proc.join(5.0)
        receiver.close()
    if absolute != str(spec):
        result.verdict.message = result.verdict.message.replace(absolute, str(spec))
    if result.submission is not None:
        result.submission["spec"] = str(spec)
        if result.rows is not None:
            result.rows["spec"] = str(spec)
    result.seconds = time.monotonic() - start
    return result


def _death(proc, phase: str) -> Verdict:
    code = proc.exitcode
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
    return Verdict(ERROR, f"the policy's process {how} during {phase}")
