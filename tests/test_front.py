"""The board's front: wins against the greedy shooter beside losses to the best response."""

from __future__ import annotations

import pandas as pd

from gs_marl.board import front


def _results(wins: dict) -> pd.DataFrame:
    rows = []
    for name, w in wins.items():
        for case in range(1, 81):
            rows.append((name, "canonical", case, "blue_win" if case <= w else "draw"))
    return pd.DataFrame(rows, columns=["submission", "track", "case", "outcome"])


def _exploit(rows) -> pd.DataFrame:
    cols = ["name", "side", "cases", "lost", "not_replayed", "lost_cases"]
    return pd.DataFrame([dict(zip(cols, r)) for r in rows], columns=cols)


VALUES = pd.DataFrame({"case": range(1, 81), "value": ["lost"] * 5 + ["safe"] * 73 + ["open"] * 2})


def test_the_front_ranks_measured_blues_and_splits_losses_by_game_value():
    results = _results({"strong": 80, "robust": 40, "weak": 30, "random": 1})
    exploit = _exploit(
        [
            ("strong", "blue", 80, 80, "", ""),
            ("robust", "blue", 80, 5, "", "1 2 3 4 5"),
            ("weak", "blue", 80, 60, "", ""),  # dominated by robust; which cases: not recorded
            ("random", "blue", 80, 1, "2 3 4", "1"),  # lines that did not replay
        ]
    )
    df = front.table(results, exploit, VALUES).set_index("submission")
    assert df.loc["strong", "front"] and df.loc["robust", "front"]
    assert not df.loc["weak", "front"]
    assert not df.loc["random", "measured"] and not df.loc["random", "front"]
    assert (df.loc["robust", "on_lost"], df.loc["robust", "on_safe"], df.loc["robust", "on_open"]) == (
        5,
        0,
        0,
    )
    assert (df.loc["strong", "on_lost"], df.loc["strong", "on_safe"], df.loc["strong", "on_open"]) == (
        5,
        73,
        2,
    )
    assert pd.isna(df.loc["weak", "on_safe"])
    text = front.markdown(front.table(results, exploit, VALUES), VALUES)
    assert "| random | 1 | not measured (1 replayed) |" in text
    assert "5 cases proven lost for every blue, 73 certified safe" in text


def test_the_front_figure_is_drawn_once_for_the_same_inputs(tmp_path):
    results = _results({"a": 80, "b": 10})
    exploit = _exploit([("a", "blue", 80, 80, "", ""), ("b", "blue", 80, 20, "", "")])
    df = front.table(results, exploit, None)
    path = front.figure(df, tmp_path / "front.png")
    first = path.read_bytes()
    assert front.figure(df, path).read_bytes() == first
