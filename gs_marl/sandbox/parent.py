"""The parent: :func:`run_contained` starts a fresh interpreter (``python -c``, never a fork)
with a reduced environment and its own ``PYTHONHASHSEED``, sends it the request, and enforces
the time limits from outside, killing a child (and its process group) that stops answering.
"""

from __future__ import annotations

import contextlib
import dataclasses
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
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gs_marl.sandbox import isolation, network
from gs_marl.sandbox.verdicts import (
    ERROR,
    STARTUP_S,
    TIMEOUT,
    Limits,
    SandboxResult,
    Verdict,
    result_from_json,
)
from gs_marl.submissions.loading import split_spec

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


def guard_holds_lock(isolation: str) -> bool:
    """Whether a run under ``isolation`` ("auto", "require", "off", "in-process") guards the
    board holding its lock (detection only), or unlocked (both layers available here: the
    child is then required to apply them, :class:`~gs_marl.sandbox.guards.BoardGuard`)."""
    return isolation not in ("auto", "require") or not isolation_available()


def isolation_available() -> bool:
    """Whether a child here gets both layers: Landlock and the seccomp network filter."""
    return isolation.abi() > 0 and network.available()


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
    ``"auto"`` (Landlock and the seccomp network filter where available, else detection
    only), ``"require"`` (an ERROR verdict where either is unavailable) or ``"off"``. Never raises for the policy's faults.
    """
    start = time.monotonic()
    scratch = tempfile.mkdtemp(prefix="gs-marl-sandbox-")
    absolute = absolute_spec(str(spec))
    request = {
        "spec": absolute,
        "task": task,
        "payload": payload,
        "limits": dataclasses.asdict(limits),
        "scratch": scratch,
        "isolate": {"auto": True, "require": "require", "off": False}[isolation],
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", "from gs_marl.sandbox.child import child_main; child_main()"],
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


def absolute_spec(spec: str) -> str:
    """Path specs made absolute: the child's working directory is its scratch folder."""
    if Path(spec).exists():
        return str(Path(spec).resolve())
    head, attr = split_spec(spec)
    if attr and Path(head).exists():
        return f"{Path(head).resolve()}:{attr}"
    return spec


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
