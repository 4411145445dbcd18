"""Files written whole or not at all, and the lock that serialises writers of one folder.

Every writer of a shared folder (the board's ``leaderboard/``, a sweep's folder, the
sandbox's board guard) goes through :func:`atomic_write` (temp file in the same directory,
then ``os.replace``) and, where several processes may write, :func:`lock`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from filelock import FileLock

#: The lock file of a board folder (left out of what the sandbox's board guard compares).
BOARD_LOCK = ".results.lock"


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temp file in the same directory and os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the board is for everyone
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def lock(directory: str | Path, timeout: float = 600, name: str = BOARD_LOCK) -> FileLock:
    """The lock of ``directory`` (created if missing): one writer at a time."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    return FileLock(str(Path(directory) / name), timeout=timeout)
