"""Operating-system isolation of the sandbox child: Landlock on Linux, the rules in one place.

The child that imports and runs a submission calls :func:`restrict` before it imports
anything of the submission's. The ruleset (:func:`ruleset`) is, in full:

| what | access |
|---|---|
| the submission's folder, and the paths its manifest declares under ``reads`` | read |
| the Python environment (``sys.prefix``, ``sys.base_prefix``, every ``sys.path`` entry) | read |
| the ``gs_marl`` package itself | read |
| system libraries: ``/usr``, ``/lib``, ``/lib64``, ``/etc/ld.so.cache``, ``/etc/localtime`` | read |
| the child's own ``/proc/<pid>``, ``/proc/cpuinfo``, ``/proc/meminfo``, ``/proc/stat``, ``/sys/devices/system/cpu``, ``/sys/fs/cgroup`` | read |
| ``/dev/null``, ``/dev/zero``, ``/dev/urandom``, ``/dev/random`` | read (``/dev/null`` write) |
| the scratch folder (the child's ``HOME``, ``TMPDIR`` and numba cache; deleted afterwards) | read and write |
| everything else (the board, the repository, ``$HOME``, other processes' ``/proc``) | denied |
| executing any file (``execve``: a shell, a binary written to scratch) | denied |
| TCP ``connect`` and ``bind`` (Landlock ABI 4 and later) | denied |
| abstract Unix sockets and signals to processes outside the sandbox (ABI 6 and later) | denied |
| creating any socket (UDP, pathname Unix, raw, ...), ``connect``, ``bind`` | denied by the seccomp filter of :mod:`gs_marl.sandbox.network` |

Landlock (Linux 5.13+) is unprivileged: a process restricts itself and its future children,
irreversibly. The binding is the three syscalls through :mod:`ctypes` (no dependency).
Where Landlock is missing (macOS, older kernels, disabled), :func:`abi` is 0 and the
sandbox falls back to detection (:mod:`gs_marl.sandbox`: the board is hashed before
and checked after). UDP and pathname Unix sockets are outside Landlock's reach.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from gs_marl.sandbox import network

# Syscall numbers: the same on every architecture (allocated after the unified table).
_CREATE_RULESET, _ADD_RULE, _RESTRICT_SELF = 444, 445, 446
_CREATE_RULESET_VERSION = 1
_RULE_PATH_BENEATH = 1
_PR_SET_NO_NEW_PRIVS = 38

# Filesystem rights (include/uapi/linux/landlock.h), by the ABI that introduced them.
EXECUTE, WRITE_FILE, READ_FILE, READ_DIR = 1 << 0, 1 << 1, 1 << 2, 1 << 3
REMOVE_DIR, REMOVE_FILE, MAKE_CHAR, MAKE_DIR = 1 << 4, 1 << 5, 1 << 6, 1 << 7
MAKE_REG, MAKE_SOCK, MAKE_FIFO, MAKE_BLOCK, MAKE_SYM = 1 << 8, 1 << 9, 1 << 10, 1 << 11, 1 << 12
REFER, TRUNCATE, IOCTL_DEV = 1 << 13, 1 << 14, 1 << 15
_FS_BY_ABI = {1: (1 << 13) - 1, 2: (1 << 14) - 1, 3: (1 << 15) - 1, 4: (1 << 15) - 1, 5: (1 << 16) - 1}
NET_BIND_TCP, NET_CONNECT_TCP = 1 << 0, 1 << 1
SCOPE_ABSTRACT_UNIX_SOCKET, SCOPE_SIGNAL = 1 << 0, 1 << 1
#: Rights that apply to a file (a rule on a file may carry only these).
_FILE_RIGHTS = EXECUTE | WRITE_FILE | READ_FILE | TRUNCATE | IOCTL_DEV

READ = READ_FILE | READ_DIR
WRITE = (
    WRITE_FILE
    | REMOVE_DIR
    | REMOVE_FILE
    | MAKE_DIR
    | MAKE_REG
    | MAKE_SYM
    | MAKE_FIFO
    | MAKE_SOCK
    | REFER
    | TRUNCATE
)

SYSTEM_READS = (
    "/usr",
    "/lib",
    "/lib64",
    "/lib32",
    "/etc/ld.so.cache",
    "/etc/localtime",
    "/proc/cpuinfo",
    "/proc/meminfo",
    "/proc/stat",
    "/sys/devices/system/cpu",
    "/sys/fs/cgroup",
    "/dev/zero",
    "/dev/urandom",
    "/dev/random",
)


@dataclass(frozen=True)
class Rule:
    path: str
    access: int  #: READ, or READ | WRITE

    def __str__(self) -> str:
        return f"{'read+write' if self.access & WRITE_FILE else 'read'} {self.path}"


class _RulesetAttr(ctypes.Structure):
    _fields_ = [
        ("handled_access_fs", ctypes.c_uint64),
        ("handled_access_net", ctypes.c_uint64),
        ("scoped", ctypes.c_uint64),
    ]


class _PathBeneathAttr(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def abi() -> int:
    """The kernel's Landlock ABI version; 0 where there is none (not Linux, too old, off)."""
    if not sys.platform.startswith("linux"):
        return 0
    try:
        version = _libc().syscall(
            _long(_CREATE_RULESET), None, ctypes.c_size_t(0), ctypes.c_uint32(_CREATE_RULESET_VERSION)
        )
    except (OSError, AttributeError):
        return 0
    return max(int(version), 0)


def describe(version: int | None = None, net: bool | None = None) -> str:
    """The protection a sandbox child gets here: ``isolated (Landlock ABI N, seccomp net)``
    (both layers), ``isolated (Landlock ABI N)`` (no seccomp filter: UDP and pathname Unix
    sockets open), ``detected only (seccomp net)`` (no Landlock) or ``detected only``.
    ``net``: whether the seccomp filter applies (default: whether it can be installed here)."""
    version = abi() if version is None else version
    net = network.available() if net is None else net
    layers = [f"Landlock ABI {version}"] if version > 0 else []
    if net:
        layers.append(network.LABEL)
    if version > 0:
        return f"isolated ({', '.join(layers)})"
    return f"detected only ({network.LABEL})" if net else "detected only"


def ruleset(submission_reads: Iterable[str | Path], scratch: str | Path) -> list[Rule]:
    """Every path the child may touch, and how (the table in the module docstring)."""
    reads = [
        *submission_reads,
        sys.prefix,
        sys.base_prefix,
        sys.exec_prefix,
        *[p for p in sys.path if p],
        str(Path(__file__).resolve().parents[1]),  # gs_marl itself
        *SYSTEM_READS,
        f"/proc/{os.getpid()}",
    ]
    rules, seen = [], set()
    for path in reads:
        resolved = os.path.realpath(path)
        if resolved not in seen and os.path.exists(resolved):
            seen.add(resolved)
            rules.append(Rule(resolved, READ))
    rules.append(Rule(os.path.realpath(scratch), READ | WRITE))
    if os.path.exists("/dev/null"):
        rules.append(Rule("/dev/null", READ_FILE | WRITE_FILE))
    return rules


def restrict(rules: Iterable[Rule], version: int | None = None) -> int:
    """Apply ``rules`` to this process and its future children, irreversibly; returns the
    ABI used. Raises OSError if the kernel refuses (the caller decides whether to go on)."""
    version = abi() if version is None else version
    if version <= 0:
        raise OSError("Landlock is not available here")
    libc = _libc()
    handled_fs = _FS_BY_ABI[min(version, 5)]
    attr = _RulesetAttr(
        handled_access_fs=handled_fs,
        handled_access_net=(NET_BIND_TCP | NET_CONNECT_TCP) if version >= 4 else 0,
        scoped=(SCOPE_ABSTRACT_UNIX_SOCKET | SCOPE_SIGNAL) if version >= 6 else 0,
    )
    size = 8 if version < 4 else (16 if version < 6 else 24)
    fd = libc.syscall(_long(_CREATE_RULESET), ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0))
    if fd < 0:
        raise _error("landlock_create_ruleset")
    try:
        for rule in rules:
            allowed = rule.access & handled_fs
            if rule.access & IOCTL_DEV == 0 and rule.path.startswith("/dev/"):
                allowed |= IOCTL_DEV & handled_fs
            target = os.open(rule.path, os.O_PATH | os.O_CLOEXEC)
            try:
                if not os.path.isdir(rule.path):
                    allowed &= _FILE_RIGHTS
                beneath = _PathBeneathAttr(allowed_access=allowed, parent_fd=target)
                if (
                    libc.syscall(
                        _long(_ADD_RULE),
                        _long(fd),
                        _long(_RULE_PATH_BENEATH),
                        ctypes.byref(beneath),
                        _long(0),
                    )
                    != 0
                ):
                    raise _error(f"landlock_add_rule({rule})")
            finally:
                os.close(target)
        if libc.prctl(_long(_PR_SET_NO_NEW_PRIVS), *map(_long, (1, 0, 0, 0))) != 0:
            raise _error("prctl(PR_SET_NO_NEW_PRIVS)")
        if libc.syscall(_long(_RESTRICT_SELF), _long(fd), _long(0)) != 0:
            raise _error("landlock_restrict_self")
    finally:
        os.close(fd)
    return version


def _long(value: int) -> ctypes.c_long:
    """A syscall argument as a full register (``syscall`` is variadic: a bare int is 32 bits)."""
    return ctypes.c_long(value)


def _error(what: str) -> OSError:
    err = ctypes.get_errno()
    return OSError(err, f"{what}: {os.strerror(err)}")
