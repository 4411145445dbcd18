"""Validation and scoring in contained child processes: a bad policy gets a verdict.

The runner starts two fresh interpreters per submission (``python -c``, never a fork of the
runner), with a reduced environment and different ``PYTHONHASHSEED`` values. Each loads the
policy and plays every requested track through :func:`gs_marl.rollout.play`, every ``act``
call going through a guard: the first child plays each track twice, the second once, and
all three plays must give the same trajectories. The verdicts:

- ``VALID``: every check passed (the rows are returned);
- ``INVALID``: the policy ran but broke the contract: actions of the wrong shape, dtype or
  range, NaN, a side the tracks do not score, plays that differ (nondeterminism, within one process
  or across the two, compared by trajectory hash), a change to the board's files,
  processes left running after the play, or reported rows that do not replay;
- ``ERROR``: the policy could not be loaded, raised, ran out of memory, or its process died;
- ``TIMEOUT``: one ``act`` call took longer than ``Limits.call_s``, one play of a suite (the
  longest episode: all its cases run in one batch) spent more than ``Limits.episode_s`` in
  ``act``, or the process stopped answering.

Containment (:func:`run_contained`, the one entry point for "load this spec and do X in a
contained child"; scoring is one such task, and self-play, exploit or sweep tools that load
policies are meant to use it too): before the child imports anything of the submission's
it caps its memory (``RLIMIT_DATA``), becomes the reaper of every process the submission
starts (killed after the task; any left is a verdict) and, on Linux with Landlock, applies
the ruleset of :mod:`gs_marl.sandbox.isolation` (reads limited to the submission, the
Python environment and gs_marl; writes to a scratch folder that is deleted afterwards; no
``execve``, no TCP). Everywhere, the board's files are copied before and compared after
(:class:`BoardGuard`): a change is INVALID, the files are restored and nothing of the run is
kept. Where both layers are available the children are required to apply them and the
board's lock is not held during the run (the guard compares against the board's generation);
in detection-only mode it is held from the copy to the check. Each verdict says which protection applied
(``isolated (Landlock ABI N)`` or ``detected only``).

A red opponent that is a submission (a track whose ``red`` is a spec: ``--red SPEC``) and the
blue opponents of a red submission (:func:`gs_marl.scoring.tracks.red_field_track`) are
loaded in the same child after isolation, their files readable under it, and guarded the
same way (:class:`GuardedRed` for a red): a fault of theirs is a verdict whose message starts
with ``red opponent NAME:`` or ``blue opponent NAME:``. Rows carry red's actions where red is
not scripted, so the parent's replay runs no submission code.

Each verdict names the track, the first offending case (where one case is to blame) and the
step, with the message. The parent enforces the time limits from outside as well, killing a
child (and its process group) that hangs in native code, so nothing a policy does takes the
runner down. What a child reports travels as JSON, never as a pickle, and the runner
re-plays every returned row from its recorded actions (:func:`verify_by_replay`).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gs_marl import suites as suites_module
from gs_marl.actions import ActionError
from gs_marl.policies.scripted import Straight
from gs_marl.rollout import play
from gs_marl.sandbox.guards import BoardGuard, GuardedPolicy, GuardedRed, load_guarded
from gs_marl.sandbox.parent import HASH_SEEDS, absolute_spec, guard_holds_lock, run_contained
from gs_marl.sandbox.verdicts import (
    ERROR,
    INVALID,
    VALID,
    Limits,
    PolicyFault,
    SandboxResult,
    Verdict,
    where_raised,
)
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import Track
from gs_marl.submissions.loading import submission_reads


# --------------------------------------------------------------------------- the plays
@dataclasses.dataclass(frozen=True)
class ScoreRequest:
    """What to score and how: the one input of :func:`score` (a command's options, parsed once).

    ``isolation``: ``"auto"`` or ``"require"`` (:func:`run`'s, in two contained children), or
    ``"in-process"`` (:func:`check_and_score`: the same checks in this process, for debugging).
    ``board_dir``: the board guarded during the run."""

    spec: str
    tracks: tuple
    limits: Limits = Limits()
    isolation: str = "auto"
    board_dir: Path | None = None
    want_rows: bool = True


def score(request: ScoreRequest, progress: Callable[[tuple], None] | None = None) -> SandboxResult:
    """Validate and score ``request.spec`` on its tracks; never raises for the policy's faults.
    ``progress`` receives the (first) child's ``("phase", name, limit)`` and ``("done", track,
    n)`` messages."""
    tracks = list(request.tracks)
    if request.isolation == "in-process":
        report = (lambda *msg: progress(msg)) if progress is not None else (lambda *msg: None)
        return check_and_score(
            request.spec, tracks, request.limits, report, request.want_rows, board_dir=request.board_dir
        )
    return run(
        request.spec,
        tracks,
        request.limits,
        request.want_rows,
        progress,
        isolation=request.isolation,
        board_dir=request.board_dir,
    )


def play_tracks(
    sub,
    tracks: Sequence,
    limits: Limits,
    report: Callable[..., None] = lambda *a: None,
    want_rows: bool = True,
    plays: int = 2,
    suites_by_track: dict | None = None,
) -> SandboxResult:
    """Play each track ``plays`` times with the loaded submission ``sub`` (guarded); the
    plays must agree. The first play's hashes and actions are returned per track.

    A blue submission plays tracks whose red is scripted or a red spec (loaded here, once);
    a red submission plays tracks with a blue opponent's spec and ``red = ""``
    (:func:`gs_marl.scoring.tracks.red_field_track`)."""
    meta = sub.metadata()
    wrong = [t.name for t in tracks if (sub.side == "red") != (not t.red and bool(t.blue))]
    if wrong:
        scored = "a blue submission's" if sub.side == "red" else "a red submission's"
        return SandboxResult(
            Verdict(
                INVALID,
                f"side {sub.side!r}: track {wrong[0]} scores {scored} play; a red submission "
                "is scored against the blue submissions on the board (gs-marl submit DIR, "
                'its manifest saying side = "red")',
                check="actions",
            ),
            submission=meta,
        )
    opponents: dict[str, Any] = {}

    def opponent(spec: str, side: str, track_name: str):
        if spec not in opponents:
            report("phase", f"load {side} opponent", limits.load_s)
            loaded, verdict = load_guarded(spec, limits, side=side)
            if loaded is None:
                verdict.message = f"{side} opponent {spec}: {verdict.message}"
                verdict.track = track_name
                raise PolicyFault(verdict)
            opponents[spec] = loaded
        return opponents[spec]

    frames, timings, hashes, actions = [], {}, {}, {}
    for track in tracks:
        cases = None
        try:
            suite = (suites_by_track or {}).get(track.name)
            suite = track.load_suite() if suite is None else suite
            cases = suite["case"].to_numpy()
            config = track.config()
            red_meta = blue_meta = None
            if sub.side == "red":
                blue_sub = opponent(track.blue, "blue", track.name)
                blue_meta = blue_sub.metadata()
            elif not track.red_is_scripted:
                red_sub = opponent(track.red, "red", track.name)
                red_meta = red_sub.metadata()
            other = blue_sub if sub.side == "red" else (None if red_meta is None else red_sub)
            results, act_times = [], []
            for attempt in range(1, plays + 1):
                report("phase", f"{track.name} play {attempt}", limits.episode_s)
                blue, red, guard = _guarded_pair(sub, other, track, cases, limits, config)
                _, rollout = evaluate.play_track(blue, track, suite, red=red)
                results.append((rollout, evaluate.trajectory_hashes(rollout)))
                act_times.append(guard.act_seconds)
            verdict = nondeterminism(results, cases, track.name)
            if verdict is not None:
                return SandboxResult(verdict, submission=meta)
            first, h1 = results[0]
            if want_rows:
                frames.append(evaluate.rows(suite, first, track, meta, h1, red=red_meta, blue=blue_meta))
            hashes[track.name] = h1
            actions[track.name] = [
                evaluate.encode_actions(first.blue_actions[: int(first.steps[i]), i])
                for i in range(len(cases))
            ]
            timings[track.name] = tuple(act_times)
            report("done", track.name, len(cases))
        except Exception as exc:
            return SandboxResult(_fault_verdict(exc, track.name, cases), submission=meta)
    table = pd.concat(frames, ignore_index=True) if frames else None
    return SandboxResult(
        Verdict(VALID, f"{len(tracks)} track(s) played {plays} times, identically"),
        rows=table,
        submission=meta,
        act_seconds=timings,
        hashes=hashes,
        actions=actions,
    )


def _fault_verdict(exc: Exception, track: str, cases) -> Verdict:
    """The verdict on what a play of ``track`` raised: a guard's fault as it is, an action
    check of :func:`gs_marl.rollout.play` (red's or blue's) INVALID naming the case, memory
    and anything else ERROR."""
    if isinstance(exc, PolicyFault):
        return exc.verdict
    if isinstance(exc, ActionError):
        case = None if exc.game is None or cases is None else int(cases[exc.game])
        return Verdict(INVALID, str(exc), track, case, check="actions")
    if isinstance(exc, MemoryError):
        return Verdict(ERROR, f"out of memory: {exc}", track, check="memory")
    return Verdict(ERROR, f"{type(exc).__name__}: {exc}" + where_raised(exc), track, check="error")


def _guarded_pair(sub, other, track, cases, limits: Limits, config):
    """``(blue, red, guard)`` for one play: the submission and its opponent ``other`` (a loaded
    submission, or None for a scripted red) behind guards; ``guard`` is the submission's."""
    if sub.side == "red":
        who = f"blue opponent {other.name}: "
        blue = GuardedPolicy(other.policy, cases, limits, track.name, who)
        guard = red = GuardedRed(sub.policy, cases, limits, track.name, config)
        return blue, red, guard
    guard = blue = GuardedPolicy(sub.policy, cases, limits, track.name)
    red = None
    if other is not None:
        who = f"red opponent {other.metadata()['name']}: "
        red = GuardedRed(other.policy, cases, limits, track.name, config, who)
    return blue, red, guard


def nondeterminism(results, cases, track: str | None = None, why: str = "") -> Verdict | None:
    """The determinism check: INVALID where two plays in ``results`` (``(rollout, trajectory
    hashes)`` each, :func:`gs_marl.scoring.evaluate.trajectory_hashes`) differ, naming the
    first game that differs and the step after which it does; None where they agree. ``why``
    ends the message (what needs the policy deterministic)."""
    first, h1 = results[0]
    for second, h2 in results[1:]:
        if h1 != h2:
            i = next(k for k in range(len(h1)) if h1[k] != h2[k])
            step = _divergence(first, second, i)
            return Verdict(
                INVALID,
                "nondeterministic: two plays of the suite in one process gave "
                f"different trajectories (first difference after step {step}); seed any "
                f"randomness in reset(){why}",
                track,
                int(cases[i]),
                step,
                check="determinism",
            )
    return None


def check_and_score(
    spec: str,
    tracks: Sequence,
    limits: Limits,
    report: Callable[..., None] = lambda *a: None,
    want_rows: bool = True,
    board_dir: str | Path | None = None,
) -> SandboxResult:
    """The whole validation in the current process (``--no-sandbox``): load, then play each
    track twice. The same checks as the sandbox's first child, but no isolation, no memory
    cap, no cross-process replay and no protection against a hang in native code; with
    ``board_dir`` the board is still guarded (:class:`BoardGuard`)."""
    start = time.perf_counter()
    with BoardGuard(board_dir) as board:
        report("phase", "load", limits.load_s)
        sub, verdict = load_guarded(spec, limits)
        result = (
            SandboxResult(verdict) if sub is None else play_tracks(sub, tracks, limits, report, want_rows)
        )
        board.judge(result)
    result.verdict.protection = "none" if board_dir is None else "detected only"
    result.seconds = time.perf_counter() - start
    return result


def _divergence(a, b, i: int) -> int:
    n = min(a.states.shape[0], b.states.shape[0])
    differ = np.flatnonzero(np.any(a.states[:n, i] != b.states[:n, i], axis=1))
    return int(differ[0]) if differ.size else int(min(a.steps[i], b.steps[i]))


# --------------------------------------------------------------------------- the scoring task
def score_task(sub, prepared: dict, limits: Limits, report: Callable[..., None]) -> SandboxResult:
    """The sandbox's scoring, as a :func:`run_contained` task."""
    return play_tracks(
        sub, prepared["tracks"], limits, report, prepared["want_rows"], prepared["plays"], prepared["suites"]
    )


def _prepare_score(payload: dict) -> dict:
    """Before isolation (trusted): the tracks rebuilt, their suites read (a CSV suite may be
    anywhere) and the kernel compiled or loaded from numba's cache by one play of each suite
    with a fixed policy, so nothing needs writing to gs_marl's cache afterwards."""
    tracks = [Track(**t) for t in payload["tracks"]]
    loaded = {}
    for track in tracks:
        suite = track.load_suite()
        loaded[track.name] = suite
        starts = suites_module.to_states(suite)
        # a red that is a submission must not run before isolation: the greedy shooter warms up
        red = track.red_policy() if track.red_is_scripted else None
        play(starts, Straight(), track.config(), red=red, rng=track.noise_seed)
    return {"tracks": tracks, "suites": loaded, "want_rows": payload["want_rows"], "plays": payload["plays"]}


def _score_reads(payload: dict) -> list[Path]:
    """What the opponents the tracks load in the child may read (red specs, blue opponents)."""

    specs = set()
    for fields in payload["tracks"]:
        track = Track(**fields)
        if track.red and not track.red_is_scripted:
            specs.add(track.red)
        if track.blue:
            specs.add(track.blue)
    return [path for spec in sorted(specs) for path in submission_reads(spec)]


score_task.prepare = _prepare_score  # type: ignore[attr-defined]
score_task.reads = _score_reads  # type: ignore[attr-defined]


def run(
    spec: str,
    tracks: Sequence,
    limits: Limits = Limits(),
    want_rows: bool = True,
    progress: Callable[[tuple], None] | None = None,
    *,
    isolation: str = "auto",
    board_dir: str | Path | None = None,
) -> SandboxResult:
    """Validate (and score) ``spec`` on ``tracks`` in two contained children; never raises
    for the policy's faults. ``progress`` receives the first child's ``("phase", name,
    limit)`` and ``("done", track, n)`` messages. ``board_dir``: the board guarded during
    the run (:class:`BoardGuard`)."""
    start = time.monotonic()
    # the child runs in a scratch folder: opponents' path specs made absolute
    sent = [
        dataclasses.replace(
            t,
            red=t.red if t.red_is_scripted or not t.red else absolute_spec(t.red),
            blue=absolute_spec(t.blue) if t.blue else "",
        )
        for t in tracks
    ]
    track_dicts = [dataclasses.asdict(t) for t in sent]
    hold = guard_holds_lock(isolation)
    if not hold:
        isolation = "require"  # the board's lock is not held: the children must be isolated
    cancel = threading.Event()
    outcomes: dict[int, SandboxResult] = {}

    def child(index: int, plays: int, rows: bool, report) -> None:
        payload = {"tracks": track_dicts, "want_rows": rows, "plays": plays}
        outcome = run_contained(
            spec,
            "gs_marl.sandbox.validation:score_task",
            payload,
            limits,
            isolation=isolation,
            hash_seed=HASH_SEEDS[index],
            progress=report,
            cancel=cancel,
        )
        outcomes[index] = outcome
        if index == 0 and not outcome.verdict.ok:
            cancel.set()  # the replay is moot

    with BoardGuard(board_dir, hold=hold) as board:
        second = threading.Thread(target=child, args=(1, 1, False, None), daemon=True)
        second.start()
        child(0, 2, want_rows, progress)
        second.join()
        result = outcomes[0]
        replay = outcomes[1]
        if result.verdict.ok and not replay.verdict.ok:
            result = replay
            result.verdict.message = (
                f"in the second process (PYTHONHASHSEED={HASH_SEEDS[1]}): {result.verdict.message}"
            )
        elif result.verdict.ok:
            result.verdict.message = (
                f"{len(tracks)} track(s) played twice in one process and once in another, identically"
            )
            _compare_processes(result, replay, tracks)
        if result.verdict.ok and result.rows is not None:
            verify_by_replay(result, tracks)
            # the red specs as given, not as sent
            red_by_track = {t.name: t.red for t in tracks if t.red}
            result.rows["red"] = [
                red_by_track.get(t, r) for t, r in zip(result.rows["track"], result.rows["red"])
            ]
        for given, absolute in zip(tracks, sent):
            for spec, abs_spec in ((given.red, absolute.red), (given.blue, absolute.blue)):
                if abs_spec and abs_spec != spec:
                    result.verdict.message = result.verdict.message.replace(abs_spec, spec)
        protection = result.verdict.protection
        board.judge(result)
        result.verdict.protection = protection
    result.seconds = time.monotonic() - start
    return result


def verify_by_replay(result: SandboxResult, tracks: Sequence) -> None:
    """Re-play every returned row here from its recorded actions (no submission code runs)
    and check its outcome, steps and trajectory hash: a child that reports games it did not
    play is INVALID."""
    rows = result.rows
    for track in tracks:
        problem = evaluate.replay_problem(rows[rows["track"] == track.name], track)
        if problem:
            result.verdict = Verdict(
                INVALID,
                f"the sandbox's report does not check out: {problem} from its recorded actions",
                track.name,
                check="report",
                protection=result.verdict.protection,
            )
            result.rows = None
            return


def _compare_processes(first: SandboxResult, second: SandboxResult, tracks: Sequence) -> None:
    for track in tracks:
        h1, h2 = first.hashes.get(track.name), second.hashes.get(track.name)
        if h1 == h2:
            continue
        cases = track.load_suite()["case"].to_numpy()
        i = next((k for k in range(min(len(h1 or []), len(h2 or []))) if h1[k] != h2[k]), 0)
        a1, a2 = first.actions[track.name][i], second.actions[track.name][i]
        step = next(
            (k + 1 for k in range(min(len(a1), len(a2))) if a1[k] != a2[k]), min(len(a1), len(a2)) + 1
        )
        first.verdict = Verdict(
            INVALID,
            "nondeterministic across processes: the plays under PYTHONHASHSEED="
            f"{HASH_SEEDS[0]} and {HASH_SEEDS[1]} differ (first different action at step "
            f"{step}); do not depend on string hashing, set iteration order, the process or "
            "the clock",
            track.name,
            int(cases[i]),
            step,
            check="determinism",
            protection=first.verdict.protection,
        )
        first.rows = None
        return
