"""Short critical sections: the board's writers prepare their change without the lock and hold
it only to check and write.

:func:`commit` is the one writer of ``results.csv`` and ``README.md``. Without the lock it
notes the board's state (:func:`state`: the lock's generation and the size, inode and
modification time of every input file), reads the rows, applies the change, renders the CSV
and the README and writes each to a temp file beside it (fsynced); then it takes the lock
and, if the state is still the one it read, renames the temp files into place and releases:
the lock is held for the check and two renames.

Writers of the rows queue for each other under a lock of their own, :data:`COMMIT_LOCK`,
held from the first read to the rename: two merges must be serial anyway, and without the
queue a writer whose preparation takes seconds is overtaken again and again under load (a
soak with four writers at a load of 8 saw it). Nothing else waits on that lock: scoring,
the best-response search, ``evaluate`` and the board guard never take it, and the board's
own lock is taken only for the check and the renames. If another holder of the board's
lock got in between even so (a submission's notes, a guard restoring a file), the work is
redone from the new state (up to ``attempts`` times; then once more with the board's lock
held throughout, so the writer still finishes). The figures are drawn afterwards under a
third lock (:data:`FIGURE_LOCK`), and only while the board is still in the state this writer
committed (a later writer draws its own).

:func:`update` (merge new rows), :func:`withdraw` (drop an entry) and
:func:`record_exploitability` (a row of the exploitability track, with the README) are the
changes the commands make; ``gs-marl board`` commits an unchanged frame (the README alone).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from gs_marl import io
from gs_marl.board import exploitability
from gs_marl.board.exploitability import EXPLOITABILITY, merged_text
from gs_marl.board.readme import draw_figures, readme_text
from gs_marl.board.store import FIGURES, README, RESULTS, merge, read_results, results_text
from gs_marl.board.verify import mixed_entries

#: The lock the figures are drawn under (not the board's: submits and evaluates never wait on it).
FIGURE_LOCK = io.FIGURE_LOCK
#: The lock writers of the rows queue under, from their first read to their rename.
COMMIT_LOCK = io.COMMIT_LOCK
#: Attempts without the lock before a writer holds it throughout.
ATTEMPTS = 4


@dataclass
class Committed:
    """What :func:`commit` did: the rows now on the board, how many unlocked attempts it
    took, whether it fell back to holding the lock throughout, and whether it wrote."""

    results: pd.DataFrame
    attempts: int = 1
    locked_throughout: bool = False
    wrote: bool = False


def state(board_dir: str | Path) -> tuple:
    """The board's state as its writers leave it: the generation and ``(path, inode, size,
    mtime)`` of every file but the outputs (README, figures) and the dot files (locks, temp
    files). Equal states: no writer has been in between."""
    board_dir = Path(board_dir)
    files = []
    if board_dir.is_dir():
        for path in sorted(board_dir.rglob("*")):
            rel = path.relative_to(board_dir)
            if rel.parts[0] in (README, FIGURES) or any(p.startswith(".") for p in rel.parts):
                continue
            if path.is_file():
                st = path.stat()
                files.append((rel.as_posix(), st.st_ino, st.st_size, st.st_mtime_ns))
    return (io.generation(board_dir), tuple(files))


def commit(
    board_dir: str | Path,
    change: Callable[[pd.DataFrame], pd.DataFrame | None],
    figures: bool = True,
    attempts: int = ATTEMPTS,
    files: Callable[[], dict[str, str]] | None = None,
) -> Committed | None:
    """Apply ``change`` to the board's rows and write the result and the README, holding the
    lock only to check and write (module docstring). ``change(results)`` returns the new
    rows, ``results`` itself (nothing to write but the README) or None (nothing to do:
    :func:`commit` returns None). ``files()``: further files of the board to write in the
    same critical section (name -> text; only ``exploitability.csv`` so far, whose new table
    the README renders). Both may run more than once, on a fresher board each time."""
    board_dir = Path(board_dir)
    with io.lock(board_dir, name=COMMIT_LOCK):
        done, held = _commit_queued(board_dir, change, figures, attempts, files)
    if done is not None and figures:
        draw_current_figures(board_dir, done.results, held.generation_after)
    return done


def _commit_queued(board_dir: Path, change, figures: bool, attempts: int, files):
    """:func:`commit`'s attempts, its caller holding :data:`COMMIT_LOCK`: ``(Committed or
    None, the board lock it held last)``."""
    for attempt in range(1, attempts + 1):
        base = state(board_dir)
        prepared = _prepare(board_dir, change, figures, files)
        if prepared is None:
            return None, None
        new, staged = prepared
        held = io.lock(board_dir)
        try:
            with held:
                if held.generation_before == base[0] and state(board_dir)[1] == base[1]:
                    for tmp, path in staged:
                        os.replace(tmp, path)
                    return Committed(new, attempt, False, bool(staged)), held
        finally:
            for tmp, _ in staged:
                io.discard(tmp)  # not renamed: another writer got in between
    held = io.lock(board_dir)
    with held:
        prepared = _prepare(board_dir, change, figures, files)
        if prepared is None:
            return None, None
        new, staged = prepared
        for tmp, path in staged:
            os.replace(tmp, path)
        return Committed(new, attempts + 1, True, bool(staged)), held


def _prepare(board_dir: Path, change, figures: bool, files) -> tuple[pd.DataFrame, list] | None:
    """The new rows, and every file that differs from the board's written (and fsynced) to
    a temp file beside it: ``(rows, [(temp, target), ...])``, renamed under the lock."""
    results = read_results(board_dir)
    new = change(results)
    if new is None:
        return None
    texts = files() if files is not None else {}
    table = exploitability.from_text(texts[EXPLOITABILITY]) if EXPLOITABILITY in texts else None
    outputs = {name: text.encode() for name, text in texts.items()}
    if new is not results:
        outputs[RESULTS] = results_text(new).encode()
    outputs[README] = readme_text(board_dir, new, figures, exploitability_table=table).encode()
    staged = []
    for name, data in outputs.items():
        path = board_dir / name
        if not path.is_file() or path.read_bytes() != data:
            staged.append((io.prepare_write(path, data), path))
    return new, staged


def record_exploitability(
    board_dir: str | Path, row: dict, spec: str | None = None, figures: bool = True
) -> Path:
    """Add ``row`` to the exploitability track and regenerate the README, in one critical
    section (:func:`commit`): the best-response search ran without the lock, and the row is
    checked against what it was based on (:func:`gs_marl.board.exploitability.merged_text`:
    raises :class:`~gs_marl.board.exploitability.StaleSearch` where the submission changed)."""
    board_dir = Path(board_dir)
    commit(
        board_dir,
        lambda rows: rows,
        figures,
        files=lambda: {EXPLOITABILITY: merged_text(board_dir, row, spec)},
    )
    return board_dir / EXPLOITABILITY


def draw_current_figures(board_dir: str | Path, results: pd.DataFrame, generation: int) -> bool:
    """Draw the figures of ``results`` under :data:`FIGURE_LOCK` if the board is still at
    ``generation`` (the one its writer left); False where a later writer has committed."""
    with io.lock(board_dir, name=FIGURE_LOCK):
        if io.generation(board_dir) != generation:
            return False
        draw_figures(board_dir, results)
        return True


def update(
    board_dir: str | Path,
    new_rows: pd.DataFrame | Iterable[pd.DataFrame],
    figures: bool = True,
    replace: Iterable[str] = (),
) -> pd.DataFrame:
    """Merge rows into the board (every (submission, track) in ``new_rows`` replaces the
    board's rows of it), write atomically, regenerate the README: :func:`commit`.

    ``replace`` names entries whose every row (on every track) goes before the merge: a
    replacement. Raises ValueError, writing nothing, if the merge would leave an entry of
    ``new_rows`` with rows of two content hashes (a new policy under a taken name, not
    replacing it)."""
    if not isinstance(new_rows, pd.DataFrame):
        parts = [f for f in new_rows if f is not None and len(f)]
        if not parts:
            return read_results(board_dir)
        new_rows = pd.concat(parts, ignore_index=True)
    replace = tuple(replace)
    names = set(new_rows["submission"])

    def change(results: pd.DataFrame) -> pd.DataFrame:
        merged = merge(results, new_rows, replace)
        mixed = {n: h for n, h in mixed_entries(merged).items() if n in names}
        if mixed:
            name, hashes = next(iter(mixed.items()))
            raise ValueError(
                f"{name}: its rows would carry two content hashes ({', '.join(hashes)}); "
                "one entry is one policy: replace it whole (gs-marl submit --replace) or use another name"
            )
        return merged

    return commit(board_dir, change, figures).results


def withdraw(board_dir: str | Path, name: str, figures: bool = True) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Remove every row of entry ``name`` (:func:`commit`); ``(removed rows, rows left)``.
    Raises KeyError naming the entries on the board where ``name`` is not one of them."""
    removed: list[pd.DataFrame] = []
    names: list[str] = []

    def drop(results: pd.DataFrame) -> pd.DataFrame | None:
        mine = results["submission"] == name
        removed[:] = [results.loc[mine]]
        names[:] = sorted(results["submission"].unique())
        return results.loc[~mine].reset_index(drop=True) if mine.any() else None

    done = commit(board_dir, drop, figures)
    if done is None:
        raise KeyError(f"no entry named {name!r} on {board_dir} (entries: {', '.join(names) or 'none'})")
    return removed[0], done.results
