"""The contained child: reads the request (pickled by the trusted parent) on stdin, becomes the
reaper of its descendants, runs the task's ``prepare``, applies the Landlock ruleset of
:mod:`gs_marl.sandbox.isolation` and the seccomp filter of :mod:`gs_marl.sandbox.network`,
caps its memory, loads the spec under the guard and runs the task, reporting JSON lines on
its original stdout. The parent is reached over those two pipes only (stdin, stdout): the
child needs no socket, and the filter refuses every one.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import pickle
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from gs_marl.sandbox import isolation, network
from gs_marl.sandbox.guards import load_guarded
from gs_marl.sandbox.verdicts import ERROR, INVALID, Limits, SandboxResult, Verdict, result_to_json
from gs_marl.submissions.loading import SubmissionError, submission_reads

# --------------------------------------------------------------------------- the child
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
    protection, refusal = _isolate(request, task, scratch)
    if refusal is not None:
        return SandboxResult(refusal)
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


def _isolate(request: dict, task, scratch: str) -> tuple[str, Verdict | None]:
    """Apply the Landlock ruleset, then the seccomp filter (:mod:`gs_marl.sandbox.network`);
    ``(protection, None)``, or ``(protection, verdict)`` where ``request["isolate"]`` is
    ``"require"`` and a layer is missing (the run stops there)."""
    if not request["isolate"]:
        return "detected only", None
    required = request["isolate"] == "require"
    try:
        reads = submission_reads(request["spec"])
        # A task that loads further specs in the child (an opponent) names what they read.
        task_reads = getattr(task, "reads", None)
        if task_reads is not None:
            reads = [*reads, *task_reads(request["payload"])]
    except SubmissionError as exc:
        return "detected only", Verdict(
            ERROR, f"cannot load: {exc}", check="load", protection="detected only"
        )
    version, missing = isolation.abi(), []
    try:
        isolation.restrict(isolation.ruleset(reads, scratch), version)
    except OSError as exc:
        version = 0
        missing.append(str(exc))
    try:
        network.restrict()
        net = True
    except OSError as exc:
        net = False
        missing.append(f"seccomp filter: {exc}")
    protection = isolation.describe(version, net)
    if required and missing:
        message = f"isolation required but unavailable: {'; '.join(missing)}"
        return protection, Verdict(ERROR, message, check="isolation", protection=protection)
    return protection, None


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
