"""Running one cell: train and/or play, and return the board's tidy rows plus the sweep's.

A cell's rows are :data:`gs_marl.scoring.evaluate.ROW_COLUMNS` (the board's columns, made by
the board's own functions, so a sweep row and a board row are the same kind of row) followed
by :data:`SWEEP_COLUMNS` (which cell, entry and seed) and :data:`TIMING_COLUMNS` (what the
cell cost; the only columns that differ between two runs of the same cell).

- ``train``: the baseline's trainer runs in this process with the entry's options and
  ``--seed SEED --out SWEEP/runs/CELL``; the submission directory it leaves (or, for a trainer
  that leaves none, one built from the baseline's ``submission.toml``, ``policy.py`` and
  listed files with the selected ``best.pt`` as its weights) is loaded and played here;
- ``submission``: scored through :func:`gs_marl.sandbox.run` (two contained children,
  every check of ``gs-marl submit``), or :func:`~gs_marl.sandbox.check_and_score` in
  this process for ``sandbox = false``; a verdict other than VALID fails the cell;
- ``factory``: ``FUNCTION(seed=SEED)`` builds the policy, played here.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import shutil
import time
import traceback
from pathlib import Path
from typing import Any

import pandas as pd

from gs_marl import sandbox
from gs_marl.policies.base import as_policy, check_side
from gs_marl.scoring import evaluate
from gs_marl.scoring.evaluate import ROW_COLUMNS
from gs_marl.submissions.loading import MANIFEST, hash_files, import_file, load_submission, split_spec
from gs_marl.sweep.grid import Cell, build_track, tomllib
from gs_marl.training import load_trainer, trainer_parser

SWEEP_COLUMNS = ("entry", "seed", "cell")
#: Seconds of wall clock and of CPU (this process and the children it waited for) the cell took.
TIMING_COLUMNS = ("cell_seconds", "cell_cpu_seconds")
COLUMNS = (*ROW_COLUMNS, *SWEEP_COLUMNS, *TIMING_COLUMNS)
RUNS = "runs"


class CellError(RuntimeError):
    """The cell ran but produced no rows (a verdict other than VALID, a trainer that failed)."""


def cpu_seconds() -> float:
    """CPU time of this process and of its waited-for children, user and system."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def execute(cell_data: dict[str, Any], sweep_dir: str, root: str = "") -> dict[str, Any]:
    """Run one cell (a worker's task; plain data in and out, so any backend can carry it).

    ``root`` is the directory relative paths of the grid are read from (the driver's working
    directory; a worker process of a pool or of Ray may start elsewhere). Returns ``{"cell", "status": "ok", "csv", "seconds", "cpu_seconds", "pid"}``, or
    ``status: "error"`` with the ``traceback``; never raises for the cell's own failure."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if root and os.path.isdir(root) and os.getcwd() != root:
        os.chdir(root)
    cell = Cell.from_dict(cell_data)
    wall, cpu = time.perf_counter(), cpu_seconds()
    base = {"cell": cell.id, "pid": os.getpid()}
    try:
        frame = cell_rows(cell, Path(sweep_dir))
    except (Exception, SystemExit):  # SystemExit: a trainer's argparse or its own checks
        return {
            **base,
            "status": "error",
            "traceback": traceback.format_exc(),
            "seconds": time.perf_counter() - wall,
        }
    seconds, cpu_used = time.perf_counter() - wall, cpu_seconds() - cpu
    frame = frame.assign(
        entry=cell.entry.name, seed=cell.seed, cell=cell.id, cell_seconds=seconds, cell_cpu_seconds=cpu_used
    )
    buf = io.StringIO()
    frame.loc[:, list(COLUMNS)].to_csv(buf, index=False, lineterminator="\n")
    return {**base, "status": "ok", "csv": buf.getvalue(), "seconds": seconds, "cpu_seconds": cpu_used}


def cell_rows(cell: Cell, sweep_dir: Path) -> pd.DataFrame:
    """The board rows of one cell (:data:`~gs_marl.scoring.evaluate.ROW_COLUMNS`)."""
    track = build_track(cell.track, cell.seed, cell.variant)
    kind = cell.entry.kind
    if kind == "train":
        directory = train(cell, sweep_dir)
        # the spec relative to the sweep directory: the same rows wherever the sweep lives
        return play_directory(directory, track, directory.relative_to(sweep_dir).as_posix())
    if kind == "factory":
        return play_factory(cell, track)
    if kind == "submission":
        return score_submission(cell, track, sweep_dir)
    raise CellError(f"unknown entry kind {kind!r}")


# --------------------------------------------------------------------------- train
#: Keys of a torch checkpoint that hold wall-clock figures (the evaluation row's seconds):
#: dropped from the weights a sweep plays, so that one training gives one content hash.
WALL_CLOCK_KEYS = frozenset({"seconds", "cpu_seconds", "warm_up_seconds"})


def train(cell: Cell, sweep_dir: Path) -> Path:
    """The submission directory of the cell's training run, ``SWEEP/runs/TRAIN_ID``: made
    by the first cell of its entry and seed that gets there (under a file lock; the others
    of that seed wait for it, then reuse it)."""
    from filelock import FileLock

    runs = sweep_dir / RUNS
    runs.mkdir(parents=True, exist_ok=True)
    final = runs / cell.train_id
    with FileLock(str(runs / f".{cell.train_id}.lock")):
        if not (final / "submission").is_dir():
            scratch = runs / f".{cell.train_id}.partial"
            if scratch.exists():  # an attempt that died half-way
                shutil.rmtree(scratch)
            run_trainer(cell, scratch)
            if final.exists():
                shutil.rmtree(final)
            os.replace(scratch, final)
    return final / "submission"


def run_trainer(cell: Cell, out: Path) -> None:
    """The entry's trainer with its options and ``--seed --out``, then ``out/submission``."""
    entry = cell.entry
    trainer = load_trainer(entry.target, entry.baselines_dir or None)
    parser = trainer_parser(entry.target, trainer)  # the trainer protocol is argparse-shaped
    out.mkdir(parents=True)
    # every trainer takes gs_marl.cli.train.add_common_arguments' options
    ns = parser.parse_args([*entry.args, "--seed", str(cell.seed), "--out", str(out), "--no-progress"])
    log = io.StringIO()
    with contextlib.redirect_stdout(log):
        code = int(trainer.main(ns) or 0)
    (out / "train.log").write_text(log.getvalue())
    if code:
        raise CellError(f"the trainer of {entry.target} exited with {code}:\n{log.getvalue()[-2000:]}")
    made = trained_submission(out, Path(trainer.__file__).resolve().parent)
    if made != out / "submission":
        shutil.copytree(made, out / "submission")
    for weights in (out / "submission").glob("*.pt"):
        drop_wall_clock(weights)


def trained_submission(out: Path, baseline: Path) -> Path:
    """The submission directory a training run left in ``out`` (``out`` itself or one folder
    in it holding a ``submission.toml``), else one built in ``out/submission`` from the
    baseline's manifest and listed files, with ``out/best.pt`` as the weights file."""

    for candidate in (out, *sorted(p for p in out.iterdir() if p.is_dir())):
        if (candidate / MANIFEST).is_file():
            return candidate

    manifest = tomllib.loads((baseline / MANIFEST).read_text())
    files = manifest.get("files")
    weights = [f for f in files or () if f.startswith("weights")]
    if not files or len(weights) != 1 or not (out / "best.pt").is_file():
        raise CellError(
            f"{out}: the trainer left no submission directory, and {baseline / MANIFEST} lists no "
            "single weights file to replace with best.pt"
        )
    target = out / "submission"
    target.mkdir()
    shutil.copy2(baseline / MANIFEST, target / MANIFEST)
    for name in files:
        source = out / "best.pt" if name in weights else baseline / name
        shutil.copy2(source, target / name)
    return target


def drop_wall_clock(path: Path) -> None:
    """Rewrite a torch checkpoint without its :data:`WALL_CLOCK_KEYS` (at any depth), if it
    has any; the network's parameters and the run's arguments are kept as they are."""
    import torch

    checkpoint = torch.load(path, map_location="cpu", weights_only=True)

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
        return value

    if _has_wall_clock(checkpoint):
        torch.save(strip(checkpoint), path)


def _has_wall_clock(value) -> bool:
    if isinstance(value, dict):
        return any(k in WALL_CLOCK_KEYS or _has_wall_clock(v) for k, v in value.items())
    return False


def play_directory(directory: Path, track, spec: str) -> pd.DataFrame:

    sub = load_submission(directory)
    meta = {**sub.metadata(), "spec": spec}
    suite, rollout = evaluate.play_track(sub.policy, track)
    return evaluate.rows(suite, rollout, track, meta)


# --------------------------------------------------------------------------- factory
def play_factory(cell: Cell, track) -> pd.DataFrame:
    import importlib

    head, attr = split_spec(cell.entry.target)
    if not attr:
        raise CellError(f"factory {cell.entry.target!r}: expected FILE.py:FUNCTION or module:function")
    if head.endswith(".py"):
        module = import_file(head)
        content_hash = hash_files([Path(head)])
    else:
        module = importlib.import_module(head)
        content_hash = hash_files([Path(module.__file__)]) if getattr(module, "__file__", None) else ""
    policy = as_policy(getattr(module, attr)(seed=cell.seed))
    side = check_side(getattr(policy, "side", "blue"))
    meta = {
        "name": cell.entry.name,
        "spec": cell.entry.target,
        "side": side,
        "content_hash": content_hash,
        "link": "",
    }
    suite, rollout = evaluate.play_track(policy, track)
    return evaluate.rows(suite, rollout, track, meta)


# --------------------------------------------------------------------------- submission
def score_submission(cell: Cell, track, sweep_dir: Path) -> pd.DataFrame:

    spec = cell.entry.target
    if cell.entry.sandbox:
        result = sandbox.run(spec, [track], sandbox.Limits(), want_rows=True)
    else:
        result = sandbox.check_and_score(spec, [track], sandbox.Limits(), want_rows=True)
    if not result.verdict.ok or result.rows is None:
        raise CellError(f"{spec} on {track.name}: {result.verdict}")
    # stamped as gs-marl submit stamps the board's rows
    return result.rows.assign(protection=result.verdict.protection)
