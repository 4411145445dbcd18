"""Configuration validation (errors name the field) and the suites (fair draws, CSV)."""

import math

import numpy as np
import pandas as pd
import pytest

import gs_marl
from gs_marl import kernel, suites
from gs_marl.config import EngagementConfig, make_config


@pytest.mark.parametrize(
    "field, value",
    [
        ("red_speed", -0.1),
        ("blue_speeds", (-0.05, 0.1)),
        ("targeting_range", math.nan),
        ("red_turn_limit", math.nan),
        ("max_steps", 0),
        ("targeting_half_angle", 0.0),
        ("targeting_half_angle", math.pi + 1e-9),
        ("targeting_half_angle", -0.1),
        ("reward_scheme", "winner_takes_all"),
    ],
)
def test_bad_field_is_named(field, value):
    with pytest.raises(ValueError, match=field):
        make_config("reference", **{field: value})
    with pytest.raises(ValueError, match=field):  # every env factory validates the same way
        gs_marl.parallel_env(**{field: value})


def test_half_angle_pi_is_allowed():
    assert make_config(targeting_half_angle=math.pi).targeting_half_angle == math.pi


def test_unknown_field_and_preset():
    with pytest.raises(ValueError, match="red_sped"):
        gs_marl.parallel_env(red_sped=0.1)
    with pytest.raises(ValueError, match="preset"):
        gs_marl.parallel_env(preset="nope")


def test_presets_are_the_spec_table():
    ref, paper = make_config("reference"), make_config("paper")
    assert (ref.blue_turn_step, ref.red_turn_limit, ref.targeting_half_angle) == (
        math.pi / 24,
        math.pi / 12,
        math.pi / 24,
    )
    assert (paper.blue_turn_step, paper.red_turn_limit, paper.targeting_half_angle) == (
        math.pi / 12,
        math.pi / 6,
        math.pi / 12,
    )
    for cfg in (ref, paper):
        assert (cfg.blue_speeds, cfg.red_speed, cfg.targeting_range, cfg.max_steps) == (
            (0.05, 0.1),
            0.1,
            0.25,
            100,
        )
    assert isinstance(gs_marl.parallel_env(preset=paper).config, EngagementConfig)


def test_fair_none_firing_and_seeded():
    suite = suites.fair(200, seed=7)
    states = suites.to_states(suite)
    for preset in ("reference", "paper"):
        bf, rf = kernel.can_fire(states, make_config(preset))
        assert not (bf | rf).any()
    sep = np.hypot(states[:, 0] - states[:, 3], states[:, 1] - states[:, 4])
    assert sep.min() >= 0.5 and sep.max() <= 0.9
    pd.testing.assert_frame_equal(suite, suites.fair(200, seed=7))


def test_csv_round_trip_is_exact(tmp_path):
    suite = suites.fair(50, seed=3)
    path = suites.save_csv(suite, tmp_path / "suite.csv")
    back = suites.load_csv(path)
    assert list(back.columns) == list(suites.COLUMNS)
    assert np.array_equal(suites.to_states(back), suites.to_states(suite))  # bit-exact
    assert suites.suite_hash(back) == suites.suite_hash(suite)


@pytest.mark.parametrize(
    "content, message",
    [
        ("case,blue_x,blue_y\n1,0.5,0\n", "missing column 'blue_heading'"),
        ("case,blue_x,blue_y,blue_heading,red_x,red_y,red_heading\n1,abc,0,0,0,0,0\n", "blue_x"),
        ("case,blue_x,blue_y,blue_heading,red_x,red_y,red_heading\n", "no cases"),
        ("", "not a readable CSV"),
        ("case,blue_x,blue_y,blue_heading,red_x,red_y,red_heading\n1,0.1,0,3.14159,0,0,0\n", "firing"),
    ],
)
def test_malformed_csv_is_a_clear_error(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=message):
        suites.load_csv(path)


def test_missing_csv():
    with pytest.raises(FileNotFoundError, match="suite file not found"):
        suites.load_csv("/nonexistent/suite.csv")
