"""``gs-marl train NAME``: run the trainer of a baseline found by path.

A baseline is a submission directory ``baselines/NAME/`` (see docs/architecture.md); it can be
trained by this command if it holds a ``train.py`` with::

    def configure(parser: argparse.ArgumentParser) -> None: ...   # add its options
    def main(args: argparse.Namespace) -> int: ...                # train, write to args.out

The package never imports ``baselines`` as a package (an installed gs_marl has no such
folder): the file is located on disk and loaded with importlib (:func:`load_trainer`), from
``--baselines-dir``, else the environment variable ``GS_MARL_BASELINES``, else
``./baselines``. A trainer loads the files it shares with other trainers (``dqn.py``, ...) the
same way, by path, with :func:`load_module`: no trainer edits ``sys.path``.

The command line of a trainer is its own (it is outside the package) and ``gs_marl.cli.train``'s:
:func:`gs_marl.cli.train.add_common_arguments` adds the options every trainer takes and
:func:`gs_marl.cli.train.common_options` reads them back as a :class:`CommonOptions`, which
is what this module's functions take (never an argparse namespace). Every trainer is expected
to leave in ``--out``: ``log.csv`` (one row per evaluation, written by :func:`save_log`), a
checkpoint, ``win_rate.png`` (:func:`plot_win_rates`, like the paper's Figure 1) and
``submission/``, a ready submission directory of the selected checkpoint
(:func:`write_trained_submission`) that ``gs-marl submit OUT/submission`` takes as it is.
"""

from __future__ import annotations

import argparse
import copy
import difflib
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from gs_marl.config import parse_assignments
from gs_marl.submissions.loading import import_file
from gs_marl.submissions.writing import write_submission

ENV_VAR = "GS_MARL_BASELINES"


def baselines_dir(explicit: str | os.PathLike | None = None) -> Path:
    """``explicit``, else ``$GS_MARL_BASELINES``, else ``./baselines`` (relative to the cwd)."""
    if explicit:
        return Path(explicit)
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR])
    return Path.cwd() / "baselines"


def load_module(path: str | os.PathLike) -> ModuleType:
    """The Python file ``path``, imported by path once per process: how a trainer is loaded
    (:func:`load_trainer`) and how a trainer loads the training code it shares, e.g.
    ``dqn = training.load_module(Path(__file__).resolve().parent / "dqn.py")`` or, from
    ``baselines/selfplay``, ``.../"dqn"/"dqn.py"``.

    The module is registered in ``sys.modules`` under a name of its own,
    ``_gs_marl_trainer_FOLDER_STEM_DIGEST`` (the digest of its resolved path), so that every
    trainer loading one file gets the one module (its dataclasses are one class), two files
    of one name in two folders never collide, and nothing is added to ``sys.path``. A
    submission's own files (``model.py``) are loaded as its ``policy.py`` loads them, with
    :func:`gs_marl.submissions.loading.import_file`.
    """
    path = Path(path).resolve()
    return import_file(path, prefix=f"_gs_marl_trainer_{path.parent.name}_", importable_directory=False)


class Selection:
    """The evaluation a trainer keeps: the first with the best validation key so far (a tie
    keeps the earlier one), with a copy of its network, saved by ``save(network, row)`` when
    given (the trainer's checkpoint)."""

    def __init__(self, network: Any, save: Callable[[Any, dict], None] | None = None) -> None:
        self.row: dict | None = None
        self.key: Any = None
        self.network = copy.deepcopy(network)
        self._save = save

    def consider(self, row: dict, key: Any, network: Any) -> None:
        """Mark ``row["selected"]``; keep ``row`` and a copy of ``network`` if ``key`` is better."""
        row["selected"] = self.row is None or key > self.key
        if row["selected"]:
            self.row, self.key, self.network = dict(row), key, copy.deepcopy(network)
            if self._save is not None:
                self._save(self.network, row)

    @property
    def best(self) -> dict:
        """The kept row ({} before any evaluation)."""
        return dict(self.row or {})


def load_trainer(name: str, directory: str | os.PathLike | None = None) -> ModuleType:
    """The module ``<baselines>/NAME/train.py``, loaded by path (:func:`load_module`);
    FileNotFoundError if absent or without ``configure`` and ``main``."""
    root = baselines_dir(directory)
    path = root / name / "train.py"
    if not path.is_file():
        found = sorted(p.parent.name for p in root.glob("*/train.py")) if root.is_dir() else []
        near = difflib.get_close_matches(name, found, n=1, cutoff=0.6)
        hint = (
            (f"did you mean {near[0]}? " if near else "") + f"trainers there: {', '.join(found)}"
            if found
            else ("no trainer there" if root.is_dir() else "that folder does not exist")
        )
        raise FileNotFoundError(
            f"no trainer {name!r}: {path} not found ({hint}); give --baselines-dir or set "
            f"{ENV_VAR}, or run from the repository root"
        )
    module = load_module(path)
    for attr in ("configure", "main"):
        if not callable(getattr(module, attr, None)):
            raise FileNotFoundError(
                f"{path} has no {attr}() (a trainer needs configure(parser) and main(args))"
            )
    return module


def trainer_parser(name: str, trainer: ModuleType) -> argparse.ArgumentParser:
    """The parser of a trainer's options, ``prog`` ``gs-marl train NAME``, made by its
    ``configure(parser)``.

    The one place below :mod:`gs_marl.cli` that builds an ArgumentParser, and why: the trainer
    protocol is argparse-shaped (``configure(parser)``, ``main(args)``), so a tool that runs a
    trainer without the command line (a sweep's ``train`` cell, :mod:`gs_marl.sweep.cells`)
    must parse the trainer's options too, and it cannot import the command line above it.
    ``gs-marl train`` adds its checks of the numbers to this parser
    (:func:`gs_marl.cli.train.trainer_parser`).
    """
    doc = (trainer.__doc__ or "").strip()
    parser = argparse.ArgumentParser(
        prog=f"gs-marl train {name}", description=doc.splitlines()[0] if doc else None
    )
    trainer.configure(parser)
    return parser


# --------------------------------------------------------------------- shared by trainers
@dataclass(frozen=True)
class CommonOptions:
    """The options every trainer takes (:func:`gs_marl.cli.train.add_common_arguments` puts
    them on the command line, :func:`gs_marl.cli.train.common_options` reads them back), and
    the trainer's ``--set FIELD=VALUE`` items."""

    seed: int = 0
    preset: str = "reference"
    out: str = "runs/train"
    budget_seconds: float | None = None
    steps: int | None = None
    no_progress: bool = False
    name: str | None = None
    sets: tuple[str, ...] = ()

    def overrides(self, args_class) -> dict:
        """Keyword overrides of the trainer's settings, the dataclass ``args_class``: the seed,
        the preset, ``steps`` as ``total_steps`` and ``budget_seconds`` where given, then the
        ``--set`` items (:func:`gs_marl.config.parse_assignments` with the dataclass's
        fields); a ValueError names a bad item."""
        overrides = {"seed": self.seed, "preset": self.preset}
        if self.steps is not None:
            overrides["total_steps"] = self.steps
        if self.budget_seconds is not None:
            overrides["budget_seconds"] = self.budget_seconds
        overrides.update(parse_assignments(self.sets, args_class))
        return overrides


def progress_bar(total: int, disable: bool = False, desc: str = "train"):
    """A tqdm bar counting env transitions."""
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        disable=disable,
        desc=desc,
        unit="step",
        unit_scale=True,
        dynamic_ncols=True,
        mininterval=0.5,
    )


def parse_overrides(args_class, items) -> dict:
    """Deprecated, until the next release: ``gs_marl.config.parse_assignments(items,
    args_class)``, the one ``--set`` grammar, with its ValueError raised as SystemExit."""
    warnings.warn(
        "gs_marl.training.parse_overrides is gs_marl.config.parse_assignments(items, args_class)",
        DeprecationWarning,
        stacklevel=2,
    )
    try:
        return parse_assignments(items, args_class)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None


def progress_callback(bar):
    """A trainer's ``on_progress(steps, row)``: advance ``bar`` to ``steps`` and, when an
    evaluation ``row`` comes, show its canonical and validation figures."""
    last = [0]

    def on_progress(steps, row):
        bar.update(steps - last[0])
        last[0] = steps
        if row is not None:
            bar.set_postfix(
                test=f"{row['test_wins']}/80",
                steps_to_win=f"{row['test_mean_steps']:.2f}",
                val=f"{row['val_win_rate']:.3f}",
                refresh=False,
            )

    return on_progress


def print_selection(best: dict, out: Path) -> None:
    """The closing lines of a training run: the validation-selected checkpoint and the files."""
    print(
        f"selected on validation: step {best.get('steps')} "
        f"(validation {best.get('val_win_rate', float('nan')):.3f}); canonical "
        f"{best.get('test_wins')}/80, mean steps to win {best.get('test_mean_steps', float('nan')):.2f}"
    )
    print(f"wrote {out / 'log.csv'}, {out / 'best.pt'}, {out / 'final.pt'}, {out / 'win_rate.png'}")
    if (out / SUBMISSION_DIR).is_dir():
        print(f"submission: {out / SUBMISSION_DIR} (score it: gs-marl submit {out / SUBMISSION_DIR})")


#: The folder of ``--out`` that holds the run's ready submission directory.
SUBMISSION_DIR = "submission"


def write_trained_submission(
    options: CommonOptions,
    *,
    trainer: str,
    baseline: str | os.PathLike,
    description: str,
    preset: str,
    variant: str | None = None,
    code: tuple[str | os.PathLike, ...] = ("model.py",),
) -> Path:
    """``OUT/submission``: the run's ``best.pt`` with the baseline's ``policy.py`` and ``code``
    (the files that the policy imports: a name is a file of ``baseline``, its folder; a path
    is that file, e.g. the one source of a network a baseline ships a copy of), as a
    submission directory (:func:`gs_marl.submissions.writing.write_submission`, checked by
    loading and playing the canonical suite), in ``options.out``. Its name is
    ``options.name`` (``--name``), else ``TRAINER-PRESET-seedN``."""

    baseline = Path(baseline)
    out = Path(options.out)
    return write_submission(
        out / SUBMISSION_DIR,
        name=options.name or f"{trainer}-{variant or preset}-seed{options.seed}",
        policy_file=baseline / "policy.py",
        files=[baseline / f for f in code],
        weights=out / "best.pt",
        description=description,
        authors=["gs-marl user"],
        preset=preset,
        variant=variant,
        overwrite=True,
    )


def save_log(rows, path: str | os.PathLike):
    """Write evaluation rows (dicts) to CSV with pandas; return the DataFrame."""
    import pandas as pd

    frame = pd.DataFrame(list(rows))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(path, index=False)
    return frame


def plot_win_rates(frame, path: str | os.PathLike, title: str = "") -> Path:
    """Training and test win rate against env steps (the paper's Figure 1), as a PNG.

    Reads the columns ``steps``, ``train_win_rate`` and ``test_win_rate`` (and, if present,
    ``val_win_rate`` and ``test_mean_steps``, drawn on a second axis).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(frame["steps"], frame["train_win_rate"], label="training win rate (recent episodes)")
    if "val_win_rate" in frame:
        ax.plot(frame["steps"], frame["val_win_rate"], label="validation win rate", alpha=0.7)
    ax.plot(frame["steps"], frame["test_win_rate"], label="test win rate (canonical 80)", lw=2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("win rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if "test_mean_steps" in frame:
        ax2 = ax.twinx()
        ax2.plot(
            frame["steps"], frame["test_mean_steps"], color="grey", ls=":", label="test mean steps to win"
        )
        ax2.set_ylabel("mean steps to win (test)")
        lines = ax.get_lines() + ax2.get_lines()
    else:
        lines = ax.get_lines()
    ax.legend(lines, [line.get_label() for line in lines], loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
