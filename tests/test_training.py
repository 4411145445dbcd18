"""What trainers share (gs_marl.training): files loaded by path without sys.path, the common
options as a plain dataclass, the one --set grammar."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

from gs_marl import training
from gs_marl.cli.train import add_common_arguments, common_options

ROOT = Path(__file__).resolve().parents[1]


def test_a_file_loads_once_by_its_path_and_touches_no_sys_path(tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "shared.py").write_text(f"WHERE = {folder!r}\n")
    before = list(sys.path)
    a = training.load_module(tmp_path / "a" / "shared.py")
    assert training.load_module(tmp_path / "a" / ".." / "a" / "shared.py") is a  # one module per file
    b = training.load_module(tmp_path / "b" / "shared.py")
    assert (a.WHERE, b.WHERE) == ("a", "b") and a.__name__ != b.__name__
    assert sys.modules[a.__name__] is a and sys.path == before
    (tmp_path / "a" / "broken.py").write_text("raise RuntimeError('no')\n")
    with pytest.raises(RuntimeError):
        training.load_module(tmp_path / "a" / "broken.py")
    assert not [m for m in sys.modules if m.startswith("_gs_marl_trainer_a_broken_")]


def test_the_trainers_load_their_shared_code_as_one_module():
    dqn = training.load_module(ROOT / "baselines" / "dqn" / "dqn.py")
    family = training.load_module(ROOT / "baselines" / "dqn_family" / "dqn_family.py")
    psro = training.load_module(ROOT / "baselines" / "selfplay" / "psro.py")
    assert family.dqn is dqn and psro.dqn is dqn
    assert issubclass(family.FamilyArgs, dqn.Args)
    for path in ROOT.glob("baselines/*/*.py"):
        assert "sys.path" not in path.read_text(), f"{path} edits sys.path"


def test_common_options_are_a_plain_dataclass_and_give_the_overrides():
    parser = argparse.ArgumentParser()
    add_common_arguments(parser, default_out="runs/x")
    parser.add_argument("--set", action="append", default=[])
    ns = parser.parse_args(["--seed", "3", "--steps", "100", "--set", "gamma=0.8", "--set", "hidden=8,8"])
    options = common_options(ns)
    assert options == training.CommonOptions(
        seed=3, out="runs/x", steps=100, sets=("gamma=0.8", "hidden=8,8")
    )
    dqn = training.load_module(ROOT / "baselines" / "dqn" / "dqn.py")
    assert options.overrides(dqn.Args) == {
        "seed": 3,
        "preset": "reference",
        "total_steps": 100,
        "gamma": 0.8,
        "hidden": (8, 8),
    }
    with pytest.raises(ValueError, match="--set 'gama=1'.*did you mean gamma"):
        training.CommonOptions(sets=("gama=1",)).overrides(dqn.Args)
    with pytest.raises(AttributeError):
        options.seed = 4  # frozen


def test_selection_keeps_the_first_best_and_saves_its_copy():
    saved = []
    network = {"w": 0}
    selection = training.Selection(network, save=lambda kept, row: saved.append((dict(kept), row["steps"])))
    assert selection.best == {} and selection.network == network and selection.network is not network
    rows = [{"steps": s} for s in (1, 2, 3, 4)]
    for row, key, w in zip(rows, [(0.5,), (0.7,), (0.7,), (0.6,)], [1, 2, 3, 4]):
        network["w"] = w
        selection.consider(row, key, network)
    assert [r["selected"] for r in rows] == [True, True, False, False]
    assert selection.best == {"steps": 2, "selected": True} and selection.network == {"w": 2}
    assert saved == [({"w": 1}, 1), ({"w": 2}, 2)]
