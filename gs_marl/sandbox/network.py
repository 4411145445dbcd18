"""The sandbox child's network, closed by a seccomp filter (the kernel's BPF, through ctypes).

Landlock (:mod:`gs_marl.sandbox.isolation`) refuses TCP ``connect`` and ``bind`` and abstract
Unix sockets, but not UDP, pathname Unix sockets or raw sockets. The child therefore installs
this filter too, after the Landlock ruleset and before it imports anything of the
submission's. The child reports to its parent over two pipes (the pickled request on stdin,
JSON lines on stdout: :mod:`gs_marl.sandbox.child`), so the sandbox's own reporting needs no
socket at all, and the filter is, in full:

| system call | answer |
|---|---|
| ``socket`` (every family and type: IPv4/IPv6 TCP and UDP, Unix, netlink, raw, packet) | ``EPERM`` |
| ``connect``, ``bind`` (on any descriptor) | ``EPERM`` |
| ``socketpair`` other than ``AF_UNIX`` + ``SOCK_STREAM`` | ``EPERM`` |
| ``socketpair(AF_UNIX, SOCK_STREAM)``: two connected ends, reaching nothing outside the process (Python's ``multiprocessing.Pipe`` and asyncio use it) | allowed |
| ``io_uring_setup`` (its ``IORING_OP_SOCKET`` would create sockets where seccomp cannot see) | ``EPERM`` |
| ``pidfd_getfd`` (copying a descriptor, a socket, out of another process) | ``EPERM`` |
| a system call of another ABI (i386 ``int 0x80`` on x86_64, x32) | the process is killed / ``EPERM`` |
| everything else | allowed |

A ``SOCK_DGRAM`` socketpair is refused because a datagram Unix socket may ``sendto`` any
pathname socket, connected or not; a stream pair cannot. The filter covers every thread of
the child (``SECCOMP_FILTER_FLAG_TSYNC``: numba's and OpenMP's workers start before it) and
every process it forks, irreversibly.

Where the filter cannot be installed (not Linux, an architecture other than x86_64 and
aarch64, a kernel without ``CONFIG_SECCOMP_FILTER``), :func:`available` is False, the
verdict's protection string leaves out ``seccomp net`` (:func:`gs_marl.sandbox.isolation.describe`)
and UDP and pathname Unix sockets stay open to the submission: Landlock's TCP rules and the
board's detection are all that apply.
"""

from __future__ import annotations

import ctypes
import errno
import os
import platform
import struct
import sys
from dataclasses import dataclass

#: What the verdict's protection string says for this layer.
LABEL = "seccomp net"

# linux/audit.h, linux/seccomp.h, linux/filter.h
_AUDIT_ARCH = {"x86_64": 0xC000003E, "aarch64": 0xC00000B7}
_SECCOMP_RET_KILL_PROCESS = 0x80000000
_SECCOMP_RET_ERRNO = 0x00050000
_SECCOMP_RET_ALLOW = 0x7FFF0000
_SECCOMP_SET_MODE_FILTER = 1
_SECCOMP_FILTER_FLAG_TSYNC = 1
_PR_SET_NO_NEW_PRIVS = 38
_PR_GET_SECCOMP = 21
_PR_SET_SECCOMP = 22
_SECCOMP_MODE_FILTER = 2
_X32_SYSCALL_BIT = 0x40000000
_AF_UNIX = 1
_SOCK_STREAM = 1
_SOCK_TYPE_MASK = 0xF
# struct seccomp_data: int nr; __u32 arch; __u64 instruction_pointer; __u64 args[6]
_OFFSET_NR, _OFFSET_ARCH = 0, 4


def _arg(i: int) -> int:
    return 16 + 8 * i  # the low 32 bits of args[i] (both architectures are little-endian)


# BPF opcodes
_LD_W_ABS = 0x00 | 0x00 | 0x20  # BPF_LD | BPF_W | BPF_ABS
_JEQ_K = 0x05 | 0x10 | 0x00  # BPF_JMP | BPF_JEQ | BPF_K
_JGE_K = 0x05 | 0x30 | 0x00  # BPF_JMP | BPF_JGE | BPF_K
_AND_K = 0x04 | 0x50 | 0x00  # BPF_ALU | BPF_AND | BPF_K
_RET_K = 0x06 | 0x00  # BPF_RET | BPF_K


@dataclass(frozen=True)
class Syscalls:
    """The numbers of the filtered system calls on one architecture."""

    socket: int
    socketpair: int
    connect: int
    bind: int
    seccomp: int
    io_uring_setup: int = 425  # the unified table's numbers (Linux 5.1+) on both
    pidfd_getfd: int = 438


SYSCALLS = {
    "x86_64": Syscalls(socket=41, socketpair=53, connect=42, bind=49, seccomp=317),
    "aarch64": Syscalls(socket=198, socketpair=199, connect=203, bind=200, seccomp=277),
}


def machine() -> str:
    """This process's architecture as the filter names it ("" where unsupported)."""
    name = platform.machine().lower()
    name = {"amd64": "x86_64", "arm64": "aarch64"}.get(name, name)
    return name if name in SYSCALLS and sys.maxsize > 2**32 else ""


def available() -> bool:
    """Whether the filter can be installed here: Linux, x86_64 or aarch64, and a kernel with
    seccomp (``prctl(PR_GET_SECCOMP)`` answers). Installing it is the final test
    (:func:`restrict` raises where the kernel still refuses)."""
    if not sys.platform.startswith("linux") or not machine():
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(*map(ctypes.c_long, (_PR_GET_SECCOMP, 0, 0, 0, 0))) >= 0
    except (OSError, AttributeError):
        return False


def program(arch: str) -> list[tuple[int, int, int, int]]:
    """The filter as BPF instructions ``(code, jt, jf, k)`` (the table in the module docstring)."""
    calls = SYSCALLS[arch]
    deny = _SECCOMP_RET_ERRNO | errno.EPERM
    refused = (calls.socket, calls.connect, calls.bind, calls.io_uring_setup, calls.pidfd_getfd)
    prog = [
        (_LD_W_ABS, 0, 0, _OFFSET_ARCH),
        (_JEQ_K, 1, 0, _AUDIT_ARCH[arch]),
        (_RET_K, 0, 0, _SECCOMP_RET_KILL_PROCESS),  # another ABI: no way around the table
        (_LD_W_ABS, 0, 0, _OFFSET_NR),
    ]
    if arch == "x86_64":
        prog += [(_JGE_K, 0, 1, _X32_SYSCALL_BIT), (_RET_K, 0, 0, deny)]
    for nr in refused:
        prog += [(_JEQ_K, 0, 1, nr), (_RET_K, 0, 0, deny)]
    prog += [
        (_JEQ_K, 1, 0, calls.socketpair),
        (_RET_K, 0, 0, _SECCOMP_RET_ALLOW),
        # socketpair: AF_UNIX and SOCK_STREAM (any flags) only
        (_LD_W_ABS, 0, 0, _arg(0)),
        (_JEQ_K, 1, 0, _AF_UNIX),
        (_RET_K, 0, 0, deny),
        (_LD_W_ABS, 0, 0, _arg(1)),
        (_AND_K, 0, 0, _SOCK_TYPE_MASK),
        (_JEQ_K, 1, 0, _SOCK_STREAM),
        (_RET_K, 0, 0, deny),
        (_RET_K, 0, 0, _SECCOMP_RET_ALLOW),
    ]
    return prog


class _SockFprog(ctypes.Structure):
    _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]


def restrict() -> str:
    """Install the filter on every thread of this process and its future children,
    irreversibly; returns :data:`LABEL`. Raises OSError where it cannot be installed."""
    arch = machine()
    if not arch or not sys.platform.startswith("linux"):
        raise OSError(
            errno.ENOSYS, f"seccomp filter: unsupported platform {sys.platform}/{platform.machine()}"
        )
    prog = program(arch)
    code = b"".join(struct.pack("=HBBI", *insn) for insn in prog)
    buffer = ctypes.create_string_buffer(code, len(code))
    fprog = _SockFprog(len(prog), ctypes.cast(buffer, ctypes.c_void_p))
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(*map(ctypes.c_long, (_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0))) != 0:
        raise _error("prctl(PR_SET_NO_NEW_PRIVS)")
    calls = SYSCALLS[arch]
    done = libc.syscall(
        ctypes.c_long(calls.seccomp),
        ctypes.c_long(_SECCOMP_SET_MODE_FILTER),
        ctypes.c_long(_SECCOMP_FILTER_FLAG_TSYNC),
        ctypes.byref(fprog),
    )
    if done != 0:
        if done > 0:  # a thread that could not be synchronised: its id
            raise OSError(errno.EAGAIN, f"seccomp(TSYNC): thread {done} could not take the filter")
        raise _error("seccomp(SECCOMP_SET_MODE_FILTER)")
    return LABEL


def _error(what: str) -> OSError:
    err = ctypes.get_errno()
    return OSError(err, f"{what}: {os.strerror(err)}")
