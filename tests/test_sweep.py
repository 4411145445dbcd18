"""gs-marl sweep: grids and cell ids, board-shaped rows, resume without recomputing, retries
and failure reports, a killed worker, Ctrl-C, Ray against local processes, and the report
(tables, figures, the marl-eval export)."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from gs_marl.policies.base import as_policy
from gs_marl.scoring import evaluate
from gs_marl.scoring.evaluate import ROW_COLUMNS
from gs_marl.sweep import store
from gs_marl.sweep.backends import run_grid
from gs_marl.sweep.cells import COLUMNS, SWEEP_COLUMNS, TIMING_COLUMNS, execute
from gs_marl.sweep.grid import Grid, GridError, build_track, grid_from_dict, parse_seeds, read_grid

REPO = Path(__file__).resolve().parents[1]
#: A factory whose calls the tests count and steer: it logs "seed pid" to calls.txt, waits
#: while hold-SEED exists, sleeps a second while slow exists, raises while fail-SEED exists,
#: and returns a constant-action policy (action seed % 10).
FACTORY = textwrap.dedent(
    """
    import os, time
    from pathlib import Path

    HERE = Path(__file__).parent


    def make(seed):
        with open(HERE / "calls.txt", "a") as f:
            f.write(f"{seed} {os.getpid()}\\n")
        while (HERE / f"hold-{seed}").exists():
            time.sleep(0.05)
        if (HERE / "slow").exists():
            time.sleep(1.0)
        if (HERE / f"fail-{seed}").exists():
            raise RuntimeError(f"seed {seed} was told to fail")
        return lambda obs: seed % 10
    """
)


@pytest.fixture
def factory(tmp_path):
    path = tmp_path / "law.py"
    path.write_text(FACTORY)
    return path


def calls(factory_path: Path) -> list[tuple[int, int]]:
    log = factory_path.with_name("calls.txt")
    if not log.is_file():
        return []
    return [tuple(int(v) for v in line.split()) for line in log.read_text().splitlines() if line.strip()]


def factory_grid(factory_path: Path, seeds="0-1", tracks=("canonical",), variants=("",), retries=2) -> Grid:
    return grid_from_dict(
        {
            "entry": [{"name": "law", "factory": f"{factory_path}:make"}],
            "seeds": seeds,
            "tracks": list(tracks),
            "variants": list(variants),
            "retries": retries,
        }
    )


def sweep_cli(*args, **popen) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "gs_marl.cli", "sweep", *map(str, args), "--no-progress"],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **popen,
    )


def wait_for(predicate, timeout: float = 120.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


# --------------------------------------------------------------------------- grid
def test_seed_lists():
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert parse_seeds("0,2,5") == (0, 2, 5)
    assert parse_seeds("0-1,7") == (0, 1, 7)
    assert parse_seeds([3, 1]) == (3, 1)
    for bad in ("", "a", "1,1", "0-1,1"):
        with pytest.raises(GridError):
            parse_seeds(bad)


def test_cell_ids_hash_what_defines_the_cell(factory):
    cells = factory_grid(factory, seeds="0-2", variants=("reference", "fast-red")).cells()
    assert len(cells) == 6 and len({c.id for c in cells}) == 6
    # a renamed entry computes the same: same ids; a grid grown by seeds keeps its cells' ids
    renamed = grid_from_dict(
        {
            "entry": [{"name": "other", "factory": f"{factory}:make"}],
            "seeds": "0-2",
            "variants": ["reference", "fast-red"],
        }
    ).cells()
    assert [c.id for c in renamed] == [c.id for c in cells]
    grown = factory_grid(factory, seeds="0-4", variants=("reference", "fast-red")).cells()
    assert {c.id for c in cells} < {c.id for c in grown}
    # a change to the factory's file changes every id
    factory.write_text(FACTORY + "\n# edited\n")
    edited = factory_grid(factory, seeds="0-2", variants=("reference", "fast-red")).cells()
    assert not ({c.id for c in cells} & {c.id for c in edited})
    # trainer options are part of a train entry's definition; the cell knows its training run
    a = grid_from_dict(
        {"entry": [{"train": "dqn", "args": ["--steps", "64"]}], "variants": ["reference", "noisy"]}
    )
    b = grid_from_dict(
        {"entry": [{"train": "dqn", "args": ["--steps", "128"]}], "variants": ["reference", "noisy"]}
    )
    cells_a, cells_b = a.cells(REPO), b.cells(REPO)
    assert {c.id for c in cells_a}.isdisjoint(c.id for c in cells_b)
    assert len({c.train_id for c in cells_a}) == 1 and cells_a[0].train_id != cells_b[0].train_id


def test_grid_file_and_its_errors(tmp_path):
    grid = read_grid(REPO / "examples" / "sweep.toml")
    assert [e.kind for e in grid.entries] == ["train", "train", "submission"]
    assert grid.seeds == (0, 1, 2, 3, 4) and len(grid.variants) == 3
    assert len(grid.cells(REPO)) == 45
    # the written form reads back to the same grid
    assert grid_from_dict(json.loads(json.dumps(grid.to_dict()))) == grid
    for bad, message in (
        ({"entry": []}, "no entry"),
        ({"entry": [{"train": "dqn", "submission": "x"}]}, "exactly one"),
        ({"entry": [{"factory": "f.py:g", "args": ["--x"]}]}, "trainer's options"),
        ({"entry": [{"factory": "f.py:g"}], "tracks": ["nope"]}, "unknown track"),
        ({"entry": [{"factory": "f.py:g"}], "variants": ["nope"]}, "nope"),
        ({"entry": [{"factory": "f.py:g"}], "colour": 1}, "unknown grid key"),
        ({"entry": [{"factory": "f.py:g", "weights": 1}]}, "unknown key"),
    ):
        with pytest.raises(GridError, match=message):
            grid_from_dict(bad)
    with pytest.raises(GridError, match="no trainer"):
        grid_from_dict({"entry": [{"train": "no_such_baseline"}]}).cells(REPO)


def test_seeded_tracks_draw_per_seed_under_the_variant():
    a, b = build_track("fair-20", 0, "fast-red"), build_track("fair-20", 1, "fast-red")
    assert a.name == b.name == "fair-20@fast-red"
    assert a.config().red_speed == pytest.approx(0.12)
    assert not a.load_suite().equals(b.load_suite())
    assert build_track("fair-20", 0, "fast-red").load_suite().equals(a.load_suite())
    assert build_track("canonical", 3, "").name == "canonical"


# --------------------------------------------------------------------------- cells
def test_a_cell_returns_the_boards_rows_plus_the_sweeps_columns(factory, tmp_path):
    cell = factory_grid(factory, seeds="3", variants=("fast-red",)).cells()[0]
    result = execute(cell.to_dict(), str(tmp_path / "sweep"))
    assert result["status"] == "ok", result.get("traceback")
    frame = pd.read_csv(io.StringIO(result["csv"]), dtype=str, keep_default_na=False)
    assert tuple(frame.columns) == COLUMNS == (*ROW_COLUMNS, *SWEEP_COLUMNS, *TIMING_COLUMNS)
    assert set(frame["seed"]) == {"3"} and set(frame["cell"]) == {cell.id} and set(frame["entry"]) == {"law"}
    # the same rows the board's evaluate makes for that policy on that track
    track = build_track("canonical", 3, "fast-red")
    board = evaluate.evaluate(as_policy(lambda obs: 3), track, {"name": "law", "spec": f"{factory}:make"})
    ours = pd.read_csv(io.StringIO(result["csv"]))
    for col in (
        "track",
        "case",
        "outcome",
        "steps",
        "trajectory_hash",
        "variant",
        "suite_hash",
        "config_hash",
    ):
        assert ours[col].tolist() == board[col].tolist(), col
    assert set(ours["variant"]) == {"gs_marl/GreedyShooter-RedSpeed0.12-v0"}


def test_a_cell_that_exits_is_a_failed_cell_not_a_dead_driver(tmp_path):
    exits = tmp_path / "exits.py"
    exits.write_text("def make(seed):\n    raise SystemExit('bad option')\n")
    bad_option = grid_from_dict({"entry": [{"train": "dqn", "args": ["--set", "no_such_field=1"]}]})
    for cell in (factory_grid(exits, seeds="0").cells()[0], bad_option.cells(REPO)[0]):
        result = execute(cell.to_dict(), str(tmp_path / "sweep"), str(REPO))
        assert result["status"] == "error" and "SystemExit" in result["traceback"]


def test_a_submission_cell_is_scored_through_the_sandbox(tmp_path):
    grid = grid_from_dict(
        {"entry": [{"submission": "baselines/lead_pursuit"}], "seeds": "0", "tracks": ["fair-30"]}
    )
    cell = grid.cells(REPO)[0]
    result = execute(cell.to_dict(), str(tmp_path), str(REPO))
    assert result["status"] == "ok", result.get("traceback")
    rows = pd.read_csv(io.StringIO(result["csv"]), keep_default_na=False)
    assert len(rows) == 30 and set(rows["submission"]) == {"lead_pursuit"}
    assert rows["protection"].str.startswith(("isolated", "detected only")).all()


@pytest.mark.slow
def test_a_train_cell_trains_once_per_seed_and_plays_the_selected_checkpoint(tmp_path):
    args = [
        "--steps", "512", "--set", "num_games=8", "--set", "hidden=8", "--set", "learning_starts=64",
        "--set", "batch_size=16", "--set", "exploration_steps=256", "--set", "eval_every=512",
        "--set", "validation_size=8", "--set", "hard_probe=16",
    ]  # fmt: skip
    grid = grid_from_dict(
        {"entry": [{"train": "dqn", "args": args}], "seeds": "0", "variants": ["reference", "fast-red"]}
    )
    first, second = grid.cells(REPO)
    a = execute(first.to_dict(), str(tmp_path), str(REPO))
    assert a["status"] == "ok", a.get("traceback")
    runs = sorted(p.name for p in (tmp_path / "runs").iterdir() if not p.name.startswith("."))
    assert runs == [first.train_id]
    made = (tmp_path / "runs" / first.train_id / "submission").stat().st_mtime_ns
    b = execute(second.to_dict(), str(tmp_path), str(REPO))
    assert b["status"] == "ok", b.get("traceback")
    assert (tmp_path / "runs" / first.train_id / "submission").stat().st_mtime_ns == made  # reused
    rows = pd.concat([pd.read_csv(io.StringIO(r["csv"])) for r in (a, b)])
    assert set(rows["spec"]) == {f"runs/{first.train_id}/submission"}
    assert rows["submission_hash"].nunique() == 1
    assert set(rows["track"]) == {"canonical@reference", "canonical@fast-red"}


# --------------------------------------------------------------------------- resume
def test_a_rerun_recomputes_nothing_and_a_grown_grid_runs_only_new_cells(factory, tmp_path):
    sweep = tmp_path / "sweep"
    first = run_grid(factory_grid(factory, seeds="0-1"), sweep, workers=2, progress=False)
    assert (first.done, first.skipped, first.failed) == (2, 0, 0)
    stamps = {p.name: p.stat().st_mtime_ns for p in (sweep / store.CELLS).iterdir()}
    again = run_grid(factory_grid(factory, seeds="0-1"), sweep, workers=2, progress=False)
    assert (again.done, again.skipped) == (0, 2)
    grown = run_grid(factory_grid(factory, seeds="0-3"), sweep, workers=2, progress=False)
    assert (grown.done, grown.skipped) == (2, 2)
    assert sorted(s for s, _ in calls(factory)) == [0, 1, 2, 3]  # each seed's factory ran once
    assert all((sweep / store.CELLS / name).stat().st_mtime_ns == t for name, t in stamps.items())
    rows = store.read_rows(sweep)
    assert sorted(rows["seed"].unique()) == [0, 1, 2, 3] and len(rows) == 4 * 80


def test_a_failing_cell_is_retried_then_reported_with_its_traceback(factory, tmp_path):
    factory.with_name("fail-1").touch()
    sweep = tmp_path / "sweep"
    summary = run_grid(factory_grid(factory, seeds="0-2", retries=2), sweep, workers=2, progress=False)
    assert (summary.done, summary.failed, summary.retried) == (2, 1, 2)
    assert [s for s, _ in calls(factory)].count(1) == 3  # the first attempt and two retries
    (failure,) = store.read_failures(sweep)
    assert failure["cell"]["seed"] == 1 and len(failure["attempts"]) == 3
    assert all("seed 1 was told to fail" in a["traceback"] for a in failure["attempts"])
    assert "Traceback" in failure["attempts"][0]["traceback"]
    # fixed, the sweep runs that cell alone and forgets the failure
    factory.with_name("fail-1").unlink()
    again = run_grid(factory_grid(factory, seeds="0-2"), sweep, workers=2, progress=False)
    assert (again.done, again.skipped, again.failed) == (1, 2, 0)
    assert store.read_failures(sweep) == []


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="kill -9 of a worker by pid: Linux")
@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_worker_killed_mid_cell_is_retried(factory, tmp_path, backend):
    if backend == "ray":
        pytest.importorskip("ray", reason='Ray is an optional extra: pip install "gs-marl[ray]"')
    factory.with_name("hold-1").touch()
    sweep = tmp_path / "sweep"
    args = ("--factory", f"{factory}:make", "--seeds", "0-3", "--workers", "2", "--backend", backend)
    proc = sweep_cli(sweep, *args)
    try:
        wait_for(lambda: any(s == 1 for s, _ in calls(factory)), what="seed 1's cell to start")
        pid = next(p for s, p in calls(factory) if s == 1)
        os.kill(pid, signal.SIGKILL)
        factory.with_name("hold-1").unlink()
        out, err = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "4 cells: 0 already done, 4 run now, 0 failed" in out
    rows = store.read_rows(sweep)
    assert sorted(rows["seed"].unique()) == [0, 1, 2, 3]
    seed_1 = [p for s, p in calls(factory) if s == 1]
    assert len(seed_1) >= 2 and seed_1[-1] != pid  # run again, in another worker
    assert store.read_failures(sweep) == []


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGINT to the driver: POSIX")
def test_ctrl_c_then_restart_recomputes_no_finished_cell(factory, tmp_path):
    # seeds 2-7 wait until released, so Ctrl-C lands with those cells unfinished whatever
    # the machine's speed (one-second cells let all 8 finish first in one fresh-clone run)
    holds = [factory.with_name(f"hold-{seed}") for seed in range(2, 8)]
    for hold in holds:
        hold.touch()
    sweep = tmp_path / "sweep"
    args = (sweep, "--factory", f"{factory}:make", "--seeds", "0-7", "--workers", "2")
    # A non-interactive shell's background job (`make test &`) starts with SIGINT ignored, and an
    # ignored signal stays ignored across exec: give the driver Ctrl-C's default action back.
    proc = sweep_cli(*args, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    cells = sweep / store.CELLS
    try:
        wait_for(lambda: cells.is_dir() and len(list(cells.glob("*.csv"))) >= 2, what="two finished cells")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, (out, err)
    assert "interrupted" in err
    finished = {p.name: p.stat().st_mtime_ns for p in cells.glob("*.csv")}
    assert 2 <= len(finished) < 8
    seeds_done = {int(store.read_cell(cells / name)["seed"].iloc[0]) for name in finished}
    for hold in holds:
        hold.unlink()
    proc = sweep_cli(*args)
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    assert f"8 cells: {len(finished)} already done, {8 - len(finished)} run now, 0 failed" in out
    assert {p.name: p.stat().st_mtime_ns for p in cells.glob("*.csv") if p.name in finished} == finished
    counts = pd.Series([s for s, _ in calls(factory)]).value_counts()
    assert all(counts[s] == 1 for s in seeds_done)  # no finished cell ran again
    assert sorted(store.read_rows(sweep)["seed"].unique()) == list(range(8))


# --------------------------------------------------------------------------- Ray
@pytest.mark.slow
def test_ray_and_local_processes_give_identical_rows(factory, tmp_path):
    pytest.importorskip("ray", reason='Ray is an optional extra: pip install "gs-marl[ray]"')
    common = ("--factory", f"{factory}:make", "--seeds", "0-2", "--tracks", "canonical,fair-20")
    common += ("--variants", "reference,short-horizon", "--workers", "2")
    for backend in ("local", "ray"):
        proc = sweep_cli(tmp_path / backend, *common, "--backend", backend)
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert "12 cells: 0 already done, 12 run now, 0 failed, 0 retried" in out and f"({backend})" in out
    local = store.read_rows(tmp_path / "local").drop(columns=list(TIMING_COLUMNS))
    ray = store.read_rows(tmp_path / "ray").drop(columns=list(TIMING_COLUMNS))
    assert len(local) == 3 * 2 * (80 + 20)
    pd.testing.assert_frame_equal(local, ray)


# --------------------------------------------------------------------------- report
def test_report_tables_figures_and_marl_eval_export(factory, tmp_path):
    from gs_marl.report import build_report

    other = tmp_path / "other.py"
    other.write_text("def make(seed):\n    return lambda obs: 7 if seed % 2 else 2\n")
    grid = grid_from_dict(
        {
            "entry": [
                {"name": "law", "factory": f"{factory}:make"},
                {"name": "other", "factory": f"{other}:make"},
            ],
            "seeds": "0-2",
            "tracks": ["fair-20"],
            "variants": ["reference", "fast-red"],
        }
    )
    sweep = tmp_path / "sweep"
    assert run_grid(grid, sweep, workers=2, progress=False).done == 12
    written = build_report(sweep, reps=500)
    for name in ("aggregates.csv", "per_task.csv", "improvement.csv", "paired.csv", "report.md"):
        assert written[name].is_file()
    for name in ("aggregates.png", "profiles.png", "improvement.png"):
        assert written[name].stat().st_size > 1000
    assert "Cells: 12 finished, 0 failed." in written["report.md"].read_text()
    aggregates = pd.read_csv(written["aggregates.csv"])
    assert set(aggregates["entry"]) == {"law", "other"}
    assert (aggregates["runs"] == 3).all() and (aggregates["tasks"] == 2).all()
    assert (
        (aggregates["IQM_low"] <= aggregates["IQM"]) & (aggregates["IQM"] <= aggregates["IQM_high"])
    ).all()
    improvement = pd.read_csv(written["improvement.csv"])
    assert len(improvement) == 2
    assert improvement["p_x_beats_y"].sum() == pytest.approx(1.0)
    paired = pd.read_csv(written["paired.csv"])
    assert paired.loc[0, "cases"] == 3 * 2 * 20  # the same starts: track, variant, seed and case
    # marl-eval's layout: environment -> task -> algorithm -> run -> step_k / absolute_metrics
    data = json.loads(written["marl_eval.json"].read_text())
    assert list(data) == ["gs_marl"]
    tasks = data["gs_marl"]
    assert sorted(tasks) == ["fair-20@fast-red", "fair-20@reference"]
    rows = store.read_rows(sweep)
    for task, algorithms in tasks.items():
        assert sorted(algorithms) == ["law", "other"]
        for algorithm, runs in algorithms.items():
            assert sorted(runs) == ["0", "1", "2"]
            for run, steps in runs.items():
                assert list(steps) == ["step_0", "absolute_metrics"]  # the absolute metrics come last
                step = steps["step_0"]
                assert step["step_count"] == 0 and isinstance(step["step_count"], int)
                assert len(step["win_rate"]) == len(step["episode_length"]) == 20
                assert steps["absolute_metrics"]["win_rate"] == step["win_rate"]
                cell = rows[
                    (rows["track"] == task) & (rows["entry"] == algorithm) & (rows["seed"] == int(run))
                ]
                assert sum(step["win_rate"]) == cell["outcome"].eq("blue_win").sum()
                assert step["episode_length"] == cell.sort_values("case")["steps"].tolist()


def test_report_refuses_two_cells_of_one_entry_seed_and_task():
    from gs_marl.report import cell_scores

    rows = pd.DataFrame(
        {
            "entry": ["dqn"] * 4,
            "seed": [0] * 4,
            "track": ["canonical"] * 4,
            "cell": ["a", "a", "b", "b"],
            "case": [1, 2, 1, 2],
            "outcome": ["blue_win", "red_win"] * 2,
            "steps": [10, 20, 11, 21],
        }
    )
    assert cell_scores(rows[rows["cell"] == "a"])["win_rate"].tolist() == [0.5]
    with pytest.raises(ValueError, match="rename one"):
        cell_scores(rows)
