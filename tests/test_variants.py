"""The variant family (gs_marl.variants): ids, versions, registration with Gymnasium and
PettingZoo, reproducibility by id, fair suites under a variant's rules, and the command
line's --variant / --set (docs/environments.md, "Variants")."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pandas as pd
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import gs_marl
from gs_marl import kernel, suites, variants
from gs_marl.cli import main
from gs_marl.config import make_config
from gs_marl.policies import GreedyShooter, RandomPolicy
from gs_marl.rollout import play
from gs_marl.scoring.tracks import FAIR_SEED, FAIR_SIZE, get_track, with_config
from gs_marl.variants import RetiredVariantError, Variant, VariantRegistry

VARIANTS = gs_marl.list_variants()
IDS = [v.id for v in VARIANTS]

#: Each variant's config_hash(), recorded when its version was registered.
PINNED_HASHES = {
    "gs_marl/GreedyShooter-v0": "9058171f3d6bcd3e",
    "gs_marl/GreedyShooter-Paper-v0": "e6460c327c924da9",
    "gs_marl/GreedyShooter-RedSpeed0.12-v0": "dd5c44f1041ca603",
    "gs_marl/GreedyShooter-RedTurn22.5deg-v0": "a6396589769a1228",
    "gs_marl/GreedyShooter-HalfAngle15deg-v0": "1d66272eb83b2d8e",
    "gs_marl/GreedyShooter-Range0.35-v0": "e9f3da43a3f4a560",
    "gs_marl/GreedyShooter-Horizon40-v0": "87ffb74d983b2f01",
    "gs_marl/GreedyShooter-RedActionsBlue-TiesDraw-v0": "6ebc40fd404f9f3d",
    "gs_marl/GreedyShooter-RedActionsDiscrete-v0": "c89a75da7ae7b7b0",
    "gs_marl/GreedyShooter-NoisePosition0.02-NoiseHeading1deg-v0": "ee30556af112c28f",
}
#: The fair-1000 track's suite_hash in leaderboard/results.csv.
FAIR_1000_SUITE_HASH = "9b2faeab5c759d1d"


# --------------------------------------------------------------------------- the family
def test_the_family_has_its_members():
    names = [v.name for v in VARIANTS]
    assert names[:7] == [
        "reference",
        "paper",
        "fast-red",
        "agile-red",
        "wide-sector",
        "long-range",
        "short-horizon",
    ]
    assert len(set(IDS)) == len(IDS)
    assert gs_marl.get_variant("reference").id == gs_marl.GYMNASIUM_ID == "gs_marl/GreedyShooter-v0"
    assert gs_marl.get_variant("fast-red").id == "gs_marl/GreedyShooter-RedSpeed0.12-v0"
    assert gs_marl.get_variant("short-horizon").id == "gs_marl/GreedyShooter-Horizon40-v0"


@pytest.mark.parametrize("variant", VARIANTS, ids=[v.name for v in VARIANTS])
def test_every_id_encodes_the_fields_that_differ(variant):
    config = variant.config()
    preset, fields, version = variants.parse_id(variant.id)
    assert (preset, version) == (variant.preset, variant.version)
    differ = variants.differing_fields(config, variant.preset)
    assert set(fields) == set(differ), f"{variant.id} does not encode exactly {sorted(differ)}"
    for name, value in differ.items():
        if isinstance(value, str):
            assert fields[name] == value
        else:
            np.testing.assert_allclose(fields[name], value, rtol=1e-5, err_msg=name)
    # the id, read back, is the variant's configuration (to the id's six digits)
    rebuilt = make_config(preset, **fields)
    for f in dataclasses.fields(config):
        want, got = getattr(config, f.name), getattr(rebuilt, f.name)
        if f.name == "name":
            continue
        if isinstance(want, str):
            assert got == want, f.name
        else:
            np.testing.assert_allclose(got, want, rtol=1e-5, err_msg=f.name)


@pytest.mark.parametrize("variant", VARIANTS, ids=[v.name for v in VARIANTS])
def test_config_hash_is_pinned(variant):
    got = variant.config().config_hash()
    assert variant.id in PINNED_HASHES, (
        f"{variant.id} has no recorded config_hash: add {variant.id!r}: {got!r} to PINNED_HASHES"
    )
    assert got == PINNED_HASHES[variant.id], (
        f"variant {variant.name}'s configuration changed (config_hash {PINNED_HASHES[variant.id]} "
        f"-> {got}) without a new version: bump its version, register it with "
        f"supersedes={variant.id!r}, record the new id's hash here and note it in CHANGELOG.md"
    )


@pytest.mark.parametrize("variant", VARIANTS, ids=[v.name for v in VARIANTS])
def test_config_is_frozen_validated_and_named(variant):
    config = variant.config()
    assert config.name == variant.name
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.red_speed = 1.0
    assert variant.purpose and "\n" not in variant.purpose
    assert variant.description


@pytest.mark.parametrize("variant", VARIANTS, ids=[v.name for v in VARIANTS])
def test_every_variant_is_a_playable_engagement(variant):
    config = variant.config()
    canonical = suites.canonical()
    bf, rf = kernel.can_fire(suites.to_states(canonical), config)
    assert not np.any(bf | rf), "a canonical start is a firing start under this variant"
    fair = suites.fair(200, 11, config=config)
    bf, rf = kernel.can_fire(suites.to_states(fair), config)
    assert len(fair) == 200 and not np.any(bf | rf)
    rollout = play(fair, RandomPolicy("blue", seed=0), config)
    outcomes = np.bincount(rollout.outcome, minlength=4)
    assert outcomes[int(gs_marl.Outcome.RED_WIN)] >= 100  # the greedy shooter wins most
    assert outcomes[int(gs_marl.Outcome.BLUE_WIN)] < 100


def test_get_variant_by_id_or_name_and_unknown_lists_the_known():
    v = gs_marl.get_variant("long-range")
    assert gs_marl.get_variant(v.id) is v
    with pytest.raises(ValueError, match=r"unknown variant 'fastred'.*fast-red \(gs_marl/"):
        gs_marl.get_variant("fastred")


def test_variant_fields_are_checked():
    with pytest.raises(ValueError, match="lower-case"):
        Variant("Fast Red", 0, "x")
    with pytest.raises(ValueError, match="version"):
        Variant("x", -1, "x")
    with pytest.raises(ValueError, match="one non-empty line"):
        Variant("x", 0, "two\nlines")
    with pytest.raises(ValueError, match="preset"):
        Variant("x", 0, "x", preset="papers")
    with pytest.raises(ValueError, match="red_speed must be positive, got -0.1"):
        VariantRegistry(register_envs=False).register(Variant("x", 0, "x", overrides={"red_speed": -0.1}))


# --------------------------------------------------------------------------- registry and versions
def test_a_second_variant_under_a_registered_name_or_id_is_refused():
    reg = VariantRegistry(register_envs=False)
    reg.register(Variant("quick", 0, "q", overrides={"red_speed": 0.12}))
    with pytest.raises(ValueError, match="named 'quick' is already registered.*supersedes"):
        reg.register(Variant("quick", 0, "q", overrides={"red_speed": 0.13}))
    with pytest.raises(ValueError, match="RedSpeed0.12-v0 is already registered"):
        reg.register(Variant("speedy", 0, "q", overrides={"red_speed": 0.12}))
    with pytest.raises(ValueError, match="version must be above 0"):
        reg.register(Variant("quick", 0, "q", overrides={"red_speed": 0.13}), supersedes="quick")
    with pytest.raises(ValueError, match="not a current variant"):
        reg.register(Variant("quick", 1, "q"), supersedes="gs_marl/GreedyShooter-Nothing-v0")


@pytest.fixture
def throwaway_registry():
    """A registry in its own namespace, registered with Gymnasium and PettingZoo, removed after."""
    reg = VariantRegistry(namespace="gs_marl_test", register_envs=True)
    yield reg
    for registry in (gym.registry, pettingzoo.parallel_registry, pettingzoo.aec_registry):
        for key in [k for k in registry if k.startswith("gs_marl_test/")]:
            del registry[key]


def test_superseding_retires_the_old_id_with_a_message_naming_the_new(throwaway_registry):
    reg = throwaway_registry
    old_id = reg.register(Variant("quick", 0, "q", overrides={"red_speed": 0.12}))
    assert gym.make(old_id).unwrapped.config.red_speed == 0.12
    new_id = reg.register(
        Variant("quick", 1, "q", overrides={"red_speed": 0.12, "max_steps": 60}), supersedes=old_id
    )
    assert new_id == "gs_marl_test/GreedyShooter-RedSpeed0.12-Horizon60-v1"
    assert reg.get("quick").version == 1
    assert reg.retired() == {old_id: new_id}
    assert [reg.id_of(v) for v in reg.list()] == [new_id]
    message = f"{old_id} is retired: use {new_id}"
    with pytest.raises(RetiredVariantError, match=message):
        reg.get(old_id)
    with pytest.raises(RetiredVariantError, match=message):
        gym.make(old_id)
    with pytest.raises(RetiredVariantError, match=message):
        pettingzoo.make("parallel", old_id)
    with pytest.raises(RetiredVariantError, match=message):
        pettingzoo.make("aec", old_id)
    assert gym.make(new_id).unwrapped.config.max_steps == 60
    assert pettingzoo.make("parallel", new_id).config.config_hash() == reg.get(new_id).config().config_hash()
    with pytest.raises(ValueError, match="already registered"):
        reg.register(Variant("other", 0, "q", overrides={"red_speed": 0.12}))  # the retired id


def test_superseding_can_keep_the_old_id_on_its_old_config(throwaway_registry):
    reg = throwaway_registry
    old_id = reg.register(Variant("slow", 0, "s", overrides={"red_speed": 0.08}))
    new_id = reg.register(
        Variant("slow", 1, "s", overrides={"red_speed": 0.08, "max_steps": 80}),
        supersedes="slow",
        keep_superseded=True,
    )
    assert reg.superseded() == {old_id: new_id} and reg.retired() == {}
    assert reg.get(old_id).version == 0 and reg.get("slow").version == 1
    assert gym.make(old_id).unwrapped.config.max_steps == 100
    assert pettingzoo.make("parallel", old_id).config.max_steps == 100
    assert [v.version for v in reg.list(include_superseded=True)] == [0, 1]
    assert [v.version for v in reg.list()] == [1]


def test_without_a_pettingzoo_registry_only_gymnasium_is_registered(throwaway_registry, monkeypatch):
    monkeypatch.delattr(pettingzoo, "register")  # PettingZoo before 1.27 has no registry
    env_id = throwaway_registry.register(Variant("old-zoo", 0, "o", overrides={"max_steps": 70}))
    assert gym.make(env_id).unwrapped.config.max_steps == 70
    assert env_id not in pettingzoo.parallel_registry and env_id not in pettingzoo.aec_registry


# --------------------------------------------------------------------------- making envs by id
@pytest.mark.parametrize("env_id", IDS)
def test_every_id_makes_its_config_in_every_registry(env_id):
    want = gs_marl.get_variant(env_id).config().config_hash()
    assert gym.make(env_id).unwrapped.config.config_hash() == want
    assert pettingzoo.make("parallel", env_id).config.config_hash() == want
    assert pettingzoo.make("aec", env_id).unwrapped.config.config_hash() == want
    vec = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")
    assert vec.config.config_hash() == want
    vec.close()


@pytest.mark.parametrize("env_id", IDS)
def test_every_id_passes_the_api_checks(env_id):
    parallel_api_test(pettingzoo.make("parallel", env_id), num_cycles=100)
    api_test(parallel_to_aec(pettingzoo.make("parallel", env_id)), num_cycles=100)
    check_env(gym.make(env_id).unwrapped)


def test_overrides_on_top_of_an_id_and_bad_ones_name_field_and_value():
    env = gym.make("gs_marl/GreedyShooter-RedSpeed0.12-v0", max_steps=30)
    assert (env.unwrapped.config.red_speed, env.unwrapped.config.max_steps) == (0.12, 30)
    for make in (
        lambda **kw: gym.make("gs_marl/GreedyShooter-Range0.35-v0", **kw),
        lambda **kw: pettingzoo.make("parallel", "gs_marl/GreedyShooter-Range0.35-v0", **kw),
    ):
        with pytest.raises(ValueError, match=r"red_speed must be positive, got -1\.0"):
            make(red_speed=-1)
        with pytest.raises(ValueError, match=r"targeting_half_angle must be in \(0, pi\], got 4\.0"):
            make(targeting_half_angle=4.0)
        with pytest.raises(ValueError, match="unknown configuration field 'red_sped'"):
            make(red_sped=0.1)


def test_an_unknown_id_is_an_error():
    with pytest.raises(gym.error.Error, match="GreedyShooter-RedSped0.12"):
        gym.make("gs_marl/GreedyShooter-RedSped0.12-v0")
    with pytest.raises(Exception, match="GreedyShooter-RedSped0.12"):
        pettingzoo.make("parallel", "gs_marl/GreedyShooter-RedSped0.12-v0")


# --------------------------------------------------------------------------- reproducible by id
RECORD = """
import json, sys
import numpy as np
import gymnasium as gym, pettingzoo
import gs_marl

def record(env_id, steps=25):
    env = gym.make(env_id)
    obs, info = env.reset(seed=5)
    rng = np.random.default_rng(1)
    gym_log = [obs.tolist(), info]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(int(rng.integers(10)))
        gym_log.append([obs.tolist(), float(reward), bool(term), bool(trunc), info])
        if term or trunc:
            break
    par = pettingzoo.make("parallel", env_id)
    obs, infos = par.reset(seed=5)
    rng = np.random.default_rng(2)
    for agent in par.possible_agents:
        par.action_space(agent).seed(3)
    pz_log = [{a: o.tolist() for a, o in obs.items()}, infos]
    for _ in range(steps):
        if not par.agents:
            break
        acts = {a: par.action_space(a).sample() for a in par.agents}
        obs, rew, term, trunc, infos = par.step(acts)
        pz_log.append([{a: o.tolist() for a, o in obs.items()}, {a: float(r) for a, r in rew.items()},
                       term, trunc, infos, par.state().tolist()])
    return json.loads(json.dumps([gym_log, pz_log], default=int))
"""


def test_same_id_and_seed_give_the_same_games_across_processes():
    code = RECORD + "\nprint(json.dumps({i: record(i) for i in sys.argv[1:]}, default=int))\n"
    out = subprocess.run(
        [sys.executable, "-c", code, *IDS], capture_output=True, text=True, check=True, timeout=300
    )
    there = json.loads(out.stdout)
    scope: dict = {}
    exec(RECORD, scope)  # noqa: S102 - the same recorder, in this process
    for env_id in IDS:
        here = scope["record"](env_id)
        assert here == there[env_id], f"{env_id}: the game differs between processes"
        assert len(here[0]) > 2 and len(here[1]) > 2


# --------------------------------------------------------------------------- suites and rollout
def test_fair_for_the_reference_is_unchanged():
    reference = suites.fair(FAIR_SIZE, FAIR_SEED)
    assert suites.suite_hash(reference) == FAIR_1000_SUITE_HASH
    explicit = suites.fair(FAIR_SIZE, FAIR_SEED, config=gs_marl.get_variant("reference").config())
    pd.testing.assert_frame_equal(explicit, reference)


def test_fair_draws_with_the_variants_rules():
    wide = make_config("reference", targeting_range=0.7, targeting_half_angle=math.pi / 4)
    suite = suites.fair(300, 4, config=wide)
    bf, rf = kernel.can_fire(suites.to_states(suite), wide)
    assert len(suite) == 300 and not np.any(bf | rf)
    bf, rf = kernel.can_fire(suites.to_states(suites.fair(300, 4)), wide)
    assert np.any(bf | rf)  # the reference's draw has starts that fire under these rules
    long_range = gs_marl.get_variant("long-range").config()  # no draw can fire within 0.35 m
    pd.testing.assert_frame_equal(suites.fair(300, 4, config=long_range), suites.fair(300, 4))


def test_play_takes_a_suite_table():
    config = make_config("reference")
    suite = suites.canonical()
    from_table = play(suite, GreedyShooter("blue", config=config), config)
    from_states = play(suites.to_states(suite), GreedyShooter("blue", config=config), config)
    np.testing.assert_array_equal(from_table.outcome, from_states.outcome)
    np.testing.assert_array_equal(from_table.final_state, from_states.final_state)
    with pytest.raises(ValueError, match="missing column 'case'"):
        play(suite.drop(columns="case"), GreedyShooter("blue", config=config), config)


# --------------------------------------------------------------------------- tracks and the command line
def test_a_track_under_a_variant():
    track = with_config(get_track("canonical"), variant="fast-red", overrides={"max_steps": 50})
    assert track.name == "canonical@fast-red+max_steps=50"
    cfg = track.config()
    assert (cfg.red_speed, cfg.max_steps) == (0.12, 50)
    assert dataclasses.replace(track) == type(track)(**dataclasses.asdict(track))  # sandbox trip
    assert with_config(get_track("fair-1000")) is get_track("fair-1000")
    with pytest.raises(ValueError, match="give one"):
        with_config(get_track("canonical"), variant="fast-red", preset="paper")


def test_variants_command_table_and_json(capsys):
    assert main(["variants"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].split() == ["name", "id", "differs", "from", "reference", "purpose"]
    # the names (fast-red, ...) beside the ids, as the README says (issue 30, item 5)
    assert [line.split()[:2] for line in lines[1:]] == [[v.name, v.id] for v in VARIANTS]
    assert "red_speed=0.12" in out and "red_turn_limit=pi/8" in out
    assert main(["variants", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["id"] for d in data] == IDS
    first = {d["name"]: d for d in data}["fast-red"]
    assert set(first) >= {"id", "name", "version", "purpose", "overrides", "config", "config_hash"}
    assert first["overrides"] == {"red_speed": 0.12}
    assert first["config_hash"] == PINNED_HASHES[first["id"]]
    assert first["config"]["red_speed"] == 0.12 and first["config"]["name"] == "fast-red"


def _evaluate_json(capsys, *args):
    code = main(["evaluate", "baselines/pure_pursuit", "--no-sandbox", "--json", *args])
    captured = capsys.readouterr()
    return code, (json.loads(captured.out) if code == 0 else captured.err)


def test_evaluate_on_a_variant_and_with_set(capsys):
    code, out = _evaluate_json(capsys, "--variant", "short-horizon")
    assert code == 0 and out["track"] == "canonical@short-horizon"
    assert out["stamps"]["config_hash"] == PINNED_HASHES["gs_marl/GreedyShooter-Horizon40-v0"]
    assert max(c["steps"] for c in out["cases"]) <= 40
    code, same = _evaluate_json(capsys, "--set", "max_steps=40")
    assert code == 0 and same["stamps"]["config_hash"] == out["stamps"]["config_hash"]
    assert [c["outcome"] for c in same["cases"]] == [c["outcome"] for c in out["cases"]]
    code, out = _evaluate_json(capsys, "--preset", "paper", "--set", "red_turn_limit=pi/8")
    assert code == 0 and out["track"].startswith("canonical@paper+red_turn_limit=")
    assert out["stamps"]["config_hash"] == make_config("paper", red_turn_limit=math.pi / 8).config_hash()
    code, colon = _evaluate_json(capsys, "--preset", "paper:red_turn_limit=pi/8")
    assert code == 0 and colon["stamps"] == out["stamps"]


def test_evaluate_preset_is_not_ignored_on_a_track(capsys):
    code, out = _evaluate_json(capsys, "--preset", "paper")
    assert code == 0
    assert out["stamps"]["config_hash"] == make_config("paper").config_hash()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "red_speed=-1"], "red_speed must be positive, got -1.0"),
        (["--set", "red_sped=0.1"], "unknown configuration field 'red_sped'"),
        (["--set", "red_speed"], "--set takes FIELD=VALUE"),
        (["--set", "max_steps=40", "--set", "max_steps=50"], "--set max_steps given twice"),
        (["--variant", "nope"], "unknown variant 'nope' (known: reference"),
        (["--preset", "papers"], "unknown preset 'papers' (did you mean paper?)"),
        (["--preset", "paper:max_steps=40", "--set", "max_steps=50"], "max_steps is set both"),
        (["--memory-limit", "100"], "--memory-limit has no effect with --no-sandbox"),
    ],
)
def test_evaluate_refuses_bad_or_idle_options(capsys, args, message):
    code, err = _evaluate_json(capsys, *args)
    assert code == 2 and message in err


def test_variant_and_preset_together_are_refused(capsys):
    assert main(["evaluate", "baselines/pure_pursuit", "--variant", "fast-red", "--preset", "paper"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_show_and_submit_take_a_variant(tmp_path, capsys):
    out = tmp_path / "case.png"
    assert (
        main(
            [
                "show",
                "baselines/pure_pursuit",
                "--case",
                "3",
                "--variant",
                "fast-red",
                "--no-sandbox",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert out.stat().st_size > 0
    board_dir = tmp_path / "board"
    board_dir.mkdir()
    assert (
        main(
            [
                "submit",
                "baselines/pure_pursuit",
                "--board-dir",
                str(board_dir),
                "--quiet",
                "--no-figures",
                "--no-sandbox",
                "--tracks",
                "canonical",
                "--variant",
                "wide-sector",
                "--set",
                "max_steps=60",
            ]
        )
        == 0
    )
    results = pd.read_csv(board_dir / "results.csv")
    assert set(results["track"]) == {"canonical@wide-sector+max_steps=60"}
    assert (
        main(
            [
                "submit",
                "baselines/pure_pursuit",
                "--board-dir",
                str(board_dir),
                "--quiet",
                "--no-figures",
                "--no-sandbox",
                "--tracks",
                "canonical",
                "paper",
                "--variant",
                "long-range",
            ]
        )
        == 0
    )
    assert "note: paper@long-range plays the games of canonical@long-range" in capsys.readouterr().err
    tracks = set(pd.read_csv(board_dir / "results.csv")["track"])
    assert "canonical@long-range" in tracks and "paper@long-range" not in tracks
    assert set(results["config_hash"]) == {
        make_config("reference", targeting_half_angle=math.pi / 12, max_steps=60).config_hash()
    }
