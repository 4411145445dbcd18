"""Short critical sections: the board's writers prepare their change without the lock and hold
it only to check and write.

:func:`commit` is the one writer of ``results.csv`` and ``README.md``. Without the lock it
notes the board's state (:func:`state`: the lock's generation and the size, inode and
modification time of every input file), reads the rows, applies the change, renders the CSV
and the README and writes each to a temp file beside it (fsynced); then it takes the lock
and, if the state is still the one it read, renames the temp files into place and releases:
the lock is held for the check and two renames. If another writer got in between, the work is redone from the new state (up to
``attempts`` times; then once more with the lock held throughout, so a writer under
contention still finishes). The figures are drawn afterwards under a lock of their own
(:data:`FIGURE_LOCK`), and only while the board is still in the state this writer committed
(a later writer draws its own): the board's lock is free meanwhile.

:func:`update` (merge new rows) and :func:`withdraw` (drop an entry) are the two changes the
commands make; ``gs-marl board`` commits an unchanged frame (the README alone).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from gs_marl import io
from gs_marl.board.readme import draw_figures, readme_text
from gs_marl.board.store import FIGURES, README, RESULTS, merge, read_results, results_text
from gs_marl.board.verify import mixed_entries

#: The lock the figures are drawn under (not the board's: submits and evaluates never wait on it).
FIGURE_LOCK = io.FIGURE_LOCK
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
) -> Committed | None:
    """Apply ``change`` to the board's rows and write the result and the README, holding the
    lock only to check and write (module docstring). ``change(results)`` returns the new
    rows, ``results`` itself (nothing to write but the README) or None (nothing to do:
    :func:`commit` returns None). It may run more than once, on fresher rows each time."""
    board_dir = Path(board_dir)
    for attempt in range(1, attempts + 1):
        base = state(board_dir)
        results = read_results(board_dir)
        new = change(results)
        if new is None:
            return None
        results_bytes = None if new is results else results_text(new).encode()
        staged = _stage(board_dir, results_bytes, readme_text(board_dir, new, figures))
        held = io.lock(board_dir)
        try:
            with held:
                if held.generation_before == base[0] and state(board_dir)[1] == base[1]:
                    for tmp, path in staged:
                        os.replace(tmp, path)
                    done = Committed(new, attempt, False, bool(staged))
                    break
        finally:
            for tmp, _ in staged:
                io.discard(tmp)  # not renamed: another writer got in between
    else:
        held = io.lock(board_dir)
        with held:
            results = read_results(board_dir)
            new = change(results)
            if new is None:
                return None
            results_bytes = None if new is results else results_text(new).encode()
            staged = _stage(board_dir, results_bytes, readme_text(board_dir, new, figures))
            for tmp, path in staged:
                os.replace(tmp, path)
            done = Committed(new, attempts + 1, True, bool(staged))
    if figures:
        draw_current_figures(board_dir, new, held.generation_after)
    return done


def _stage(board_dir: Path, results_bytes: bytes | None, readme: str) -> list[tuple[Path, Path]]:
    """The files that differ from the board's, written (and fsynced) to temp files beside
    them: ``(temp, target)`` pairs, renamed under the lock."""
    staged = []
    path = board_dir / RESULTS
    if results_bytes is not None and (not path.is_file() or path.read_bytes() != results_bytes):
        staged.append((io.prepare_write(path, results_bytes), path))
    readme_path = board_dir / README
    if not readme_path.is_file() or readme_path.read_text() != readme:
        staged.append((io.prepare_write(readme_path, readme), readme_path))
    return staged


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
