"""Options shared by the scoring commands: the board, the sandbox's limits, the configuration
(``--variant``, ``--preset``, ``--set``), and the progress bar of a contained score."""

from __future__ import annotations

import argparse
import difflib
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gs_marl import sandbox

DEFAULT_BOARD = "leaderboard"


def default_board(start: str | Path | None = None) -> Path:
    """The board a command uses without ``--board``, found the way git finds a repository:
    the first directory at or above ``start`` (default: the current directory) that holds
    ``leaderboard/results.csv`` beside a ``pyproject.toml`` naming the project gs-marl (a
    clone or a fork); else the ``leaderboard/`` of the checkout gs_marl runs from (an
    editable install); else ``./leaderboard``."""
    from gs_marl.submissions.loading import repository_of

    here = Path.cwd() if start is None else Path(start)
    for candidate in (here.resolve(), *here.resolve().parents):
        if (candidate / DEFAULT_BOARD / "results.csv").is_file() and _names_gs_marl(candidate):
            return candidate / DEFAULT_BOARD
    root = repository_of(Path(__file__).resolve().parents[1])
    if root is not None and (root / DEFAULT_BOARD).is_dir():
        return root / DEFAULT_BOARD
    return Path(DEFAULT_BOARD)


def _names_gs_marl(directory: Path) -> bool:
    """Whether ``directory/pyproject.toml`` is gs-marl's (its ``[project] name``)."""
    import tomllib

    try:
        project = tomllib.loads((directory / "pyproject.toml").read_text()).get("project", {})
    except (OSError, tomllib.TOMLDecodeError):
        return False
    return str(project.get("name", "")).replace("_", "-").lower() == "gs-marl"


def add_board(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--board",
        "--board-dir",
        dest="board_dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="board directory (default: the leaderboard/ of the gs-marl clone holding the "
        "current directory, else of the checkout gs_marl runs from)",
    )


def board_dir_of(args) -> Path:
    return Path(args.board_dir) if args.board_dir is not None else default_board()


# --------------------------------------------------------------------------- checked at parse time
# argparse calls a ``type=`` function on the option's text; an ArgumentTypeError it raises
# becomes "gs-marl CMD: error: argument --OPTION: MESSAGE" and exit status 2, so every check
# below names the option (argparse adds it) and the value (the message quotes it).
def number(kind: type = float, low: float | None = None, strict: bool = False, high: float | None = None):
    """A ``type=`` for a number of ``kind`` (int or float, finite) at least ``low`` (above it
    with ``strict``) and at most ``high``."""
    noun = "an integer" if kind is int else "a number"
    bound = []
    if low is not None:
        bound.append(f"{'>' if strict else '>='} {low:g}")
    if high is not None:
        bound.append(f"<= {high:g}")
    wanted = noun + (" " + " and ".join(bound) if bound else "")

    def parse(text: str):
        try:
            value = kind(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
        too_low = low is not None and (value <= low if strict else value < low)
        if too_low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
        return value

    parse.__name__ = wanted.replace(" ", "_")
    return parse


#: the checked numbers every command uses: counts, sizes, seeds and durations
COUNT = number(int, 1)  # how many of something: at least one
SEED = number(int, 0)  # a random seed (numpy takes non-negative ones)
NON_NEGATIVE_INT = number(int, 0)
POSITIVE_FLOAT = number(float, 0, strict=True)  # seconds, MiB, a standard deviation
NON_NEGATIVE_FLOAT = number(float, 0)  # 0 means "none" (a budget of 0: no budget)


def close_matches(word: str, names) -> str:
    """``" (did you mean X?)"`` for the nearest of ``names``, or ""."""
    found = difflib.get_close_matches(str(word), [str(n) for n in names], n=2, cutoff=0.6)
    return f" (did you mean {' or '.join(found)}?)" if found else ""


def one_of(names, what: str):
    """A ``type=`` taking one of ``names`` (a callable giving them, so that they load when the
    option is met), naming the nearest when the text is none of them."""

    def parse(text: str) -> str:
        known = list(names() if callable(names) else names)
        if text in known:
            return text
        raise argparse.ArgumentTypeError(
            f"unknown {what} {text!r}{close_matches(text, known)}; {what}s: {', '.join(known)}"
        )

    parse.__name__ = what
    return parse


def variant_name(text: str) -> str:
    """A ``type=`` for ``--variant``: a registered variant's id or name."""
    from gs_marl.variants import get_variant

    try:
        get_variant(text)
    except ValueError as exc:  # its message lists the variants and the nearest name
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def assignment(text: str) -> str:
    """A ``type=`` for ``--set FIELD=VALUE``: FIELD a field of the configuration."""
    import dataclasses

    from gs_marl.config import EngagementConfig, parse_assignments

    try:
        (field,) = parse_assignments([text])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    fields = [f.name for f in dataclasses.fields(EngagementConfig) if f.name != "name"]
    if field not in fields:
        raise argparse.ArgumentTypeError(
            f"unknown configuration field {field!r} in {text!r}{close_matches(field, fields)}; "
            f"fields: {', '.join(fields)}"
        )
    return text


def preset_text(text: str) -> str:
    """A ``type=`` for ``--preset NAME[:FIELD=VALUE,...]``: NAME a preset, each FIELD a field."""
    from gs_marl.config import PRESETS, split_preset

    try:
        name, overrides = split_preset(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    one_of(PRESETS, "preset")(name)
    for field, _ in overrides.items():
        assignment(f"{field}=0")
    return text


def case_list(text: str) -> list[int]:
    """A ``type=`` for ``--cases``: canonical case numbers and ranges (1-80, 1,5,41-45)."""
    from gs_marl.suites import parse_cases

    try:
        return parse_cases(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--cases: ")) from None


def case_list_or_all(text: str) -> list[int] | str:
    """:func:`case_list`, or ``all``."""
    return text if text == "all" else case_list(text)


def existing_spec(text: str) -> str:
    """A ``type=`` for a submission SPEC: a path that exists, or package.module[:attr]."""
    from gs_marl.submissions.loading import spec_problem

    problem = spec_problem(text)
    if problem.startswith("no such"):
        raise argparse.ArgumentTypeError(f"{text!r} does not exist ({problem})")
    return text


def existing_file(text: str) -> str:
    """A ``type=`` for a file that must exist (a suite, a grid, a record)."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(
            f"{text!r} does not exist" if not path.exists() else f"{text!r} is not a file"
        )
    return text


def existing_dir(text: str) -> str:
    """A ``type=`` for a directory that must exist."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"{text!r} does not exist" if not path.exists() else f"{text!r} is not a directory"
        )
    return text


def retype(parser: argparse.ArgumentParser, types: dict) -> None:
    """Give the options ``types`` names (``"--iterations": COUNT``) those ``type=`` checks:
    for options a parser gets from elsewhere (a trainer's ``configure``), which do not import this module."""
    actions = {s: a for a in parser._actions for s in a.option_strings}
    for option, kind in types.items():
        actions[option].type = kind


# --------------------------------------------------------------------------- shared options
def add_limits(p: argparse.ArgumentParser) -> None:
    from gs_marl import sandbox

    d = sandbox.Limits()
    g = p.add_argument_group("sandbox limits")
    g.add_argument(
        "--call-limit",
        type=POSITIVE_FLOAT,
        default=d.call_s,
        metavar="S",
        help=f"seconds per act() call on the whole batch (default {d.call_s:g})",
    )
    g.add_argument(
        "--episode-limit",
        type=POSITIVE_FLOAT,
        default=d.episode_s,
        metavar="S",
        help=f"seconds in act() per play of a suite (default {d.episode_s:g})",
    )
    g.add_argument(
        "--memory-limit",
        type=POSITIVE_FLOAT,
        default=None,
        metavar="MIB",
        help=f"MiB of memory the policy may add (default {d.memory_mb:g}; the sandbox "
        "only, so not with --no-sandbox)",
    )
    g.add_argument(
        "--no-sandbox",
        action="store_true",
        help="play in this process (same checks, no isolation or memory cap; for debugging)",
    )
    g.add_argument(
        "--require-isolation",
        action="store_true",
        help="refuse to score unless the sandbox can isolate the submission "
        "(Landlock and the seccomp network filter); without it, where isolation is unavailable, changes to "
        "the board are detected and undone",
    )


def limits_of(args) -> sandbox.Limits:
    from gs_marl import sandbox

    if args.memory_limit is not None and getattr(args, "no_sandbox", False):
        raise ValueError(
            "--memory-limit has no effect with --no-sandbox (no memory cap in this process): give one of them"
        )
    memory = sandbox.Limits().memory_mb if args.memory_limit is None else args.memory_limit
    return sandbox.Limits(call_s=args.call_limit, episode_s=args.episode_limit, memory_mb=memory)


def add_track_options(p: argparse.ArgumentParser, track_help: str, suite_help: str) -> None:
    """``--track`` or ``--suite``, the configuration and ``--red``: the games of ``evaluate``
    and ``show``."""
    from gs_marl.scoring.tracks import HEADLINE, OPPONENTS, board_tracks

    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--track",
        default=None,
        type=one_of(board_tracks, "track"),
        metavar="TRACK",
        help=f"{track_help}: {', '.join(board_tracks())} (default {HEADLINE})",
    )
    which.add_argument("--suite", metavar="FILE.csv", type=existing_file, help=suite_help)
    add_config_options(p)
    p.add_argument(
        "--red",
        default=None,
        metavar="RED",
        help=f"red opponent: {', '.join(OPPONENTS)}, or a red submission spec (a directory "
        'whose manifest says side = "red", FILE.py[:attr], package.module:attr), loaded '
        "in the sandbox beside blue (default: the track's; greedy for --suite)",
    )


def add_config_options(p: argparse.ArgumentParser, tracks: str = "the track") -> None:
    g = p.add_argument_group("configuration")
    which = g.add_mutually_exclusive_group()
    which.add_argument(
        "--variant",
        metavar="ID",
        type=variant_name,
        help=f"play {tracks} under this variant (id or name; `gs-marl variants` lists them)",
    )
    which.add_argument(
        "--preset",
        metavar="NAME",
        type=preset_text,
        help=f"play {tracks} under this preset (reference, paper; for --suite the default is reference)",
    )
    g.add_argument(
        "--set",
        dest="set_",
        action="append",
        default=[],
        type=assignment,
        metavar="FIELD=VALUE",
        help="override one configuration field (repeatable; VALUE a Python literal, "
        "pi allowed: --set red_speed=0.12 --set red_turn_limit=pi/8)",
    )


def config_of(args) -> tuple[str | None, str | None, dict]:
    """(variant, preset, overrides) from --variant, --preset NAME[:FIELD=VALUE,...], --set."""
    from gs_marl.config import parse_assignments, split_preset

    preset, overrides = args.preset, {}
    if preset is not None:
        preset, overrides = split_preset(preset)
    sets = parse_assignments(args.set_)
    both = sorted(set(overrides) & set(sets))
    if both:
        raise ValueError(f"{both[0]} is set both in --preset and by --set: give it once")
    return args.variant, preset, {**overrides, **sets}


def track_under_options(track, args):
    """``track`` under the command line's --variant / --preset / --set / --red."""
    from gs_marl.scoring.tracks import with_config

    variant, preset, overrides = config_of(args)
    return with_config(
        track, variant=variant, preset=preset, overrides=overrides, red=getattr(args, "red", None)
    )


def track_of(args):
    """The track of ``evaluate`` / ``show``: --track or --suite, then the configuration."""
    from gs_marl.scoring.tracks import HEADLINE, csv_track, get_track, with_config

    if not args.suite:
        return track_under_options(get_track(args.track or HEADLINE), args)
    variant, preset, overrides = config_of(args)
    # a suite brings no configuration of its own: the preset is the track's
    track = csv_track(args.suite, preset or "reference", args.red or "greedy")
    return with_config(track, variant=variant, overrides=overrides)


def score_request(args, spec: str, tracks, want_rows: bool = True) -> sandbox.ScoreRequest:
    """The options of a scoring command parsed once: what :func:`gs_marl.sandbox.score` takes
    (a ValueError names an option that contradicts another)."""
    from gs_marl import sandbox

    limits = limits_of(args)
    check_isolation(args)
    if getattr(args, "no_sandbox", False):
        isolation = "in-process"
    else:
        isolation = "require" if getattr(args, "require_isolation", False) else "auto"
    return sandbox.ScoreRequest(spec, tuple(tracks), limits, isolation, board_dir_of(args), want_rows)


def score(request: sandbox.ScoreRequest, quiet: bool = False) -> sandbox.SandboxResult:
    """:func:`gs_marl.sandbox.score` with a progress bar over the plays."""
    from gs_marl import sandbox

    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(
            total=2 * len(request.tracks),
            desc=short(request.spec),
            unit="play",
            leave=False,
            file=sys.stderr,
            disable=None,
        )

    def progress(msg):
        if bar is None:
            return
        if msg[0] == "phase":
            bar.set_postfix_str("loading" if msg[1] == "load" else msg[1])
            if msg[1].endswith(" play 2"):
                bar.update(1)
        elif msg[0] == "done":
            bar.update(1)

    try:
        return sandbox.score(request, progress)
    finally:
        if bar is not None:
            bar.close()


def short(spec: str) -> str:
    return spec if len(spec) <= 32 else "..." + spec[-29:]


def verdict_dict(v: sandbox.Verdict) -> dict:
    return {
        "status": v.status,
        "message": v.message,
        "track": v.track,
        "case": v.case,
        "step": v.step,
        "check": v.check,
        "protection": v.protection,
    }


def check_isolation(args) -> None:
    from gs_marl import sandbox

    if not getattr(args, "require_isolation", False):
        return
    if getattr(args, "no_sandbox", False):
        raise ValueError("--require-isolation and --no-sandbox contradict each other: give one")
    if not sandbox.isolation_available():
        raise ValueError(
            "--require-isolation: the sandbox cannot isolate a submission here "
            "(it needs Landlock, Linux 5.13 or later with Landlock enabled, and a seccomp "
            "filter, Linux on x86_64 or aarch64); refusing to score"
        )


def plain(value):
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def fmt(value, digits: int) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"
