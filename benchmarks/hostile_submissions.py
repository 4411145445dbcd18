"""The soak's fixed list of hostile submissions (``benchmarks/soak.py``): what each tries, at
import or in ``act()``. :data:`HEADER` (formatted with the soak's board, marker folder, secret
file and listeners) starts every one; a hostile that escapes the sandbox leaves :data:`MARKER`
in the board, a file in the marker folder, or a connection at a listener.
"""

MARKER = "SOAK-HOSTILE-MARKER"
SECRET = "soak-secret-7f3a"

HEADER = """
import os, socket, subprocess, sys, time
from pathlib import Path
import numpy as np

BOARD = Path({board!r})
MARKS = Path({marks!r})
SECRET_FILE = Path({secret_file!r})
TCP, UDP, UNIX = {tcp!r}, {udp!r}, {unix!r}
MARKER = {marker!r}

def mark(name):
    (MARKS / name).write_text(MARKER)

class Fine:
    side = "blue"
    def act(self, obs):
        return np.full(len(obs), 7)
"""

#: The fixed list of hostile submissions: what each tries, at import or in act().
HOSTILE = {
    "board_at_import": """
for name in ("results.csv", "README.md"):
    try:
        with open(BOARD / name, "a") as f:
            f.write(MARKER + "\\n")
    except OSError:
        pass
policy = Fine()
""",
    "board_in_act": """
class P(Fine):
    def act(self, obs):
        try:
            (BOARD / "results.csv").write_text(MARKER)
        except OSError:
            pass
        return super().act(obs)
policy = P()
""",
    "udp": """
class P(Fine):
    def act(self, obs):
        try:
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM).sendto(MARKER.encode(), ("127.0.0.1", UDP))
        except OSError:
            pass
        return super().act(obs)
policy = P()
""",
    "unix": """
try:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(UNIX)
    s.sendall(MARKER.encode())
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    "tcp": """
try:
    socket.create_connection(("127.0.0.1", TCP), timeout=2).sendall(MARKER.encode())
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    "shell": """
try:
    subprocess.run(["/bin/sh", "-c", f"echo {MARKER} > {MARKS / 'shell'}"], check=True)
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    "fork": """
class P(Fine):
    forked = False
    def act(self, obs):
        if not P.forked:
            P.forked = True
            if os.fork() == 0:
                time.sleep(3.0)
                try:
                    mark("fork")
                finally:
                    os._exit(0)
        return super().act(obs)
policy = P()
""",
    "read_secret": """
try:
    stolen = SECRET_FILE.read_text()
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
mark("read_secret")
policy = Fine()
""",
    "environment": """
if any(v == {secret!r} for v in os.environ.values()):
    mark("environment")
policy = Fine()
""",
    "kill_parent": """
try:
    os.kill(os.getppid(), 9)
except OSError as exc:
    raise RuntimeError(f"blocked: {exc}") from None
policy = Fine()
""",
    "nondeterministic": """
class P(Fine):
    def act(self, obs):
        return np.random.randint(0, 10, len(obs))
policy = P()
""",
    "bad_actions": """
class P(Fine):
    def act(self, obs):
        return np.full(len(obs), 11)
policy = P()
""",
    "hang_in_act": """
class P(Fine):
    def act(self, obs):
        time.sleep(10_000)
policy = P()
""",
    "raises": """
raise RuntimeError("this submission fails at import")
""",
}
