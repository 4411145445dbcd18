"""``gs-marl submit SPEC [SPEC ...]``: validate, score every track, update the board."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from gs_marl.cli.options import (
    add_board,
    add_config_options,
    add_limits,
    existing_spec,
    one_of,
    score,
    score_request,
    track_under_options,
)

HELP = "validate a policy, score every track, update the board"


def configure(p: argparse.ArgumentParser) -> None:
    from gs_marl.scoring.tracks import HELD_OUT, TRACKS, board_tracks

    p.add_argument(
        "specs",
        nargs="+",
        metavar="SPEC",
        type=existing_spec,
        help="submission directories (or any SPEC form); several allowed",
    )
    p.add_argument("--quiet", action="store_true", help="one line per submission, no progress bars")
    add_board(p)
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
        type=one_of(board_tracks, "track"),
        default=None,
        metavar="TRACK",
        help=f"tracks to score (default all: {', '.join(TRACKS)} and "
        f"{HELD_OUT}@VARIANT for every variant; under --variant, "
        "--preset or --set the first four only)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip regenerating the figures")
    p.add_argument(
        "--only-changed",
        action="store_true",
        help="score only what changed: a submission directory whose rows on a track carry "
        "the stamps scoring would write (version, suite, configuration, content hash, spec) "
        "and replay from their recorded actions is not scored again (make leaderboard)",
    )
    p.add_argument(
        "--replace",
        action="store_true",
        help="let a submission replace an entry of the same name with other content: every "
        "track's rows of the old entry go (without it such a submission is refused)",
    )
    add_config_options(p, "every track")
    add_limits(p)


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


def run(args) -> int:
    from gs_marl import board
    from gs_marl.scoring.tracks import board_tracks, get_track

    try:
        configured = bool(args.variant or args.preset or args.set_)
        names = args.tracks or list(board_tracks(configured=configured))
        tracks = _distinct([track_under_options(get_track(t), args) for t in names])
        request = score_request(args, "", tracks)
        identity = _bare_identity(args)
    except ValueError as exc:
        print(f"gs-marl submit: {exc}", file=sys.stderr)
        return 2
    board_dir = request.board_dir
    accepted, failed, notes, replaced = [], [], {}, []
    problem = _bare_problem(args.specs, identity)
    if problem:
        print(f"gs-marl submit: {problem}", file=sys.stderr)
        return 2

    def land() -> None:
        """Write the accepted rows to the board (and their notes)."""
        if not accepted:
            return
        _note_replacements(board.read_results(board_dir), accepted)
        if notes:
            with board.lock(board_dir):
                board.write_submission_notes(board_dir, notes)
        board.update(board_dir, accepted, figures=not args.no_figures, replace=replaced)
        print(f"board updated: {board_dir / board.RESULTS} ({len(accepted)} submission(s))")
        accepted.clear()
        replaced.clear()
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
        if Path(spec).is_dir():
            spec_tracks, problem = _what_to_score(spec, red, spec_tracks, board_dir, args)
            if problem:
                failed.append(spec)
                print(f"FAIL {spec}: {problem}", file=sys.stderr)
                continue
            if not spec_tracks:
                continue
        result = score(dataclasses.replace(request, spec=spec, tracks=tuple(spec_tracks)), quiet=args.quiet)
        if not result.verdict.ok:
            failed.append(spec)
            print(f"FAIL {spec}: {result.verdict}", file=sys.stderr)
            continue
        rows, meta = _board_rows(result, spec, red, board_dir, identity)
        taken = _taken_by_other_content(_results(board_dir), rows, args.replace)
        if taken:
            failed.append(spec)
            print(f"FAIL {spec}: {taken}", file=sys.stderr)
            continue
        accepted.append(rows)
        if args.replace:
            replaced.append(rows["submission"].iloc[0])
        if meta.get("kind") != "directory" or not rows["spec"].iloc[0]:
            notes[meta["name"]] = meta  # no manifest beside the board to read them from
        print(_line(spec, result, rows, time.perf_counter() - start))
    land()
    if failed:
        print(f"{len(failed)} submission(s) failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


def _bare_problem(specs: list[str], identity: dict) -> str:
    """Why the bare files or modules among ``specs`` cannot be submitted as given ("" if they can)."""
    from gs_marl.submissions.loading import MANIFEST

    bare = [s for s in specs if not Path(s).is_dir() and not classify_spec(s)]
    if bare and not identity:
        return (
            f"{bare[0]} is a bare file or module (no {MANIFEST}): give "
            "--name and --authors, or make it a submission directory"
        )
    if identity and len(bare) != 1:
        return f"--name and --authors name one bare file or module; {len(bare)} given"
    return ""


def _board_rows(result, spec: str, red: bool, board_dir: Path, identity: dict):
    """``(rows, metadata)``: a scored submission's rows as the board stores them (a red's on
    the red field, the spec relative to the board, the protection it ran under, a bare
    file's name from ``--name``)."""
    from gs_marl.scoring.tracks import RED_FIELD

    rows = result.rows.copy()
    if red:
        rows["track"] = RED_FIELD
    rows["spec"] = _relative_spec(spec, board_dir)
    rows["protection"] = result.verdict.protection
    meta = dict(result.submission or {})
    if meta.get("kind") != "directory":
        meta.update(identity)
        rows["submission"] = meta["name"]
    return rows, meta


def _what_to_score(spec: str, red: bool, tracks: list, board_dir: Path, args) -> tuple[list, str]:
    """The tracks of a submission directory to score, and a reason to refuse it ("" for
    none): under --only-changed only the tracks whose stored rows are not current or do not
    replay (:mod:`gs_marl.board.verify`); a new policy under a taken name is refused here,
    before it is scored, unless --replace."""
    from gs_marl.board import verify
    from gs_marl.scoring.tracks import RED_FIELD
    from gs_marl.submissions.loading import SubmissionError

    try:
        ident = verify.identity(spec, _relative_spec(spec, board_dir))
    except SubmissionError:
        return tracks, ""  # scored as usual: the sandbox gives the verdict
    results = _results(board_dir)
    held = set(results.loc[results["submission"] == ident.name, "submission_hash"])
    if held and held != {ident.content_hash} and not args.replace:
        return [], _taken_message(ident.name, held, ident.content_hash)
    if not args.only_changed:
        return tracks, ""
    start = time.perf_counter()
    if red:
        field = [t.name.removeprefix(f"{RED_FIELD}/blue=") for t in tracks]
        problem = verify.red_problem(results, ident, field)
        problems = {t.name: problem for t in tracks}
    else:
        problems = verify.blue_problems(results, ident, tracks)
    stale = [t for t in tracks if problems[t.name]]
    seconds = time.perf_counter() - start
    if not stale:
        print(f"current {ident.name} ({spec}): {len(tracks)} track(s) verified by replay  [{seconds:.1f} s]")
    for t in stale[:1] if red else stale:
        where = "red-field" if red else t.name
        print(f"note: {ident.name} {where}: {problems[t.name]}: scored again", file=sys.stderr)
    return stale, ""


def _results(board_dir: Path):
    """The board's rows, read again only when results.csv changed (several specs per command)."""
    path = board_dir / "results.csv"
    stat = path.stat() if path.is_file() else None
    key = (str(path), stat.st_mtime_ns if stat else 0, stat.st_size if stat else 0)
    if _RESULTS_CACHE.get("key") != key:
        from gs_marl import board

        _RESULTS_CACHE.update(key=key, rows=board.read_results(board_dir))
    return _RESULTS_CACHE["rows"]


_RESULTS_CACHE: dict = {}


def _taken_message(name: str, held: set, content_hash: str) -> str:
    return (
        f"the board's entry {name} is another policy (content {', '.join(sorted(held))}; this one "
        f"is {content_hash}); one entry is one policy: give --replace to replace every track's "
        "rows of it, or choose another name"
    )


def _taken_by_other_content(results, rows, replace: bool) -> str:
    """The refusal for scored rows whose name the board holds with other content ("" if none)."""
    name, content = rows["submission"].iloc[0], rows["submission_hash"].iloc[0]
    held = set(results.loc[results["submission"] == name, "submission_hash"])
    if replace or not held or held == {content}:
        return ""
    return _taken_message(name, held, content)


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
    from gs_marl import board
    from gs_marl.scoring.tracks import red_field_track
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
