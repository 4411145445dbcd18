"""The cross-play report: every blue against every red on the canonical suite, rated.

``gs-marl crossplay`` plays each (blue, red) pair on the 80 canonical cases (one batch per
pair) and writes, under ``--out``:

- ``crossplay.csv``: one tidy row per game (blue, red, case, outcome, steps, the trajectory
  hash, both policies' content hashes, the suite's and configuration's hashes);
- ``win_rate.png``: the blue-by-red matrix of blue's score (wins plus half the draws, of the
  cases played) as a heatmap;
- ``ratings.csv``: one row per player (blues and reds on one scale) with its Bradley-Terry
  rating and bootstrap interval, and its Nash-averaging rating and equilibrium weight.

The population is bipartite: a game is always a blue against a red. Bradley-Terry puts both
sides on one scale, ``P(blue b beats red r) = sigmoid(rating[b] - rating[r])``, fitted on
the whole matrix (:func:`gs_marl.gametheory.bradley_terry`); blues are compared with each
other only through the reds they share. Nash averaging treats the matrix as a zero-sum
meta-game between a blue meta-player and a red one (:func:`gs_marl.gametheory.nash_average`).

Blues default to every ``baselines/*`` directory whose manifest says ``side = "blue"``; reds
to the greedy shooter, the lead-pursuit red and every ``side = "red"`` directory there. A
blue submission is played in a contained child (:func:`gs_marl.sandbox.run_contained`),
with each red submission loaded in that child after isolation (its files are added to the
reads); scripted reds (``greedy``, ``lead-pursuit``) are built there. ``--no-sandbox`` plays
everything in this process. Every game the child reports is re-played here from its
recorded actions, and its outcome, steps and trajectory hash must agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gs_marl import suites
from gs_marl.actions import ActionError
from gs_marl.config import make_config
from gs_marl.gametheory import bootstrap_bradley_terry, nash_average
from gs_marl.kernel import Outcome
from gs_marl.policies.pursuit import SCRIPTED_REDS, scripted_red
from gs_marl.policies.scripted import Straight
from gs_marl.rollout import play
from gs_marl.sandbox import (
    INVALID,
    VALID,
    GuardedPolicy,
    GuardedRed,
    Limits,
    PolicyFault,
    SandboxResult,
    Verdict,
    load_guarded,
    run_contained,
)
from gs_marl.sandbox import absolute_spec as sandbox_absolute_spec
from gs_marl.scoring import evaluate
from gs_marl.scoring.evaluate import OUTCOME_NAMES, RecordedActions
from gs_marl.submissions.loading import (
    SubmissionError,
    find_manifest,
    load_submission,
    read_manifest,
    submission_reads,
)
from gs_marl.version import __version__

#: Reds built by name rather than loaded from a spec.
#: Blue's score per outcome: a draw (or a tie under ties="draw") is half a win.
BLUE_SCORE = {
    int(Outcome.BLUE_WIN): 1.0,
    int(Outcome.RED_WIN): 0.0,
    int(Outcome.DRAW): 0.5,
    int(Outcome.TIE): 0.5,
}
#: The Gaussian prior (standard deviation, log-odds) of the Bradley-Terry fit. Blues that
#: win all 80 cases against a red leave the maximum-likelihood fit unbounded; under this
#: prior such a gap is about 5-6 log-odds (a 99.5% win chance), read as "at least that".
DEFAULT_PRIOR_SD = 3.0
DEFAULT_BOOTSTRAP = 200
ROW_COLUMNS = (
    "blue",
    "red",
    "case",
    "outcome",
    "steps",
    "trajectory_hash",
    "blue_hash",
    "red_hash",
    "preset",
    "suite_hash",
    "config_hash",
    "package_version",
    "protection",
)


@dataclass(frozen=True)
class Player:
    """One policy of the report: its display name, its spec and its side."""

    name: str
    spec: str
    side: str


# --------------------------------------------------------------------------- discovery
def directory_players(root: str | Path) -> tuple[list[Player], list[Player]]:
    """``(blues, reds)``: every submission directory directly under ``root`` (the
    baselines, a self-play run's pool of snapshots), by its manifest's side, sorted by
    folder name. A folder without a valid manifest is skipped."""

    blues, reds = [], []
    root = Path(root)
    for directory in sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []:
        if find_manifest(directory) is None:
            continue
        try:
            manifest = read_manifest(directory)
        except SubmissionError:
            continue
        player = Player(str(manifest.get("name") or directory.name), str(directory), manifest["side"])
        (blues if player.side == "blue" else reds).append(player)
    return blues, reds


def baseline_players(baselines_dir: str | Path = "baselines") -> tuple[list[Player], list[Player]]:
    """``(blues, reds)``: the submission directories under ``baselines_dir`` by side
    (:func:`directory_players`), reds after the scripted ones."""
    blues, reds = directory_players(baselines_dir)
    return blues, [Player(name, name, "red") for name in SCRIPTED_REDS] + reds


def player_from_spec(spec: str, side: str) -> Player:
    """A player for a command-line spec: a scripted red's name, or a submission spec (a
    directory's manifest name, else the spec's last path part)."""
    if side == "red" and spec in SCRIPTED_REDS:
        return Player(spec, spec, "red")

    path = Path(spec)
    name = path.name or spec
    if path.is_dir() and find_manifest(path) is not None:
        try:
            name = str(read_manifest(path).get("name") or name)
        except SubmissionError:
            pass
    elif ":" in spec and not path.exists():
        name = spec
    return Player(name, spec, side)


# --------------------------------------------------------------------------- playing
def _red_policy(spec: str, config) -> tuple[Any, str]:
    """(policy, content hash) of a red: scripted by name, or a submission loaded as red."""
    if spec in SCRIPTED_REDS:
        return scripted_red(spec, config), ""

    sub = load_submission(spec)
    if sub.side != "red":
        raise ValueError(f"{spec}: side {sub.side!r}, a red was asked for")
    return sub.policy, sub.content_hash


def absolute_spec(spec: str) -> str:
    """A path spec made absolute (:func:`gs_marl.sandbox.absolute_spec`); a scripted red's
    name as it is."""
    return spec if spec in SCRIPTED_REDS else sandbox_absolute_spec(spec)


def game_records(rollout) -> dict[str, list]:
    """A played batch as JSON-compatible lists: outcomes, steps, hashes and both sides'
    actions per game (enough to re-play it)."""

    n = rollout.outcome.shape[0]
    return {
        "outcome": rollout.outcome.astype(int).tolist(),
        "steps": rollout.steps.astype(int).tolist(),
        "trajectory_hash": evaluate.trajectory_hashes(rollout),
        "blue_actions": [
            evaluate.encode_actions(rollout.blue_actions[: int(rollout.steps[i]), i]) for i in range(n)
        ],
        "red_actions": [
            rollout.red_actions[: int(rollout.steps[i]), i].astype(float).tolist() for i in range(n)
        ],
    }


def _play_pair(blue, red, starts: np.ndarray, config) -> dict[str, list]:

    return game_records(play(starts, blue, config, red=red, record=True))


def crossplay_task(sub, payload: dict, limits, report) -> Any:
    """The :func:`~gs_marl.sandbox.run_contained` task: the loaded blue ``sub``
    against each red of ``payload["reds"]`` on the payload's cases, one batch per red.

    Both sides are guarded (:class:`~gs_marl.sandbox.GuardedPolicy` for blue,
    :class:`~gs_marl.sandbox.GuardedRed` for a red submission: time per call and
    per play, the actions' contract). ``value`` is ``{red spec: {"red_hash", records...} or
    {"error": message}}``: a red that cannot be loaded, raises, hangs or plays out of
    contract fails its own pair only; a fault of the blue's is the verdict.
    """

    config = make_config(payload["preset"])
    starts = np.asarray(payload["starts"], dtype=np.float64)
    cases = np.asarray(payload["cases"])
    meta = sub.metadata()
    if sub.side != "blue":
        return SandboxResult(
            Verdict(INVALID, f"side {sub.side!r}: cross-play rows are blue against red", check="actions"),
            submission=meta,
        )
    value = {}
    for spec in payload["reds"]:
        track = f"crossplay/red={spec}"
        red_who = f"red {spec}: "
        if spec in SCRIPTED_REDS:
            red, red_hash = scripted_red(spec, config), ""
        else:
            report("phase", f"load red {spec}", limits.load_s)
            red_sub, verdict = load_guarded(spec, limits)
            if red_sub is None:
                value[spec] = {"error": red_who + str(verdict)}
                continue
            if red_sub.side != "red":
                value[spec] = {"error": red_who + f"side {red_sub.side!r}, a red was asked for"}
                continue
            red = GuardedRed(red_sub.policy, cases, limits, track, config, who=red_who)
            red_hash = red_sub.content_hash
        # Both sides' act() calls count against the phase: each may take up to episode_s.
        report("phase", f"against {spec}", 2 * limits.episode_s)
        try:
            guard = GuardedPolicy(sub.policy, cases, limits, track)
            value[spec] = {"red_hash": red_hash, **_play_pair(guard, red, starts, config)}
        except PolicyFault as fault:
            if not fault.verdict.message.startswith(red_who):
                return SandboxResult(fault.verdict, submission=meta)
            value[spec] = {"error": str(fault.verdict)}
        except ActionError as exc:  # blue's actions come checked by its guard: this is red's
            case = int(cases[exc.game]) if exc.game is not None else None
            value[spec] = {"error": red_who + str(exc) + (f" (case {case})" if case else "")}
        except Exception as exc:
            value[spec] = {"error": red_who + f"{type(exc).__name__}: {exc}"}
    return SandboxResult(Verdict(VALID, f"{len(value)} red(s) played"), submission=meta, value=value)


def _prepare_crossplay(payload: dict) -> dict:
    """Before isolation (trusted): the kernel compiled, or loaded from numba's cache, by one
    play of the starts against each scripted red, so nothing writes to the cache later."""

    config = make_config(payload["preset"])
    starts = np.asarray(payload["starts"], dtype=np.float64)

    for name in SCRIPTED_REDS:
        play(starts, Straight(), config, red=scripted_red(name, config), record=True)
    return payload


def _crossplay_reads(payload: dict) -> list[Path]:

    return [p for spec in payload["reds"] if spec not in SCRIPTED_REDS for p in submission_reads(spec)]


crossplay_task.prepare = _prepare_crossplay  # type: ignore[attr-defined]
crossplay_task.reads = _crossplay_reads  # type: ignore[attr-defined]


def verify_records(records: dict[str, list], starts: np.ndarray, config) -> None:
    """Re-play a pair's games from their recorded actions; a ValueError if any outcome,
    step count or trajectory hash differs from what was reported."""

    blue = RecordedActions.blue_from_rows(records["blue_actions"])
    red = RecordedActions(records["red_actions"], "red", np.float64)
    replay = _play_pair(blue, red, starts, config)
    for key in ("outcome", "steps", "trajectory_hash"):
        if replay[key] != records[key]:
            i = next(k for k in range(len(replay[key])) if replay[key][k] != records[key][k])
            raise ValueError(
                f"game {i} does not re-play: {key} {records[key][i]!r} reported, {replay[key][i]!r} re-played"
            )


def play_blue(
    blue: Player,
    reds: Sequence[Player],
    starts: np.ndarray,
    cases: np.ndarray,
    preset: str,
    sandbox: bool = True,
    limits=None,
) -> dict[str, Any]:
    """One blue against every red: ``{"blue_hash", "protection", "pairs": {red spec:
    records or {"error"}}}``, or ``{"error": verdict}`` if the blue itself failed.
    ``limits``: the sandbox's :class:`~gs_marl.sandbox.Limits` (its defaults if None)."""
    config = make_config(preset)
    specs = [r.spec for r in reds]
    if sandbox:
        # The child's working directory is its scratch folder: path specs travel absolute.
        absolute = {absolute_spec(spec): spec for spec in specs}
        payload = {
            "reds": list(absolute),
            "starts": starts.tolist(),
            "cases": cases.tolist(),
            "preset": preset,
        }
        result = run_contained(blue.spec, "gs_marl.crossplay:crossplay_task", payload, limits or Limits())
        if not result.verdict.ok:
            return {"error": str(result.verdict)}
        pairs = {}
        for sent, records in result.value.items():
            if "error" in records:
                records = {"error": records["error"].replace(sent, absolute[sent])}
            pairs[absolute[sent]] = records
        protection = result.verdict.protection
        blue_hash = (result.submission or {}).get("content_hash", "")
    else:
        try:
            sub = load_submission(blue.spec)
        except Exception as exc:
            return {"error": f"cannot load {blue.spec}: {type(exc).__name__}: {exc}"}
        if sub.side != "blue":
            return {"error": f"{blue.spec}: side {sub.side!r}, a blue was asked for"}
        pairs, protection, blue_hash = {}, "none", sub.content_hash
        for spec in specs:
            try:
                red, red_hash = _red_policy(spec, config)
                pairs[spec] = {"red_hash": red_hash, **_play_pair(sub.policy, red, starts, config)}
            except Exception as exc:
                pairs[spec] = {"error": f"red {spec}: {type(exc).__name__}: {exc}"}
    for spec, records in pairs.items():
        if "error" not in records:
            try:
                verify_records(records, starts, config)
            except ValueError as exc:
                pairs[spec] = {"error": f"blue {blue.name} against red {spec}: {exc}"}
    return {"blue_hash": blue_hash, "protection": protection, "pairs": pairs}


def crossplay_rows(
    blues: Sequence[Player],
    reds: Sequence[Player],
    preset: str = "reference",
    cases: int | None = None,
    sandbox: bool = True,
    workers: int = 1,
    progress=None,
    limits=None,
) -> tuple[pd.DataFrame, list[str]]:
    """Every blue against every red on the canonical suite (its first ``cases`` cases if
    given): ``(rows, failures)``, the tidy rows of :data:`ROW_COLUMNS` and one message per
    blue or pair that could not be played."""
    config = make_config(preset)
    suite = suites.canonical()
    if cases is not None:
        suite = suite.iloc[:cases].reset_index(drop=True)
    starts = suites.to_states(suites.validate(suite, config))
    case_numbers = suite["case"].to_numpy()
    suite_hash, config_hash = suites.suite_hash(suite), config.config_hash()

    def one(blue: Player) -> tuple[Player, dict]:
        out = play_blue(blue, reds, starts, case_numbers, preset, sandbox, limits)
        if progress is not None:
            progress(blue)
        return blue, out

    with ThreadPoolExecutor(max(1, workers)) as pool:
        results = list(pool.map(one, blues))
    frames, failures = [], []
    for blue, out in results:
        if "error" in out:
            failures.append(f"blue {blue.name}: {out['error']}")
            continue
        for red in reds:
            records = out["pairs"].get(red.spec, {"error": f"red {red.spec}: not played"})
            if "error" in records:
                failures.append(f"blue {blue.name}: {records['error']}")
                continue
            frames.append(
                pd.DataFrame(
                    {
                        "blue": blue.name,
                        "red": red.name,
                        "case": case_numbers.astype(np.int64),
                        "outcome": [OUTCOME_NAMES[o] for o in records["outcome"]],
                        "steps": np.asarray(records["steps"], np.int64),
                        "trajectory_hash": records["trajectory_hash"],
                        "blue_hash": out["blue_hash"],
                        "red_hash": records["red_hash"],
                        "preset": preset,
                        "suite_hash": suite_hash,
                        "config_hash": config_hash,
                        "package_version": __version__,
                        "protection": out["protection"],
                    }
                )
            )
    rows = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(ROW_COLUMNS))
    return rows, failures


# --------------------------------------------------------------------------- analysis
SCORE_OF_NAME = {OUTCOME_NAMES[k]: v for k, v in BLUE_SCORE.items()}


def score_tensor(rows: pd.DataFrame) -> tuple[np.ndarray, list[str], list[str], np.ndarray]:
    """``(scores, blues, reds, cases)``: ``scores[b, r, k]`` is blue b's score against red r
    on case k (1, 1/2 or 0), blues and reds in order of first appearance. Every pair must
    have played the same cases."""
    blues = list(dict.fromkeys(rows["blue"]))
    reds = list(dict.fromkeys(rows["red"]))
    cases = np.sort(rows["case"].unique())
    scores = np.full((len(blues), len(reds), len(cases)), np.nan)
    b = rows["blue"].map({n: i for i, n in enumerate(blues)}).to_numpy()
    r = rows["red"].map({n: i for i, n in enumerate(reds)}).to_numpy()
    k = np.searchsorted(cases, rows["case"].to_numpy())
    scores[b, r, k] = rows["outcome"].map(SCORE_OF_NAME).to_numpy(dtype=float)
    if np.isnan(scores).any():
        raise ValueError("every blue must have played every red on the same cases (some pair is missing)")
    return scores, blues, reds, cases


def ratings(
    rows: pd.DataFrame,
    prior_sd: float = DEFAULT_PRIOR_SD,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
    anchor: str | None = "greedy",
) -> pd.DataFrame:
    """One row per player: ``player, side, score`` (mean score over its games, from its own
    side: a red's is 1 minus blue's), ``bt_rating, bt_low, bt_high`` (bipartite
    Bradley-Terry, MAP under an N(0, prior_sd^2) prior, 95% percentile interval from
    ``n_boot`` resamples of the cases; the gauge puts red ``anchor`` at 0 when it played,
    else the mean at 0), ``nash_rating`` (Nash averaging of blue's score minus 1/2: a
    player's expected advantage against the other side's maximum-entropy equilibrium) and
    ``nash_weight`` (its probability in that equilibrium). Sorted by side, then BT rating."""

    scores, blues, reds, _ = score_tensor(rows)
    names = blues + reds
    anchor_index = len(blues) + reds.index(anchor) if anchor in reds else None
    fit, intervals = bootstrap_bradley_terry(
        scores, n_boot=n_boot, seed=seed, prior_sd=prior_sd, anchor=anchor_index
    )
    rate = scores.mean(axis=2)
    nash = nash_average(rate - 0.5)
    frame = pd.DataFrame(
        {
            "player": names,
            "side": ["blue"] * len(blues) + ["red"] * len(reds),
            "games": [scores.shape[1] * scores.shape[2]] * len(blues)
            + [scores.shape[0] * scores.shape[2]] * len(reds),
            "score": np.concatenate([rate.mean(axis=1), 1.0 - rate.mean(axis=0)]),
            "bt_rating": fit.rating,
            "bt_low": intervals[:, 0],
            "bt_high": intervals[:, 1],
            "nash_rating": np.concatenate([nash.row_rating, nash.col_rating]) + 0.0,
            "nash_weight": np.concatenate([nash.equilibrium.row, nash.equilibrium.col]),
        }
    )
    frame = frame.sort_values(["side", "bt_rating"], ascending=[True, False], kind="stable")
    return frame.reset_index(drop=True)


def win_rate_matrix(rows: pd.DataFrame) -> pd.DataFrame:
    """Blue-by-red table of blue's score (wins plus half the draws) over the cases played."""
    scores, blues, reds, _ = score_tensor(rows)
    return pd.DataFrame(
        scores.mean(axis=2), index=pd.Index(blues, name="blue"), columns=pd.Index(reds, name="red")
    )


def heatmap(matrix: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """The win-rate matrix as a PNG: blues down, reds across, each cell annotated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_blue, n_red = matrix.shape
    fig, ax = plt.subplots(figsize=(max(5.0, 2.6 + 1.1 * n_red), 1.4 + 0.42 * n_blue), dpi=110)
    image = ax.imshow(matrix.to_numpy(), cmap="RdBu", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(n_red), matrix.columns, rotation=30, ha="right")
    ax.set_yticks(range(n_blue), matrix.index)
    ax.set_xlabel("red")
    ax.set_ylabel("blue")
    for i in range(n_blue):
        for j in range(n_red):
            v = matrix.iat[i, j]
            ax.text(
                j,
                i,
                f"{v:.2f}",
                ha="center",
                va="center",
                fontsize=8,
                color="white" if abs(v - 0.5) > 0.3 else "black",
            )
    fig.colorbar(image, ax=ax, label="blue's score (wins + draws/2)")
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
