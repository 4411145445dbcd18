"""Write a ready submission directory: what a trainer leaves so that ``gs-marl submit DIR`` takes it.

A submission directory (docs/leaderboard.md) is a ``submission.toml`` manifest, the policy's
code and its weights::

    DIR/
      submission.toml   name, side, entry point, preset / variant, and the files it covers
      policy.py         make_policy() -> an object with act(obs[N, 3]) -> actions[N]
      model.py ...      other code policy.py imports (copied by file name)
      weights.pt        the trained parameters (any suffix: weights.zip for an SB3 model)

:func:`write_submission` copies the pieces in, writes the manifest with a ``files`` list (so
the board's content hash covers exactly those files) and, by default, loads the result the way
the board does and plays the canonical suite with it, so that a directory it returns loads.
Every trainer of this repository (``gs-marl train dqn|ppo|dqn_family``, the SB3 examples) calls
it; it needs no torch itself.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

from gs_marl import rollout, suites
from gs_marl.policies.base import check_side
from gs_marl.policies.scripted import GreedyShooter
from gs_marl.submissions.loading import MANIFEST, SubmissionError, load_submission, valid_name
from gs_marl.variants import get_variant

#: The file name the policy's code is written under; the default entry point names it.
POLICY_FILE = "policy.py"
DEFAULT_ENTRY_POINT = f"{POLICY_FILE}:make_policy"
#: The stem of the weights file; its suffix is the source's (weights.pt, weights.zip, ...).
WEIGHTS_STEM = "weights"


def write_submission(
    directory: str | Path,
    *,
    name: str,
    policy_file: str | Path | None = None,
    policy_source: str | None = None,
    side: str = "blue",
    weights: str | Path | None = None,
    files: Iterable[str | Path] = (),
    entry_point: str = DEFAULT_ENTRY_POINT,
    description: str = "",
    authors: Iterable[str] = ("gs-marl user",),
    preset: str = "reference",
    variant: str | None = None,
    link: str = "",
    overwrite: bool = False,
    check: bool = True,
) -> Path:
    """Write the submission directory ``directory`` and return its path.

    The policy's code is ``policy_file`` (copied as ``policy.py``) or ``policy_source`` (its
    text), exactly one of the two. ``weights``, if given, is copied as ``weights`` plus its
    own suffix; ``files`` are other files the policy needs (``model.py``), copied under their
    own names. ``preset`` or ``variant`` (a registered variant's name or id) says which rules
    it was trained for. An existing submission in ``directory`` is replaced only with
    ``overwrite=True`` (a FileExistsError otherwise). With ``check`` (the default) the
    directory is then loaded as the board loads it and plays the canonical suite under its
    rules (the other side the greedy shooter); a failure raises
    :class:`~gs_marl.submissions.loading.SubmissionError`. The submission is written into a
    temporary folder beside ``directory`` and renamed into place only once it loads and plays
    (an overwritten submission is replaced as a whole), so ``directory`` never holds a
    half-written one; a ``directory`` holding files but no manifest is refused.
    """
    if (policy_file is None) == (policy_source is None):
        raise ValueError("give exactly one of policy_file (a path) and policy_source (its text)")
    name = valid_name(name)
    check_side(side)
    authors = [authors] if isinstance(authors, str) else list(authors)
    directory = Path(directory)
    if (directory / MANIFEST).exists() and not overwrite:
        raise FileExistsError(f"{directory} already holds a submission (pass overwrite=True to replace it)")
    if directory.is_dir() and any(directory.iterdir()) and not (directory / MANIFEST).exists():
        raise FileExistsError(
            f"{directory} holds files but no {MANIFEST}: give a new or empty folder for the submission"
        )
    copies: dict[str, Path] = {}
    for extra in files:
        copies[Path(extra).name] = Path(extra)
    if weights is not None:
        copies[WEIGHTS_STEM + Path(weights).suffix] = Path(weights)
    if POLICY_FILE in copies or MANIFEST in copies:
        raise ValueError(f"files and weights must not be named {POLICY_FILE} or {MANIFEST}")
    for source in copies.values():
        if not source.is_file():
            raise FileNotFoundError(f"{source}: no such file to put in the submission")
    if policy_file is not None:
        policy_source = Path(policy_file).read_text()

    manifest = {
        "name": name,
        "authors": authors,
        "side": side,
        "entry_point": entry_point,
        "description": description,
        "preset": preset,
    }
    if variant:
        manifest["variant"] = variant
    if link:
        manifest["link"] = link
    manifest["files"] = [POLICY_FILE, *copies]

    # Written into a folder beside the target and moved into place once it loads and plays:
    # a failure (or an interruption) leaves no half-written submission behind.
    directory.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".writing", dir=directory.parent))
    try:
        (staging / POLICY_FILE).write_text(policy_source)
        for target, source in copies.items():
            shutil.copyfile(source, staging / target)
        (staging / MANIFEST).write_text(to_toml(manifest))
        if check:
            try:
                check_submission(staging)
            except SubmissionError as exc:
                raise SubmissionError(
                    str(exc).replace(str(staging), str(directory)) + f" (nothing was written to {directory})"
                ) from exc
        _move_into_place(staging, directory)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return directory


def _move_into_place(staging: Path, directory: Path) -> None:
    """``staging`` renamed to ``directory``; an existing ``directory`` (an empty folder, or a
    submission being overwritten) is moved aside first and removed after."""
    if not directory.exists():
        os.replace(staging, directory)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".old", dir=directory.parent))
    os.replace(directory, old / directory.name)
    try:
        os.replace(staging, directory)
    except OSError:
        os.replace(old / directory.name, directory)  # put the old one back
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


def to_toml(table: Mapping[str, str | list[str]]) -> str:
    """A flat TOML table of strings and lists of strings. JSON's string escapes (``\\"``,
    ``\\\\``, ``\\n``, ``\\uXXXX``) are TOML's basic-string escapes too."""
    lines = []
    for key, value in table.items():
        if isinstance(value, str):
            text = json.dumps(value)
        else:
            text = "[" + ", ".join(json.dumps(item) for item in value) + "]"
        lines.append(f"{key} = {text}")
    return "\n".join(lines) + "\n"


def check_submission(directory: str | Path):
    """Load the submission in ``directory`` as the board does and play the canonical suite
    with it under its manifest's rules (80 fair starts where a canonical start can fire under
    them); return the :class:`~gs_marl.rollout.Rollout`, or raise
    :class:`~gs_marl.submissions.loading.SubmissionError` saying what failed."""

    submission = load_submission(directory)
    config = get_variant(submission.variant).config()
    try:
        suite = suites.validate(suites.canonical(), config)
    except ValueError:
        suite = suites.fair(80, seed=0, config=config)
    try:
        if submission.side == "blue":
            return rollout.play(suite, submission.policy, config)
        return rollout.play(suite, GreedyShooter("blue", config=config), config, red=submission.policy)
    except Exception as exc:
        raise SubmissionError(
            f"{directory}: the policy loads but fails on the canonical suite: {type(exc).__name__}: {exc}"
        ) from exc
