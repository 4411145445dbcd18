"""The held-out variants track: each held-out@VARIANT track plays exactly the games of direct
play under the variant; every board row names its configuration's variant; a submission's
manifest says which variant it was trained for, and the board leaves that one out of its
held-out mean; the planner's variant_capture.csv replays."""

import dataclasses
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gs_marl import board, rollout, sandbox, suites
from gs_marl.policies import GreedyShooter
from gs_marl.scoring import evaluate
from gs_marl.scoring.tracks import (
    CUSTOM,
    HELD_OUT_SEED,
    HELD_OUT_SIZE,
    TRACKS,
    Track,
    board_tracks,
    get_track,
    held_out_track,
    held_out_tracks,
    variant_id,
    with_config,
)
from gs_marl.submissions.loading import SubmissionError, load_submission, read_manifest
from gs_marl.variants import get_variant, list_variants

ROOT = Path(__file__).resolve().parents[1]


def test_one_held_out_track_per_registered_variant():
    tracks = held_out_tracks()
    assert list(tracks) == [f"held-out@{v.name}" for v in list_variants()]
    for v in list_variants():
        track = tracks[f"held-out@{v.name}"]
        assert track.config().config_hash() == v.config().config_hash()
        assert track.suite == f"fair:{HELD_OUT_SIZE}:{HELD_OUT_SEED}"
        assert track.noise_seed == HELD_OUT_SEED and track.red == "greedy"
        assert get_track(track.name) == track == get_track(f"held-out@{v.id}")
        assert Track(**dataclasses.asdict(track)) == track  # plain data for the sandbox child
    assert list(board_tracks()) == [*TRACKS, *tracks]
    assert board_tracks(configured=True) == TRACKS
    with pytest.raises(ValueError, match="unknown variant 'nope'"):
        get_track("held-out@nope")


@pytest.mark.parametrize("name", ["fast-red", "symmetric", "noisy"])
def test_held_out_track_scores_a_scripted_policy_as_direct_play(name):
    """The track's rows are the games rollout.play gives on the variant's own fair suite,
    under its rules, noise seeded with the track's seed: through the sandbox's in-process
    path, the one `gs-marl submit` runs in its child."""
    v = get_variant(name)
    track = held_out_track(name)
    starts = suites.fair(HELD_OUT_SIZE, HELD_OUT_SEED, config=v.config())
    direct = rollout.play(starts, GreedyShooter("blue", config=v.config()), v.config(), rng=HELD_OUT_SEED)
    rows = evaluate.evaluate(GreedyShooter("blue", config=v.config()), track)
    assert rows["case"].tolist() == starts["case"].tolist()
    assert rows["steps"].tolist() == direct.steps.tolist()
    assert rows["outcome"].tolist() == [evaluate.OUTCOME_NAMES[int(o)] for o in direct.outcome]
    assert np.array_equal(rows.loc[:, list(evaluate.FINAL_COLUMNS)].to_numpy(), direct.final_state)
    assert set(rows["variant"]) == {v.id}

    result = sandbox.check_and_score(str(ROOT / "baselines/pure_pursuit"), [track], sandbox.Limits())
    assert result.verdict.ok, result.verdict
    policy = load_submission(ROOT / "baselines/pure_pursuit").policy
    direct = rollout.play(starts, policy, v.config(), rng=HELD_OUT_SEED)
    assert result.rows["steps"].tolist() == direct.steps.tolist()
    assert result.rows["outcome"].tolist() == [evaluate.OUTCOME_NAMES[int(o)] for o in direct.outcome]


def test_noise_seed_matters_only_under_noise():
    noisy = held_out_track("noisy")
    other = dataclasses.replace(noisy, noise_seed=HELD_OUT_SEED + 1)
    blue = GreedyShooter("blue")
    assert (
        evaluate.evaluate(blue, noisy)["trajectory_hash"].tolist()
        != evaluate.evaluate(blue, other)["trajectory_hash"].tolist()
    )
    quiet = held_out_track("fast-red")
    assert (
        evaluate.evaluate(blue, quiet)["trajectory_hash"].tolist()
        == evaluate.evaluate(blue, dataclasses.replace(quiet, noise_seed=7))["trajectory_hash"].tolist()
    )


def test_every_row_names_its_configurations_variant():
    blue = GreedyShooter("blue")
    reference, paper = get_variant("reference").id, get_variant("paper").id
    for name, expected in (("canonical", reference), ("paper", paper), ("lead-pursuit", reference)):
        rows = evaluate.evaluate(blue, get_track(name))
        assert set(rows["variant"]) == {expected}
        assert set(rows["trained_variant"]) == {reference}  # no manifest: reference
    under = with_config(get_track("canonical"), variant="agile-red")
    assert set(evaluate.evaluate(blue, under)["variant"]) == {get_variant("agile-red").id}
    custom = with_config(get_track("canonical"), overrides={"red_speed": 0.13})
    assert variant_id(custom.config()) == CUSTOM
    # a configuration equal to a variant's is that variant, whatever it is called
    same = with_config(get_track("canonical"), overrides={"red_speed": 0.12})
    assert variant_id(same.config()) == get_variant("fast-red").id


def test_results_without_the_variant_columns_are_read(tmp_path):
    rows = pd.concat([evaluate.evaluate(GreedyShooter("blue"), get_track(t)) for t in ("canonical", "paper")])
    legacy = rows.drop(columns=["variant", "trained_variant"])
    (tmp_path / board.RESULTS).write_text(legacy.to_csv(index=False))
    read = board.read_results(tmp_path)
    assert list(read.columns) == list(evaluate.ROW_COLUMNS)
    assert read["variant"].tolist() == rows["variant"].tolist()
    assert set(read["trained_variant"]) == {""}
    board.generate(tmp_path, read, figures=False)
    assert "### `paper`" in (tmp_path / board.README).read_text()


def _submission(root: Path, extra: str, name: str = "sub") -> Path:
    d = root / name
    d.mkdir()
    (d / "policy.py").write_text(
        textwrap.dedent("""
        from gs_marl.policies import GreedyShooter
        def make_policy():
            return GreedyShooter("blue")
    """)
    )
    (d / "submission.toml").write_text(f'name = "{name}"\nentry_point = "policy.py:make_policy"\n{extra}\n')
    return d


def test_the_manifests_variant_key(tmp_path):
    fast = get_variant("fast-red").id
    assert read_manifest(_submission(tmp_path, 'variant = "fast-red"', "a"))["variant"] == fast
    assert read_manifest(_submission(tmp_path, f'variant = "{fast}"', "b"))["variant"] == fast
    assert read_manifest(_submission(tmp_path, "", "c"))["variant"] == get_variant("reference").id
    # preset = "paper" without a variant key is the paper variant (dqn_paper's manifest)
    assert read_manifest(_submission(tmp_path, 'preset = "paper"', "d"))["variant"] == get_variant("paper").id
    assert read_manifest(ROOT / "baselines/dqn_paper")["variant"] == get_variant("paper").id
    assert read_manifest(ROOT / "baselines/dqn")["variant"] == get_variant("reference").id
    sub = load_submission(_submission(tmp_path, 'variant = "agile-red"', "e"))
    rows = evaluate.evaluate(sub.policy, get_track("canonical"), sub.metadata())
    assert set(rows["trained_variant"]) == {get_variant("agile-red").id}


@pytest.mark.parametrize("value", ['"fast-blue"', "3", '""'])
def test_a_bad_variant_key_is_an_error_naming_it(tmp_path, value):
    d = _submission(tmp_path, f"variant = {value}")
    with pytest.raises(SubmissionError, match=r"'variant'") as info:
        read_manifest(d)
    assert value.strip('"') in str(info.value)


def _rows(name: str, trained: str, win_rates: dict[str, float]) -> pd.DataFrame:
    """Made-up held-out rows: each variant's first k of 20 cases won."""
    frames = []
    for variant, rate in win_rates.items():
        won = int(round(rate * 20))
        frames.append(
            pd.DataFrame(
                {
                    "submission": name,
                    "track": f"held-out@{variant}",
                    "case": range(1, 21),
                    "outcome": ["blue_win"] * won + ["red_win"] * (20 - won),
                    "steps": 10,
                    "variant": get_variant(variant).id,
                    "trained_variant": get_variant(trained).id,
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def test_the_trained_variant_is_left_out_of_the_held_out_mean():
    rates = {"reference": 0.9, "paper": 0.5, "fast-red": 0.3, "noisy": 0.4}
    results = pd.concat([_rows("a", "reference", rates), _rows("b", "paper", rates)])
    table = board.held_out_table(results).set_index("submission")
    assert table.loc["a", "trained_win_rate"] == pytest.approx(0.9)
    assert table.loc["a", "held_out_mean"] == pytest.approx((0.5 + 0.3 + 0.4) / 3)
    assert table.loc["a", "gap"] == pytest.approx(0.9 - 0.4)
    assert table.loc["b", "trained_win_rate"] == pytest.approx(0.5)
    assert table.loc["b", "held_out_mean"] == pytest.approx((0.9 + 0.3 + 0.4) / 3)
    assert table.loc["b", "held_out_variants"] == 3
    view = board.held_out_view(board.held_out_table(results)).set_index("submission")
    assert view.loc["a", "reference"] == "90.0*" and view.loc["a", "paper"] == "50.0"
    assert view.loc["b", "paper"] == "50.0*" and view.loc["b", "trained for"] == "paper"


def test_steps_over_the_planner_use_held_out_won_sample_cases_only():
    results = _rows("a", "reference", {"reference": 1.0, "fast-red": 0.5, "noisy": 1.0})
    capture = pd.DataFrame(
        {
            "variant": [get_variant(v).id for v in ("reference", "fast-red", "fast-red", "noisy")],
            "name": ["reference", "fast-red", "fast-red", "noisy"],
            "case": [1, 1, 15, 1],
            "found_steps": [4.0, 7.0, 3.0, np.nan],
            "lower_bound": "",
            "kind": ["certified", "upper bound", "upper bound", "n/a"],
            "note": ["", "", "", "noise"],
        }
    )
    table = board.held_out_table(results, capture).set_index("submission")
    # reference is the trained variant, fast-red case 15 was lost, noisy is n/a: case 1 only
    assert table.loc["a", "planner_cases"] == 1
    assert table.loc["a", "planner_gap"] == pytest.approx(10 - 7)
    summary = board.planner_summary(capture).set_index("variant")
    assert summary.loc["noisy", "planner wins"] == "n/a"
    assert summary.loc["noisy", "kind"] == "n/a: noise"
    assert summary.loc["fast-red", "planner wins"] == "2/2 (100.0%)"


class _Sequence:
    side = "blue"

    def __init__(self, actions):
        self.actions, self.t = actions, 0

    def reset(self):
        self.t = 0

    def act(self, obs):
        a = self.actions[min(self.t, len(self.actions) - 1)]
        self.t += 1
        return np.full(len(obs), a, np.int64)


def test_variant_capture_csv_replays():
    """Every planned row of leaderboard/variant_capture.csv is a blue win in found_steps under
    its variant's rules from its held-out case; n/a exactly where the model does not apply."""
    capture = board.read_variant_capture(ROOT / "leaderboard")
    if capture is None:
        pytest.skip("leaderboard/variant_capture.csv not generated")
    assert set(capture["variant"]) == {v.id for v in list_variants()}
    na = {
        v.id
        for v in list_variants()
        if v.config().red_actions != "turn" or v.config().ties != "red" or v.config().observation_noise
    }
    assert set(capture.loc[capture["kind"] == "n/a", "variant"]) == na
    assert set(capture["kind"]) <= {"certified", "upper bound", "not found", "n/a"}
    planned = capture[capture["kind"].isin(board.PLANNED_KINDS)]
    for vid, g in planned.groupby("variant"):
        v = get_variant(vid)
        suite = held_out_track(v).load_suite().set_index("case")
        for r in g.itertuples(index=False):
            actions = [int(a) for a in r.actions.split()]
            assert len(actions) == r.found_steps
            start = suite.loc[[r.case]].reset_index()
            out = rollout.play(start, _Sequence(actions), v.config())
            assert (int(out.outcome[0]), int(out.steps[0])) == (1, r.found_steps), (v.name, r.case)
            assert int(r.lower_bound) <= r.found_steps
            assert (r.kind == "certified") == (int(r.lower_bound) == r.found_steps)
