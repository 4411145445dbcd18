"""``gs-marl train NAME``: run the trainer of a baseline found by path.

A baseline is a submission directory ``baselines/NAME/`` (see docs/architecture.md); it can be
trained by this command if it holds a ``train.py`` with::

    def configure(parser: argparse.ArgumentParser) -> None: ...   # add its options
    def main(args: argparse.Namespace) -> int: ...                # train, write to args.out

The package never imports ``baselines`` as a package (an installed gs_marl has no such
folder): the file is located on disk and loaded with importlib, from ``--baselines-dir``,
else the environment variable ``GS_MARL_BASELINES``, else ``./baselines``.

Every trainer is expected to take the common options (:func:`add_common_arguments`) and to
leave in ``--out``: ``log.csv`` (one row per evaluation, written by :func:`save_log`), a
checkpoint, ``win_rate.png`` (:func:`plot_win_rates`, like the paper's Figure 1) and
``submission/``, a ready submission directory of the selected checkpoint
(:func:`write_trained_submission`) that ``gs-marl submit OUT/submission`` takes as it is.
"""

from __future__ import annotations

import argparse
import difflib
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from gs_marl.submissions.writing import write_submission

ENV_VAR = "GS_MARL_BASELINES"


def baselines_dir(explicit: str | os.PathLike | None = None) -> Path:
    """``explicit``, else ``$GS_MARL_BASELINES``, else ``./baselines`` (relative to the cwd)."""
    if explicit:
        return Path(explicit)
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR])
    return Path.cwd() / "baselines"


def load_trainer(name: str, directory: str | os.PathLike | None = None) -> ModuleType:
    """The module ``<baselines>/NAME/train.py``, loaded by path; FileNotFoundError if absent."""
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
    module_name = f"_gs_marl_trainer_{name}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    spec.loader.exec_module(module)
    for attr in ("configure", "main"):
        if not callable(getattr(module, attr, None)):
            raise FileNotFoundError(
                f"{path} has no {attr}() (a trainer needs configure(parser) and main(args))"
            )
    return module


# --------------------------------------------------------------------- shared by trainers
def add_common_arguments(parser: argparse.ArgumentParser, default_out: str = "runs/train") -> None:
    """The options every trainer takes."""
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--preset", default="reference", help="engagement preset (reference or paper)")
    parser.add_argument(
        "--out", default=default_out, help="output folder (log.csv, checkpoint, win_rate.png)"
    )
    parser.add_argument(
        "--budget-seconds", type=float, default=None, help="stop after this many wall-clock seconds"
    )
    parser.add_argument("--steps", type=int, default=None, help="stop after this many env transitions")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--name",
        default=None,
        help="board name of the submission written to OUT/submission (default: TRAINER-PRESET-seedN)",
    )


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
    """``--set FIELD=VALUE`` items as keyword overrides of the dataclass ``args_class``, each
    value parsed by its field's default (bool, int, float, str, or a comma-separated tuple)."""
    import dataclasses

    fields = {f.name: f for f in dataclasses.fields(args_class)}
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in fields:
            raise SystemExit(f"--set {item!r}: expected FIELD=VALUE with FIELD one of {sorted(fields)}")
        default = fields[key].default
        if isinstance(default, bool):
            if text.lower() not in ("1", "true", "yes", "0", "false", "no"):
                raise SystemExit(f"--set {item!r}: {key} is a bool, expected true or false, got {text!r}")
            value = text.lower() in ("1", "true", "yes")
        elif isinstance(default, tuple):
            value = tuple(int(v) for v in text.split(",") if v)
        elif isinstance(default, int):
            value = int(float(text))
        else:
            value = type(default)(text)
        out[key] = value
    return out


def common_overrides(args_class, ns: argparse.Namespace) -> dict:
    """The overrides every trainer takes from :func:`add_common_arguments` and ``--set``."""
    overrides = {"seed": ns.seed, "preset": ns.preset}
    if ns.steps is not None:
        overrides["total_steps"] = ns.steps
    if ns.budget_seconds is not None:
        overrides["budget_seconds"] = ns.budget_seconds
    overrides.update(parse_overrides(args_class, ns.set))
    return overrides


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
    ns: argparse.Namespace,
    *,
    trainer: str,
    baseline: str | os.PathLike,
    description: str,
    preset: str,
    variant: str | None = None,
    code: tuple[str, ...] = ("model.py",),
) -> Path:
    """``OUT/submission``: the run's ``best.pt`` with the baseline's ``policy.py`` and ``code``
    (the files of ``baseline``, its folder, that the policy imports), as a submission
    directory (:func:`gs_marl.submissions.writing.write_submission`, checked by loading and playing the
    canonical suite). Its name is ``--name``, else ``TRAINER-PRESET-seedN``."""

    baseline = Path(baseline)
    out = Path(ns.out)
    return write_submission(
        out / SUBMISSION_DIR,
        name=ns.name or f"{trainer}-{variant or preset}-seed{ns.seed}",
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
