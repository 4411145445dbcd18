"""Guards: a policy seen through the checks (time per call and per play, the action contract),
the load under a time limit, and :class:`BoardGuard`, which copies the board's files before a
run and restores them after (a change is an INVALID verdict).
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gs_marl import io
from gs_marl.actions import ActionError, returned_blue, returned_red
from gs_marl.sandbox.verdicts import (
    ERROR,
    INVALID,
    TIMEOUT,
    Limits,
    PolicyFault,
    SandboxResult,
    Verdict,
    where_raised,
)
from gs_marl.submissions.loading import SubmissionError, load_submission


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
            return returned_blue(out, n)
        except ActionError as exc:
            self._fault(INVALID, f"act() {exc}", exc.game, check="actions")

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
            return returned_red(out, n, self.config)
        except ActionError as exc:
            self._fault(INVALID, f"act() {exc}", exc.game, check="actions")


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


def load_guarded(spec: str, limits: Limits, side: str | None = None):
    """``(submission, None)`` or ``(None, verdict)``: the spec loaded under the load limit
    (``side``: the side it must play, as :func:`~gs_marl.submissions.loading.load_submission`)."""
    previous = _arm_alarm(limits.load_s)
    try:
        return load_submission(spec, side=side), None
    except _CallTimeout:
        return None, Verdict(TIMEOUT, f"loading took longer than {limits.load_s:g} s", check="time")
    except MemoryError as exc:
        return None, Verdict(ERROR, f"loading ran out of memory: {exc}", check="memory")
    except SubmissionError as exc:
        return None, Verdict(ERROR, f"cannot load: {exc}" + where_raised(exc.__cause__), check="load")
    except (Exception, SystemExit) as exc:
        return None, Verdict(
            ERROR, f"cannot load {spec}: {type(exc).__name__}: {exc}" + where_raised(exc), check="load"
        )
    finally:
        _disarm_alarm(previous)


# --------------------------------------------------------------------------- the board guard
class BoardGuard:
    """The board's files copied before a submission runs and checked after. :meth:`judge`
    turns a change into an INVALID verdict (rows dropped) and restores every file from the
    copy kept here. ``None`` guards nothing.

    ``hold=True`` (detection only: the submission could write the board): the board's lock
    and the figures' lock are held from the copy to the check, so any change is the
    submission's. ``hold=False`` (the child is isolated: Landlock refuses it the board): no
    lock is held. The copy is taken between two reads of the board's generation
    (:func:`gs_marl.io.generation`) that agree; at the end a change with the generation
    unchanged is the submission's (checked again, and restored, under the lock), while a
    changed generation means writers have been in between, and nothing is compared
    (:attr:`compared` False: the isolation is the protection). ``figures/`` is left out of
    the unlocked comparison: it is drawn under its own lock, outside the generation."""

    #: how long an unlocked copy waits for a writer to finish before taking the lock
    QUIET_S = 5.0

    def __init__(self, board_dir: str | Path | None, hold: bool = True) -> None:
        self.board_dir = Path(board_dir) if board_dir is not None else None
        self.hold = hold
        self.copy: dict[str, bytes] = {}
        self.generation: int | None = None
        self.compared = True
        self._locks: list = []

    def __enter__(self) -> BoardGuard:
        if self.board_dir is None or not self.board_dir.is_dir():
            self.board_dir = None
            return self
        if self.hold:
            self._locks = [io.lock(self.board_dir), io.lock(self.board_dir, name=io.FIGURE_LOCK)]
            for held in self._locks:
                held.acquire()
            self.copy = self._files()
            return self
        deadline = time.monotonic() + self.QUIET_S
        while time.monotonic() < deadline:
            before = io.generation(self.board_dir)
            copy = self._files()
            if before % 2 == 0 and io.generation(self.board_dir) == before:
                self.copy, self.generation = copy, before
                return self
            time.sleep(0.05)
        held = io.lock(self.board_dir)  # a slow writer, or one that died holding the lock
        with held:
            self.copy = self._files()
        self.generation = held.generation_after
        return self

    def __exit__(self, *exc) -> None:
        for held in reversed(self._locks):
            held.release()
        self._locks = []

    def _files(self) -> dict[str, bytes]:
        out = {}
        skip = {io.BOARD_LOCK, io.GENERATION, io.FIGURE_LOCK, io.COMMIT_LOCK}
        for path in sorted(self.board_dir.rglob("*")):
            rel = path.relative_to(self.board_dir)
            if not path.is_file() or path.name in skip or io.is_temporary(path.name):
                continue  # a writer's temp file, prepared beside its target, is not the board
            if not self.hold and rel.parts[0] == "figures":
                continue
            with contextlib.suppress(OSError):
                out[rel.as_posix()] = path.read_bytes()
        return out

    def changed(self) -> list[str]:
        if self.board_dir is None:
            return []
        now = self._files()  # the copy holds the bytes themselves: compare them, no digest needed
        return sorted(k for k in set(now) | set(self.copy) if now.get(k) != self.copy.get(k))

    def restore(self, names: Sequence[str]) -> None:
        for name in names:
            path = self.board_dir / name
            if name in self.copy:
                io.atomic_write(path, self.copy[name])
            elif path.exists() or path.is_symlink():
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                else:
                    path.unlink()

    def judge(self, result: SandboxResult) -> SandboxResult:
        """INVALID, with the files restored, if the submission changed the board."""
        if self.board_dir is None:
            return result
        if not self.hold and io.generation(self.board_dir) != self.generation:
            self.compared = False  # writers have been in between: not comparable
            return result
        changed = self.changed()
        if changed and not self.hold:
            held = io.lock(self.board_dir)  # confirm, and restore, with writers kept out
            with held:
                changed = self.changed() if held.generation_before == self.generation else []
                if changed:
                    self.restore(changed)
        elif changed:
            self.restore(changed)
        if changed:
            result.verdict = Verdict(
                INVALID, f"the submission modified the board: {', '.join(changed)} (restored)", check="board"
            )
            result.rows = None
        return result
