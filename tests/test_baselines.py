"""The baselines' shared code has one source: each copy a submission ships is the same bytes."""

from __future__ import annotations

from pathlib import Path

import pytest

BASELINES = Path(__file__).resolve().parents[1] / "baselines"

#: copy -> its source. A trained run's copy is written from the source by ``write_submission``
#: (the trainers' ``write_trained_submission``: tests/test_dqn.py and tests/test_dqn_family.py
#: check the file it is given; a self-play snapshot's ``psro.write_snapshot``).
COPIES = {
    "dqn_family/model.py": "dqn/model.py",
    "dqn_paper/model.py": "dqn/model.py",
    "selfplay_blue/model.py": "dqn/model.py",
    "selfplay_red/model.py": "dqn/model.py",
}


@pytest.mark.parametrize("copy, source", sorted(COPIES.items()))
def test_a_shipped_copy_is_its_source(copy, source):
    assert (BASELINES / copy).read_bytes() == (BASELINES / source).read_bytes(), (
        f"baselines/{copy} differs from baselines/{source}: edit the source and copy it "
        "(a trained submission is written with the trainer's model.py)"
    )


def test_every_model_copy_is_listed():
    models = {p.relative_to(BASELINES).as_posix() for p in BASELINES.glob("*/model.py")}
    sources = set(COPIES.values()) | {"ppo/model.py"}
    assert models == set(COPIES) | sources
