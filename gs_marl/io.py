"""Files written whole or not at all, and the lock that serialises writers of one folder.

Every writer of a shared folder (the board's ``leaderboard/``, a sweep's folder, the
sandbox's board guard) goes through :func:`atomic_write` (temp file in the same directory,
then ``os.replace``) and, where several processes may write, :func:`lock`.

The board's lock (:data:`BOARD_LOCK`) also keeps a **generation**, a counter in
:data:`GENERATION` beside it: odd while a holder may be writing, even once it released
(:func:`generation`). A reader that compares the folder with an earlier copy without taking
the lock (the sandbox's board guard, a writer that prepared its change unlocked) knows from
an unchanged even generation that no writer has been in between. Each holder first deletes
the temp files that writers killed mid-write left behind (:func:`sweep_temporaries`: their
names carry the writer's process id). Where ``GS_MARL_LOCK_LOG`` names a file, every release
appends one JSON line (``pid``, ``command``, ``folder``, ``held_s``, ``waited_s``) to it:
``benchmarks/lock_hold.py`` and ``benchmarks/soak.py`` read the longest hold from there.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from filelock import FileLock

#: The lock file of a board folder (left out of what the sandbox's board guard compares).
BOARD_LOCK = ".results.lock"
#: The board's generation counter, beside the lock (also left out of the comparison).
GENERATION = ".results.generation"
#: The lock the board's figures are drawn under (:mod:`gs_marl.board.commit`), not the board's.
FIGURE_LOCK = ".figures.lock"
#: The lock the board's writers queue under while they prepare a change (:mod:`gs_marl.board.commit`).
COMMIT_LOCK = ".commit.lock"
#: Environment variable: a file every lock release appends its hold time to (JSON lines).
LOCK_LOG = "GS_MARL_LOCK_LOG"
#: Temp files of :func:`atomic_write`: ``.NAME.PID.XXXX.tmp`` (the writer's process id).
_TEMPORARY = re.compile(r"^\..*\.(\d+)\.[^.]+\.tmp$")
#: What the lock log calls this process (:func:`set_lock_label`; default its command line).
_label = ""


def set_lock_label(label: str) -> None:
    """Name this process in the lock log (``gs-marl submit``: the CLI sets its command)."""
    global _label
    _label = label


def atomic_write(path: str | Path, data: str | bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` through a temp file in the same directory and os.replace
    (``durable``: fsync the temp file first)."""
    tmp = prepare_write(path, data, durable)
    try:
        os.replace(tmp, path)
    except BaseException:
        discard(tmp)
        raise


def prepare_write(path: str | Path, data: str | bytes, durable: bool = True) -> Path:
    """The first half of :func:`atomic_write`: ``data`` in a temp file beside ``path``
    (written and fsynced), returned for an ``os.replace`` onto ``path`` later, under a lock
    held only for the rename (or :func:`discard`). A writer killed in between leaves the temp
    file for the next holder of the lock to sweep."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            if durable:
                os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the board is for everyone
    except BaseException:
        discard(tmp)
        raise
    return Path(tmp)


def discard(tmp: str | Path | None) -> None:
    """Delete a temp file of :func:`prepare_write` that will not be renamed."""
    if tmp is not None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


class TimedLock(FileLock):
    """:class:`filelock.FileLock` that measures how long it is held (outermost acquire to
    release), keeps the board's generation and logs each hold where :data:`LOCK_LOG` says."""

    _generation: Path | None = None  #: the board's generation file, set by :func:`lock`
    _held_since = 0.0
    _waited = 0.0
    #: the board's generation when this holder took the lock, and when it released it
    generation_before: int | None = None
    generation_after: int | None = None

    def acquire(self, *args, **kwargs):
        asked = time.monotonic()
        proxy = super().acquire(*args, **kwargs)
        if self.lock_counter == 1:
            self._held_since = time.monotonic()
            self._waited = self._held_since - asked
            if self._generation is not None:
                sweep_temporaries(self._generation.parent)
                self.generation_before = generation(self._generation.parent)
                _bump(self._generation, odd=True)
        return proxy

    def release(self, force: bool = False) -> None:
        outermost = self.is_locked and (force or self.lock_counter == 1)
        if outermost and self._generation is not None:
            self.generation_after = _bump(self._generation, odd=False)
        super().release(force=force)
        if outermost:
            _log_hold(self.lock_file, time.monotonic() - self._held_since, self._waited)


def lock(directory: str | Path, timeout: float = 600, name: str = BOARD_LOCK) -> TimedLock:
    """The lock of ``directory`` (created if missing): one writer at a time. The board's lock
    (the default name) keeps the folder's generation (:func:`generation`)."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    generation = Path(directory) / GENERATION if name == BOARD_LOCK else None
    held = TimedLock(str(Path(directory) / name), timeout=timeout)
    held._generation = generation
    return held


def generation(directory: str | Path) -> int:
    """The board folder's generation: even when no holder of its lock is writing (0 before
    any); odd while one is, or after one died holding it (the next holder makes it right)."""
    try:
        return int((Path(directory) / GENERATION).read_text().strip() or 0)
    except (OSError, ValueError):
        return 0


def _bump(path: Path, odd: bool) -> int:
    value = generation(path.parent) + 1
    if (value % 2 == 1) != odd:
        value += 1
    atomic_write(path, f"{value}\n", durable=False)  # a counter compared while running: no fsync
    return value


def sweep_temporaries(directory: str | Path) -> list[Path]:
    """Delete the temp files under ``directory`` whose writer process is gone (killed between
    creating and renaming them); returns what it deleted."""
    removed = []
    for path in Path(directory).rglob(".*.tmp"):
        match = _TEMPORARY.match(path.name)
        if match is None or _alive(int(match.group(1))):
            continue
        with contextlib.suppress(OSError):
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
            removed.append(path)
    return removed


def is_temporary(name: str) -> bool:
    """Whether ``name`` is that of a temp file of :func:`atomic_write`."""
    return _TEMPORARY.match(name) is not None


def temporaries(directory: str | Path) -> list[Path]:
    """The temp files under ``directory``, live writers' included."""
    return sorted(p for p in Path(directory).rglob(".*.tmp") if _TEMPORARY.match(p.name))


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _log_hold(lock_file: str, held_s: float, waited_s: float) -> None:
    target = os.environ.get(LOCK_LOG)
    if not target:
        return
    record = {
        "pid": os.getpid(),
        "command": _label or " ".join(Path(a).name if i == 0 else a for i, a in enumerate(sys.argv[:3])),
        "folder": str(Path(lock_file).parent),
        "lock": Path(lock_file).name,
        "held_s": round(held_s, 4),
        "waited_s": round(waited_s, 4),
        "time": time.time(),
    }
    line = (json.dumps(record) + "\n").encode()
    with contextlib.suppress(OSError):
        fd = os.open(target, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)  # one write under PIPE_BUF with O_APPEND: lines never interleave
        finally:
            os.close(fd)


def typed_columns(frame, path, columns, ints=(), floats=(), coerce_floats: bool = False):
    """``frame`` (a CSV read as strings) with exactly ``columns`` in order, the ``ints``
    columns as int64 and the ``floats`` as float64 (with ``coerce_floats``, a value that is
    not a number reads as NaN); a ValueError names the file and the first missing column."""
    import pandas as pd

    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column {missing[0]!r}")
    for col in ints:
        frame[col] = frame[col].astype("int64")
    for col in floats:
        values = pd.to_numeric(frame[col], errors="coerce") if coerce_floats else frame[col]
        frame[col] = values.astype("float64")
    return frame.loc[:, list(columns)]
