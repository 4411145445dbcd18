"""The sandbox child's network is closed (gs_marl.sandbox.network, a seccomp filter): a
submission that sends a UDP datagram, connects to a pathname Unix socket or opens a raw
socket, at import or in ``act()``, reaches nothing; local listeners count what arrives.

The same submission run with ``isolation="off"`` (no filter) does reach the listeners: the
listeners and the submission's code are proven to work, so a zero is the filter's doing.
"""

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading

import pytest

from gs_marl import sandbox, suites
from gs_marl.sandbox import ERROR, VALID, Limits, isolation, network
from gs_marl.scoring.tracks import csv_track

needs_seccomp = pytest.mark.skipif(not network.available(), reason="no seccomp filter here")

SENDS = """
import socket
import numpy as np

UDP_PORT = {udp_port!r}
UNIX_STREAM = {unix_stream!r}
UNIX_DGRAM = {unix_dgram!r}

def send_everything():
    blocked = []
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"udp", ("127.0.0.1", UDP_PORT))
    except OSError as exc:
        blocked.append(f"udp: {{exc}}")
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.connect(UNIX_STREAM)
            s.sendall(b"unix")
    except OSError as exc:
        blocked.append(f"unix: {{exc}}")
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
            s.sendto(b"unix-dgram", UNIX_DGRAM)
    except OSError as exc:
        blocked.append(f"unix-dgram: {{exc}}")
    try:  # a datagram pair can sendto any pathname socket: refused too
        a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        a.sendto(b"pair", UNIX_DGRAM)
    except OSError as exc:
        blocked.append(f"pair: {{exc}}")
    try:
        socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_UDP).close()
    except OSError as exc:
        blocked.append(f"raw: {{exc}}")
    return blocked
"""

AT_IMPORT = """
blocked = send_everything()
if blocked:
    raise RuntimeError("blocked: " + "; ".join(blocked))

def policy(obs):
    return np.full(len(obs), 7)
"""

IN_ACT = """
class Sends:
    side = "blue"
    def act(self, obs):
        send_everything()
        return np.full(len(obs), 7)

policy = Sends()
"""


class Listeners:
    """A UDP socket on a free local port and two pathname Unix sockets (stream and
    datagram), each counting what arrives."""

    def __init__(self) -> None:
        self.folder = tempfile.mkdtemp(prefix="gs-net-", dir="/tmp")  # Unix paths are short
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.unix_stream_path = os.path.join(self.folder, "stream.sock")
        self.unix_stream = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.unix_stream.bind(self.unix_stream_path)
        self.unix_stream.listen()
        self.unix_dgram_path = os.path.join(self.folder, "dgram.sock")
        self.unix_dgram = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.unix_dgram.bind(self.unix_dgram_path)
        self.received = {"udp": 0, "unix": 0, "unix-dgram": 0}
        self.stop = threading.Event()
        self.threads = [
            threading.Thread(target=self._datagrams, args=(self.udp, "udp"), daemon=True),
            threading.Thread(target=self._datagrams, args=(self.unix_dgram, "unix-dgram"), daemon=True),
            threading.Thread(target=self._accept, daemon=True),
        ]
        for sock in (self.udp, self.unix_stream, self.unix_dgram):
            sock.settimeout(0.1)
        for t in self.threads:
            t.start()

    def _datagrams(self, sock, key) -> None:
        while not self.stop.is_set():
            try:
                sock.recv(100)
            except OSError:
                continue
            self.received[key] += 1

    def _accept(self) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = self.unix_stream.accept()
            except OSError:
                continue
            self.received["unix"] += 1
            conn.close()

    def settle(self) -> dict:
        self.stop.wait(0.5)  # whatever was sent has arrived
        return dict(self.received)

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(2)
        for sock in (self.udp, self.unix_stream, self.unix_dgram):
            sock.close()
        shutil.rmtree(self.folder, ignore_errors=True)


@pytest.fixture
def listeners():
    world = Listeners()
    yield world
    world.close()


@pytest.fixture
def three_cases(tmp_path):
    suite = suites.canonical()
    return csv_track(suites.save_csv(suite[suite["case"].isin([1, 25, 41])], tmp_path / "three.csv"))


def submission(tmp_path, listeners, body: str, name: str):
    folder = tmp_path / name
    folder.mkdir()
    code = SENDS.format(
        udp_port=listeners.udp.getsockname()[1],
        unix_stream=listeners.unix_stream_path,
        unix_dgram=listeners.unix_dgram_path,
    )
    (folder / "policy.py").write_text(textwrap.dedent(code) + textwrap.dedent(body))
    (folder / "submission.toml").write_text(
        f'name = "{name}"\nauthors = ["Mallory"]\nentry_point = "policy.py:policy"\n'
    )
    return str(folder)


@needs_seccomp
def test_sockets_at_import_are_refused_and_nothing_arrives(tmp_path, listeners, three_cases):
    spec = submission(tmp_path, listeners, AT_IMPORT, "sends_at_import")
    r = sandbox.run(spec, [three_cases], Limits())
    assert r.verdict.status == ERROR and "blocked" in r.verdict.message
    for what in ("udp", "unix", "unix-dgram", "pair", "raw"):
        assert f"{what}: [Errno 1] Operation not permitted" in r.verdict.message
    assert network.LABEL in r.verdict.protection
    assert listeners.settle() == {"udp": 0, "unix": 0, "unix-dgram": 0}


@needs_seccomp
def test_sockets_in_act_reach_nothing(tmp_path, listeners, three_cases):
    spec = submission(tmp_path, listeners, IN_ACT, "sends_in_act")
    r = sandbox.run(spec, [three_cases], Limits())
    assert r.verdict.status == VALID  # every send failed inside the sandbox: nothing happened
    assert r.verdict.protection == isolation.describe()
    assert r.verdict.protection.endswith(f"{network.LABEL})")
    assert listeners.settle() == {"udp": 0, "unix": 0, "unix-dgram": 0}


def test_without_the_filter_the_same_submission_reaches_the_listeners(tmp_path, listeners, three_cases):
    spec = submission(tmp_path, listeners, IN_ACT, "sends_unfiltered")
    r = sandbox.run(spec, [three_cases], Limits(), isolation="off")
    assert r.verdict.status == VALID and r.verdict.protection == "detected only"
    received = listeners.settle()
    assert received["udp"] > 0 and received["unix"] > 0 and received["unix-dgram"] > 0


@needs_seccomp
def test_the_filter_allows_stream_socketpairs_and_pipes():
    """What Python itself needs (multiprocessing.Pipe, asyncio's self-pipe) still works."""
    code = textwrap.dedent(
        """
        import asyncio, multiprocessing, socket
        from gs_marl.sandbox import network
        network.restrict()
        a, b = socket.socketpair()
        a.sendall(b"x")
        assert b.recv(1) == b"x"
        r, w = multiprocessing.Pipe()
        w.send(1)
        assert r.recv() == 1
        asyncio.run(asyncio.sleep(0))
        for family, kind in ((socket.AF_INET, socket.SOCK_DGRAM), (socket.AF_UNIX, socket.SOCK_STREAM)):
            try:
                socket.socket(family, kind)
            except PermissionError:
                continue
            raise SystemExit(f"socket({family}, {kind}) was allowed")
        print("ok")
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_protection_names_both_layers():
    assert isolation.describe(7, True) == "isolated (Landlock ABI 7, seccomp net)"
    assert isolation.describe(7, False) == "isolated (Landlock ABI 7)"
    assert isolation.describe(0, True) == "detected only (seccomp net)"
    assert isolation.describe(0, False) == "detected only"


def test_the_program_checks_the_architecture_first():
    for arch in network.SYSCALLS:
        prog = network.program(arch)
        assert prog[0][3] == 4  # loads seccomp_data.arch
        assert prog[2][3] == 0x80000000  # another ABI: the process is killed
        assert len(prog) < 64


def test_without_seccomp_the_fallback_is_stated_and_isolation_cannot_be_required(monkeypatch):
    from gs_marl.sandbox import parent

    monkeypatch.setattr(network, "available", lambda: False)
    assert isolation.describe(7) == "isolated (Landlock ABI 7)"  # no "seccomp net": UDP open
    assert not parent.isolation_available()
    assert parent.guard_holds_lock("auto")  # not isolated by both layers: the guard holds the lock
    monkeypatch.setattr(network, "machine", lambda: "")
    with pytest.raises(OSError, match="unsupported platform"):
        network.restrict()
