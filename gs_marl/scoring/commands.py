"""The scoring commands: ``gs-marl evaluate``, ``submit``, ``board`` and ``show``.

``evaluate SPEC [--track T | --suite FILE.csv] [--json]``  score one track, print a summary
``submit SPEC [SPEC ...] [--quiet]``   validate, score every track, update the board
``board [--print]``                    regenerate leaderboard/README.md and figures from the CSV
``show SPEC --case N [--track T] --out FILE.png``   draw one engagement
``withdraw NAME``                      remove a submission's rows and regenerate the board

Every command takes ``--board DIR`` (``--board-dir`` is the same option) and works from any
directory: the default board is the ``leaderboard/`` of the repository gs_marl runs from (a
checkout or an editable install), else ``./leaderboard``.

``evaluate``, ``show`` and ``submit`` play their tracks under another configuration with
``--variant ID`` (a variant's id or name, ``gs-marl variants`` lists them) or ``--preset
NAME``, and ``--set FIELD=VALUE`` (repeatable; the value a Python literal, ``pi`` allowed:
``--set red_turn_limit=pi/8``); the track is then named ``TRACK@CONFIG``
(:func:`gs_marl.scoring.tracks.with_config`). ``--red`` replaces the track's opponent: a
scripted one (``greedy``, ``lead-pursuit``) or any red submission spec, loaded and checked in
the sandbox like blue, its content hash in the rows' ``red_hash``. An option that would have
no effect in combination with the others is an error naming it.

``submit`` takes red submissions too (a directory whose manifest says ``side = "red"``):
a red plays the canonical suite against every blue submission on the board, and the board's
README gets a red table (:func:`gs_marl.scoring.board.red_table`). ``evaluate`` of a red
directory plays the same games and prints them, writing nothing.

Every policy runs in the sandbox (:mod:`gs_marl.sandbox`: contained children, the
board guarded); ``--no-sandbox`` plays it in this process instead (same checks, the board
still guarded, but no isolation or memory cap: for debugging). ``--require-isolation``
refuses to score where the operating system's isolation (Landlock) is unavailable.

``submit`` with several SPECs (``gs-marl submit baselines/*``) treats each on its own: a
failed one is reported and changes nothing, the others land, and the exit status is 1 if any
failed. Entries a shell glob brings in that are plainly not submissions (a file other than
``.py``, a directory whose name starts with ``_`` or ``.``) are skipped with a note; any other
directory without a ``submission.toml`` is an error, since it is most likely a submission
missing its manifest.
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import operator
import sys
import time
from pathlib import Path

from gs_marl import sandbox
from gs_marl.scoring.tracks import (
    HEADLINE,
    HELD_OUT,
    OPPONENTS,
    RED_FIELD,
    TRACKS,
    board_tracks,
    csv_track,
    get_track,
    red_field_track,
    with_config,
)
from gs_marl.submissions.loading import MANIFEST

DEFAULT_BOARD = "leaderboard"


def default_board() -> Path:
    """The repository's ``leaderboard/`` when gs_marl runs from a checkout, else
    ``./leaderboard``."""
    import gs_marl
    from gs_marl.submissions.loading import repository_of

    root = repository_of(Path(gs_marl.__file__).parent)
    if root is not None and (root / DEFAULT_BOARD).is_dir():
        return root / DEFAULT_BOARD
    return Path(DEFAULT_BOARD)


def _add_board(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--board",
        "--board-dir",
        dest="board_dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="board directory (default: the repository's leaderboard/)",
    )


def _board_dir(args) -> Path:
    return Path(args.board_dir) if args.board_dir is not None else default_board()


# --------------------------------------------------------------------------- shared options
def _add_limits(p: argparse.ArgumentParser) -> None:
    d = sandbox.Limits()
    g = p.add_argument_group("sandbox limits")
    g.add_argument(
        "--call-limit",
        type=float,
        default=d.call_s,
        metavar="S",
        help=f"seconds per act() call on the whole batch (default {d.call_s:g})",
    )
    g.add_argument(
        "--episode-limit",
        type=float,
        default=d.episode_s,
        metavar="S",
        help=f"seconds in act() per play of a suite (default {d.episode_s:g})",
    )
    g.add_argument(
        "--memory-limit",
        type=float,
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
        "(Landlock); without it, where isolation is unavailable, changes to "
        "the board are detected and undone",
    )


def _limits(args) -> sandbox.Limits:
    if args.memory_limit is not None and getattr(args, "no_sandbox", False):
        raise ValueError(
            "--memory-limit has no effect with --no-sandbox (no memory cap in this process): give one of them"
        )
    memory = sandbox.Limits().memory_mb if args.memory_limit is None else args.memory_limit
    return sandbox.Limits(call_s=args.call_limit, episode_s=args.episode_limit, memory_mb=memory)


def _add_config_options(p: argparse.ArgumentParser, tracks: str = "the track") -> None:
    g = p.add_argument_group("configuration")
    which = g.add_mutually_exclusive_group()
    which.add_argument(
        "--variant",
        metavar="ID",
        help=f"play {tracks} under this variant (id or name; `gs-marl variants` lists them)",
    )
    which.add_argument(
        "--preset",
        metavar="NAME",
        help=f"play {tracks} under this preset (reference, paper; for --suite the default is reference)",
    )
    g.add_argument(
        "--set",
        dest="set_",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override one configuration field (repeatable; VALUE a Python literal, "
        "pi allowed: --set red_speed=0.12 --set red_turn_limit=pi/8)",
    )


_OPERATORS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}


def parse_value(text: str):
    """A ``--set`` value: a Python literal (number, tuple, string), with ``pi`` and
    arithmetic allowed (``pi/8``, ``(0.05, 0.1)``); a bare word is a string."""
    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except SyntaxError:
        return text
    if isinstance(tree, ast.Name) and tree.id != "pi":
        return text

    def value(node):
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.Tuple | ast.List):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](value(node.operand))
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](value(node.left), value(node.right))
        raise ValueError(f"--set: cannot read {text!r} (a number, a tuple, a string or pi)")

    return value(tree)


def parse_assignments(items) -> dict:
    """``["red_speed=0.12", ...]`` as a dict of field -> value."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set takes FIELD=VALUE, got {item!r}")
        name = name.strip()
        if name in out:
            raise ValueError(f"--set {name} given twice")
        if name == "name":
            raise ValueError("--set name: the configuration's name is not a rule; set a field")
        out[name] = parse_value(text)
    return out


def split_preset(text: str) -> tuple[str, dict]:
    """``"reference:red_speed=0.12,max_steps=50"`` as ``("reference", {...})``: a preset with
    field overrides (the same as ``--preset reference --set red_speed=0.12 ...``)."""
    name, _, rest = text.partition(":")
    items, depth, current = [], 0, ""
    for ch in rest:
        depth += ch in "([" and 1 or (ch in ")]" and -1 or 0)
        if ch == "," and depth == 0:
            items.append(current)
            current = ""
        else:
            current += ch
    if current.strip():
        items.append(current)
    return name.strip(), parse_assignments(items)


def _config_args(args) -> tuple[str | None, str | None, dict]:
    """(variant, preset, overrides) from --variant, --preset NAME[:FIELD=VALUE,...], --set."""
    preset, overrides = args.preset, {}
    if preset is not None:
        preset, overrides = split_preset(preset)
    sets = parse_assignments(args.set_)
    both = sorted(set(overrides) & set(sets))
    if both:
        raise ValueError(f"{both[0]} is set both in --preset and by --set: give it once")
    return args.variant, preset, {**overrides, **sets}


def _configured(track, args):
    """``track`` under the command line's --variant / --preset / --set / --red."""
    variant, preset, overrides = _config_args(args)
    return with_config(
        track, variant=variant, preset=preset, overrides=overrides, red=getattr(args, "red", None)
    )


def _track_from_args(args):
    """The track of ``evaluate`` / ``show``: --track or --suite, then the configuration."""
    if not args.suite:
        return _configured(get_track(args.track or HEADLINE), args)
    variant, preset, overrides = _config_args(args)
    # a suite brings no configuration of its own: the preset is the track's
    track = csv_track(args.suite, preset or "reference", args.red or "greedy")
    return with_config(track, variant=variant, overrides=overrides)


def _score(spec: str, tracks, args, want_rows: bool = True, quiet: bool = False) -> sandbox.SandboxResult:
    """Run the sandbox (or the in-process path) with a progress bar over the plays."""
    limits = _limits(args)
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(
            total=2 * len(tracks), desc=_short(spec), unit="play", leave=False, file=sys.stderr, disable=None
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

    board_dir = _board_dir(args)
    try:
        if getattr(args, "no_sandbox", False):
            result = sandbox.check_and_score(
                spec, tracks, limits, lambda *m: progress(m), want_rows, board_dir=board_dir
            )
        else:
            isolation = "require" if getattr(args, "require_isolation", False) else "auto"
            result = sandbox.run(
                spec, tracks, limits, want_rows, progress, isolation=isolation, board_dir=board_dir
            )
    finally:
        if bar is not None:
            bar.close()
    return result


def _short(spec: str) -> str:
    return spec if len(spec) <= 32 else "..." + spec[-29:]


# --------------------------------------------------------------------------- evaluate
def configure_evaluate(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "spec", metavar="SPEC", help="package.module:attr, FILE.py[:attr], or a submission directory"
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--track", default=None, choices=list(board_tracks()), help=f"track to score (default {HEADLINE})"
    )
    which.add_argument("--suite", metavar="FILE.csv", help="score a custom suite from a CSV file")
    _add_config_options(p)
    p.add_argument(
        "--red",
        default=None,
        metavar="RED",
        help=f"red opponent: {', '.join(OPPONENTS)}, or a red submission spec (a directory "
        'whose manifest says side = "red", FILE.py[:attr], package.module:attr), loaded '
        "in the sandbox beside blue (default: the track's; greedy for --suite)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print JSON (summary and per-case outcomes and steps) instead of a table",
    )
    _add_board(p)
    _add_limits(p)


def run_evaluate(args) -> int:
    from gs_marl.scoring import evaluate

    try:
        track = _track_from_args(args)
        track.load_suite()
        _limits(args)
        _check_isolation(args)
    except (OSError, ValueError) as exc:
        print(f"gs-marl evaluate: {exc}", file=sys.stderr)
        return 2
    if manifest_side(args.spec) == "red":
        return _evaluate_red(args)
    result = _score(args.spec, [track], args, quiet=args.json)
    if not result.verdict.ok:
        if args.json:
            print(
                json.dumps(
                    {"spec": args.spec, "track": track.name, "verdict": _verdict_dict(result.verdict)},
                    indent=2,
                )
            )
        else:
            print(f"{args.spec}: {result.verdict}", file=sys.stderr)
        return 1
    rows = result.rows
    summary = evaluate.summarize(rows).iloc[0]
    if args.json:
        payload = {
            "spec": args.spec,
            "submission": result.submission["name"],
            "track": track.name,
            "verdict": _verdict_dict(result.verdict),
            "summary": {
                k: _plain(summary[k])
                for k in (
                    "n",
                    "wins",
                    "losses",
                    "draws",
                    "win_rate",
                    "win_rate_low",
                    "win_rate_high",
                    "mean_steps_to_win",
                    "max_steps_to_win",
                )
            },
            "act_seconds": list(result.act_seconds.get(track.name, ())),
            "stamps": {
                k: str(rows[k].iloc[0])
                for k in ("package_version", "suite_hash", "config_hash", "submission_hash")
            },
            "red": {"red": str(rows["red"].iloc[0]), "red_hash": str(rows["red_hash"].iloc[0])},
            "protection": result.verdict.protection,
            "cases": [
                {"case": int(c), "outcome": o, "steps": int(s), "trajectory_hash": h}
                for c, o, s, h in zip(rows["case"], rows["outcome"], rows["steps"], rows["trajectory_hash"])
            ],
        }
        print(json.dumps(payload, indent=2))
        return 0
    print(f"{result.submission['name']} on {track.name}: {track.description}")
    print(f"  wins {summary['wins']}/{summary['n']}, losses {summary['losses']}, draws {summary['draws']}")
    print(
        f"  win rate {summary['win_rate']:.1%} (95% CI {summary['win_rate_low']:.1%} to "
        f"{summary['win_rate_high']:.1%})"
    )
    print(
        f"  steps to win: mean {_fmt(summary['mean_steps_to_win'], 1)}, "
        f"max {_fmt(summary['max_steps_to_win'], 0)}"
    )
    print(
        f"  stamps: version {rows['package_version'].iloc[0]}, suite {rows['suite_hash'].iloc[0]}, "
        f"config {rows['config_hash'].iloc[0]}, submission {rows['submission_hash'].iloc[0]}"
        + (f", red {rows['red_hash'].iloc[0]}" if rows["red_hash"].iloc[0] else "")
        + f"; sandbox {result.verdict.protection}"
    )
    acts = result.act_seconds.get(track.name, ())
    print(
        f"  {result.verdict}  ({result.seconds:.1f} s in all; the policy's act() took "
        f"{' and '.join(f'{a:.2f} s' for a in acts)} in the two plays)"
    )
    return 0


def _evaluate_red(args) -> int:
    """``evaluate`` of a red submission: its games against the board's blue field, as
    ``submit`` would score them, printed and not written."""
    board_dir = _board_dir(args)
    tracks, problem = red_field_tracks(board_dir)
    if problem:
        print(f"gs-marl evaluate: {args.spec} is a red submission: {problem}", file=sys.stderr)
        return 2
    if args.track or args.suite or args.variant or args.preset or args.set_ or args.red:
        print(
            f"note: {args.spec} is a red: it plays the canonical cases (reference preset) against "
            "the board's blue field; --track, --suite, --variant, --preset, --set and --red do not apply",
            file=sys.stderr,
        )
    result = _score(args.spec, tracks, args, quiet=args.json)
    if not result.verdict.ok:
        if args.json:
            print(
                json.dumps({"spec": args.spec, "track": RED_FIELD, "verdict": _verdict_dict(result.verdict)})
            )
        else:
            print(f"{args.spec}: {result.verdict}", file=sys.stderr)
        return 1
    rows = result.rows
    per_blue = {
        str(blue): {
            "red_wins": int(g["outcome"].eq("red_win").sum()),
            "n": len(g),
            "mean_steps_of_wins": _plain(g.loc[g["outcome"].eq("red_win"), "steps"].mean()),
            "blue_hash": str(g["blue_hash"].iloc[0]),
        }
        for blue, g in rows.groupby("blue", sort=True)
    }
    wins = int(rows["outcome"].eq("red_win").sum())
    if args.json:
        payload = {
            "spec": args.spec,
            "submission": result.submission["name"],
            "side": "red",
            "track": RED_FIELD,
            "verdict": _verdict_dict(result.verdict),
            "red_wins": wins,
            "n": len(rows),
            "per_blue": per_blue,
            "submission_hash": str(rows["submission_hash"].iloc[0]),
        }
        print(json.dumps(payload, indent=2))
        return 0
    print(
        f"{result.submission['name']} (red) against the blue field of {board_dir}: {wins}/{len(rows)} cases won"
    )
    for blue, p in per_blue.items():
        print(f"  vs {blue}: {p['red_wins']}/{p['n']}, mean steps of wins {_fmt(p['mean_steps_of_wins'], 1)}")
    print(f"  {result.verdict}  ({result.seconds:.1f} s in all)")
    return 0


def _verdict_dict(v: sandbox.Verdict) -> dict:
    return {
        "status": v.status,
        "message": v.message,
        "track": v.track,
        "case": v.case,
        "step": v.step,
        "check": v.check,
        "protection": v.protection,
    }


def _check_isolation(args) -> None:
    if not getattr(args, "require_isolation", False):
        return
    if getattr(args, "no_sandbox", False):
        raise ValueError("--require-isolation and --no-sandbox contradict each other: give one")
    if not sandbox.isolation_available():
        raise ValueError(
            "--require-isolation: the sandbox cannot isolate a submission here "
            "(no Landlock: Linux 5.13 or later with Landlock enabled); refusing to "
            "score"
        )


def _plain(value):
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _fmt(value, digits: int) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


# --------------------------------------------------------------------------- submit
def configure_submit(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "specs", nargs="+", metavar="SPEC", help="submission directories (or any SPEC form); several allowed"
    )
    p.add_argument("--quiet", action="store_true", help="one line per submission, no progress bars")
    _add_board(p)
    p.add_argument(
        "--name",
        default=None,
        help="the board name of a bare file or module (required for one; a "
        "directory's name is its manifest's)",
    )
    p.add_argument(
        "--authors",
        default=None,
        metavar="A[,B]",
        help="the authors of a bare file or module (comma-separated; required for one)",
    )
    p.add_argument(
        "--tracks",
        nargs="+",
        choices=list(board_tracks()),
        default=None,
        metavar="TRACK",
        help=f"tracks to score (default all: {', '.join(TRACKS)} and "
        f"{HELD_OUT}@VARIANT for every variant; under --variant, "
        "--preset or --set the first four only)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip regenerating the figures")
    _add_config_options(p, "every track")
    _add_limits(p)


def _distinct(tracks: list) -> list:
    """The tracks less any that plays the same games as an earlier one (under --variant or
    --preset the ``paper`` track is the canonical cases under that configuration too)."""
    seen, out = {}, []
    for track in tracks:
        key = (track.suite, track.red, track.config().config_hash())
        if key in seen:
            print(
                f"note: {track.name} plays the games of {seen[key]}: scored once, as {seen[key]}",
                file=sys.stderr,
            )
            continue
        seen[key] = track.name
        out.append(track)
    return out


def classify_spec(spec: str) -> str | None:
    """None if ``spec`` should be submitted, else the reason to skip it (glob litter)."""
    from gs_marl.submissions.loading import find_manifest

    path = Path(spec)
    if path.is_dir():
        if find_manifest(path) is None and path.name.startswith(("_", ".")):
            return "not a submission directory"
        return None
    if path.is_file() and path.suffix != ".py":
        return "not a submission (a file other than .py)"
    return None


def run_submit(args) -> int:
    from gs_marl.scoring import board

    try:
        configured = bool(args.variant or args.preset or args.set_)
        names = args.tracks or list(board_tracks(configured=configured))
        tracks = _distinct([_configured(get_track(t), args) for t in names])
        _limits(args)
        _check_isolation(args)
        identity = _bare_identity(args)
    except ValueError as exc:
        print(f"gs-marl submit: {exc}", file=sys.stderr)
        return 2
    board_dir = _board_dir(args)
    accepted, failed, notes = [], [], {}
    bare = [s for s in args.specs if not Path(s).is_dir() and not classify_spec(s)]
    if bare and not identity:
        print(
            f"gs-marl submit: {bare[0]} is a bare file or module (no {MANIFEST}): give "
            "--name and --authors, or make it a submission directory",
            file=sys.stderr,
        )
        return 2
    if identity and len(bare) != 1:
        print(
            f"gs-marl submit: --name and --authors name one bare file or module; {len(bare)} given",
            file=sys.stderr,
        )
        return 2

    def land() -> None:
        """Write the accepted rows to the board (and their notes)."""
        if not accepted:
            return
        _note_replacements(board.read_results(board_dir), accepted)
        if notes:
            with board.lock(board_dir):
                board.write_submission_notes(board_dir, notes)
        board.update(board_dir, accepted, figures=not args.no_figures)
        print(f"board updated: {board_dir / board.RESULTS} ({len(accepted)} submission(s))")
        accepted.clear()
        notes.clear()

    # blues first, and on the board before any red is scored: a red plays the blue field
    # with this command's blues in it (gs-marl submit baselines/*)
    sides = {spec: manifest_side(spec) for spec in args.specs}
    for spec in sorted(args.specs, key=lambda s: sides[s] == "red"):
        reason = classify_spec(spec)
        if reason:
            print(f"skip {spec}: {reason}", file=sys.stderr)
            continue
        start = time.perf_counter()
        red = sides[spec] == "red"
        if red:
            land()
            spec_tracks, problem = red_field_tracks(board_dir)
            if problem:
                failed.append(spec)
                print(f"FAIL {spec}: {problem}", file=sys.stderr)
                continue
            if configured or args.tracks:
                print(
                    f"note: {spec} is a red: it plays the canonical cases (reference preset) against "
                    "the blue field; --tracks, --variant, --preset and --set apply to blues only",
                    file=sys.stderr,
                )
        else:
            spec_tracks = tracks
        result = _score(spec, spec_tracks, args, quiet=args.quiet)
        if not result.verdict.ok:
            failed.append(spec)
            print(f"FAIL {spec}: {result.verdict}", file=sys.stderr)
            continue
        rows = result.rows.copy()
        if red:
            rows["track"] = RED_FIELD
        rows["spec"] = _relative_spec(spec, board_dir)
        rows["protection"] = result.verdict.protection
        meta = dict(result.submission or {})
        if meta.get("kind") != "directory":
            meta.update(identity)
            rows["submission"] = meta["name"]
        accepted.append(rows)
        if meta.get("kind") != "directory" or not rows["spec"].iloc[0]:
            notes[meta["name"]] = meta  # no manifest beside the board to read them from
        print(_line(spec, result, rows, time.perf_counter() - start))
    land()
    if failed:
        print(f"{len(failed)} submission(s) failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


def manifest_side(spec: str) -> str:
    """The side a submission directory's manifest names ("blue" for anything else: a bare
    file or module is a blue, and a bad manifest fails in the sandbox). Reads TOML only."""
    from gs_marl.submissions.loading import SubmissionError, read_manifest

    if not Path(spec).is_dir():
        return "blue"
    try:
        return read_manifest(spec)["side"]
    except SubmissionError:
        return "blue"


def red_field_tracks(board_dir: Path) -> tuple[list, str]:
    """``(tracks, "")``: one :func:`~gs_marl.scoring.tracks.red_field_track` per blue on the
    board's ``canonical`` track whose recorded spec still names a submission (a path
    relative to the board's parent, or package.module:attr); or ``([], why not)``."""
    from gs_marl.scoring import board
    from gs_marl.submissions.loading import spec_problem

    field = board.blue_field(board.read_results(board_dir))
    tracks = []
    for name, spec in zip(field["submission"], field["spec"]):
        local = board_dir.parent / str(spec)
        resolved = str(local) if spec and local.exists() else str(spec)
        if not spec or spec_problem(resolved):
            print(
                f"note: blue {name} left out of the red field: its spec {spec!r} does not load here",
                file=sys.stderr,
            )
            continue
        tracks.append(red_field_track(name, resolved))
    if not tracks:
        return [], f"no blue submission on the canonical track of {board_dir} to play against"
    return tracks, ""


def _note_replacements(existing, accepted) -> None:
    """Say so when a name's board rows came from another spec or other content."""
    if existing.empty:
        return
    before = existing.groupby("submission").first()
    for rows in accepted:
        name = rows["submission"].iloc[0]
        if name not in before.index:
            continue
        old = before.loc[name]
        if old["spec"] != rows["spec"].iloc[0]:
            print(
                f"note: {name} ({rows['spec'].iloc[0]}) replaces the board rows of {old['spec']}, "
                "which used the same name",
                file=sys.stderr,
            )
        elif old["submission_hash"] != rows["submission_hash"].iloc[0]:
            print(
                f"note: {name}: new content {rows['submission_hash'].iloc[0]} replaces "
                f"{old['submission_hash']}",
                file=sys.stderr,
            )


def _bare_identity(args) -> dict:
    """``{"name", "authors"}`` from --name and --authors (both or neither), validated."""
    from gs_marl.submissions.loading import valid_name

    if args.name is None and args.authors is None:
        return {}
    if not args.name or not args.authors:
        raise ValueError("--name and --authors go together: give both")
    authors = [a.strip() for a in args.authors.split(",") if a.strip()]
    if not authors:
        raise ValueError("--authors: give at least one name")
    return {"name": valid_name(args.name), "authors": authors}


def _relative_spec(spec: str, board_dir: Path) -> str:
    """A path spec relative to the board's parent (the repository root), for README links;
    "" for anything outside the repository (the board never records such a path: the row's
    name and content hash identify the submission)."""
    from gs_marl.submissions.loading import split_spec

    path, attr = Path(spec), None
    if not path.exists():
        head, attr = split_spec(spec)
        path = Path(head)
        if not path.exists():
            return spec  # package.module:attr
    suffix = f":{attr}" if attr else ""
    try:
        return path.resolve().relative_to(board_dir.resolve().parent).as_posix() + suffix
    except ValueError:
        return ""


def _line(spec: str, result, rows, seconds: float) -> str:
    parts = []
    if rows["side"].iloc[0] == "red":
        for name, g in rows.groupby("blue", sort=False):
            parts.append(f"vs {name} {int(g['outcome'].eq('red_win').sum())}/{len(g)}")
    for name, g in rows[rows["side"] != "red"].groupby("track", sort=False):
        parts.append(f"{name} {int(g['outcome'].eq('blue_win').sum())}/{len(g)}")
    return f"ok   {rows['submission'].iloc[0]} ({spec}): {', '.join(parts)}  [{seconds:.1f} s]"


# --------------------------------------------------------------------------- board
def configure_board(p: argparse.ArgumentParser) -> None:
    _add_board(p)
    p.add_argument("--print", dest="print_", action="store_true", help="print the tables")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")


def run_board(args) -> int:
    from gs_marl.scoring import board

    board_dir = _board_dir(args)
    with board.lock(board_dir):
        results = board.read_results(board_dir)
        path = board.generate(board_dir, results, figures=not args.no_figures)
    if args.print_:
        print(
            board.terminal_tables(
                board.board_table(results, board.read_optimal(board_dir)),
                results,
                board.read_variant_capture(board_dir),
            )
        )
    else:
        print(f"wrote {path}")
    return 0


# --------------------------------------------------------------------------- show
def configure_show(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC", nargs="?", help="the policy (not with --record)")
    p.add_argument("--case", type=int, default=None, metavar="N", help="case number (required with SPEC)")
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="FILE",
        help="draw a line saved by `gs-marl exploit --out`",
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--track", default=None, choices=list(board_tracks()), help=f"track of the case (default {HEADLINE})"
    )
    which.add_argument("--suite", metavar="FILE.csv", help="a custom suite from a CSV file")
    _add_config_options(p)
    p.add_argument(
        "--red",
        default=None,
        metavar="RED",
        help=f"red opponent: {', '.join(OPPONENTS)}, or a red submission spec (a directory "
        'whose manifest says side = "red", FILE.py[:attr], package.module:attr), loaded '
        "in the sandbox beside blue (default: the track's; greedy for --suite)",
    )
    p.add_argument("--out", required=True, metavar="FILE.png")
    _add_board(p)
    _add_limits(p)


def run_show(args) -> int:
    """Score the track in the sandbox, then re-play the case from its recorded actions."""
    from gs_marl.scoring import evaluate, figures

    if args.record is not None or args.spec is None or args.case is None:
        return show_record(args)
    try:
        track = _track_from_args(args)
        suite = track.load_suite()
        _limits(args)
        _check_isolation(args)
    except (OSError, ValueError) as exc:
        print(f"gs-marl show: {exc}", file=sys.stderr)
        return 2
    if args.case not in set(suite["case"]):
        print(
            f"gs-marl show: track {track.name} has no case {args.case} "
            f"(cases {suite['case'].min()}..{suite['case'].max()})",
            file=sys.stderr,
        )
        return 2
    result = _score(args.spec, [track], args)
    if not result.verdict.ok:
        print(f"{args.spec}: {result.verdict}", file=sys.stderr)
        return 1
    row = result.rows[result.rows["case"] == args.case].iloc[0]
    rollout = evaluate.replay_row(row, track, suite)
    title = f"{result.submission['name']}, {track.name} case {args.case}"
    out = figures.single_engagement(
        rollout.states[:, 0],
        int(rollout.outcome[0]),
        int(rollout.steps[0]),
        track.config(),
        title,
        Path(args.out),
        red=track.red,
    )
    print(f"wrote {out}: {row['outcome']} in {row['steps']} steps")
    return 0


def show_record(args) -> int:
    """``gs-marl show --record FILE --out x.png``: a saved exploit line, re-played and drawn."""
    from gs_marl.exploit.replay import draw_record

    if args.record is None or args.spec is not None:
        print("gs-marl show: give SPEC and --case N, or --record FILE alone", file=sys.stderr)
        return 2
    try:
        out, text = draw_record(args.record, Path(args.out))
    except (OSError, ValueError) as exc:
        print(f"gs-marl show: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}: {text}")
    return 0


# --------------------------------------------------------------------------- withdraw
def configure_withdraw(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", metavar="NAME", help="the submission's board name")
    _add_board(p)
    p.add_argument("--no-figures", action="store_true", help="skip regenerating the figures")


def run_withdraw(args) -> int:
    """Remove every row of NAME from results.csv (atomically, under the lock), then
    regenerate the README and figures."""
    from gs_marl.scoring import board

    board_dir = _board_dir(args)
    if not (board_dir / board.RESULTS).is_file():
        print(f"gs-marl withdraw: no board at {board_dir} (no {board.RESULTS})", file=sys.stderr)
        return 2
    with board.lock(board_dir):
        results = board.read_results(board_dir)
        mine = results["submission"] == args.name
        if not mine.any():
            names = ", ".join(sorted(results["submission"].unique())) or "none"
            print(
                f"gs-marl withdraw: no entry named {args.name!r} on {board_dir} (entries: {names})",
                file=sys.stderr,
            )
            return 1
        kept = results.loc[~mine].reset_index(drop=True)
        board.atomic_write(board_dir / board.RESULTS, board.results_text(kept))
        board.write_submission_notes(board_dir, {}, remove=[args.name])
        board.generate(board_dir, kept, figures=not args.no_figures)
    tracks = results.loc[mine, "track"].nunique()
    print(
        f"withdrew {args.name}: {int(mine.sum())} row(s) on {tracks} track(s) removed from "
        f"{board_dir / board.RESULTS}"
    )
    return 0
