"""Options are checked where argparse parses them (issue 30, item 4): every command's numeric
option refuses a negative, a zero (where zero means nothing) and a non-number with exit status
2 and a message naming the option and the value; paths that must exist and names with close
matches (variants, tracks, fields, presets, baselines) say so before anything runs."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from gs_marl import cli

ROOT = Path(__file__).resolve().parents[1]

#: every numeric option of every command (the command's words, the option) -> whether 0 is a
#: valid value; a new numeric option must be added here, deliberately
NUMERIC = {
    ("evaluate", "--call-limit"): False,
    ("evaluate", "--episode-limit"): False,
    ("evaluate", "--memory-limit"): False,
    ("submit", "--call-limit"): False,
    ("submit", "--episode-limit"): False,
    ("submit", "--memory-limit"): False,
    ("show", "--case"): False,
    ("show", "--call-limit"): False,
    ("show", "--episode-limit"): False,
    ("show", "--memory-limit"): False,
    ("sweep", "--retries"): True,  # no retry after the first attempt
    ("sweep", "--workers"): False,
    ("report", "--reps"): False,
    ("report", "--seed"): True,
    ("exploit", "--max-states"): False,
    ("exploit", "--red-turns"): False,
    ("exploit", "--max-depth"): False,
    ("crossplay", "--cases"): False,
    ("crossplay", "--bootstrap"): False,
    ("crossplay", "--prior-sd"): False,
    ("crossplay", "--seed"): True,
    ("crossplay", "--workers"): False,
    ("selfplay", "--seed"): True,
    ("selfplay", "--iterations"): False,
    ("selfplay", "--budget-minutes"): True,  # 0: no budget
    ("certify build", "--n-theta"): False,
    ("certify build", "--n-phi"): False,
    ("certify build", "--leaf"): False,
    ("certify build", "--depth"): False,
    ("certify build", "--red-split"): False,
    ("certify losses", "--max-depth"): False,
    ("certify losses", "--node-limit"): False,
    ("certify losses", "--red-turns"): False,
}
#: options holding a list of integers, checked the same way
LISTS = {
    ("sweep", "--seeds"): True,
    ("exploit", "--cases"): False,
    ("certify check", "--cases"): False,
    ("certify check-table", "--cases"): False,
    ("certify losses", "--cases"): False,
    ("certify losses", "--check"): False,
}


def parsers(parser: argparse.ArgumentParser, words=()):
    """(command words, parser) for the parser and every subcommand below it."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, (*words, name))
    if words:
        yield " ".join(words), parser


def numeric_options() -> set[tuple[str, str]]:
    """Every option whose type turns "1000" into a number: what the table must hold."""
    found = set()
    for words, parser in parsers(cli.parser()):
        for action in parser._actions:
            if not action.option_strings or action.nargs == 0 or action.type is None:
                continue
            try:
                value = action.type("1000")
            except (argparse.ArgumentTypeError, ValueError, TypeError):
                continue
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                found.add((words, action.option_strings[0]))
    return found


def parse_error(capsys, argv: list[str]) -> str | None:
    """The parser's message for ``argv`` (exit status 2), or None where it parsed (the
    command itself does not run)."""
    command = argv[0]
    try:
        cli.parser(command).parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return capsys.readouterr().err
    return None


def test_the_table_names_every_numeric_option():
    assert numeric_options() == set(NUMERIC)


@pytest.mark.parametrize("value", ["-1", "0", "abc"])
@pytest.mark.parametrize("where", sorted({**NUMERIC, **LISTS}), ids=" ".join)
def test_a_negative_a_zero_and_a_non_number_are_refused_naming_the_option(capsys, where, value):
    words, option = where
    zero_ok = {**NUMERIC, **LISTS}[where]
    message = parse_error(capsys, [*words.split(), f"{option}={value}"])
    if value == "0" and zero_ok:  # parsed (what may fail is a required argument left out)
        assert message is None or f"argument {option}" not in message, message
        return
    assert message is not None, f"{words} {option}={value} was accepted"
    assert f"argument {option}" in message and value in message, message


#: the numeric options of each trainer `gs-marl train NAME` runs -> whether 0 is valid
TRAINER_NUMERIC = {
    "--seed": True,
    "--steps": False,
    "--budget-seconds": False,
    "--iterations": False,
    "--budget-minutes": True,
}


@pytest.mark.parametrize("name", ["dqn", "ppo", "dqn_family", "selfplay"])
def test_every_trainers_numeric_options_are_checked(capsys, name):
    from gs_marl import training
    from gs_marl.cli.train import trainer_parser

    parser = trainer_parser(name, training.load_trainer(name, ROOT / "baselines"))
    numeric = set()
    for action in parser._actions:
        try:
            value = action.type("1000") if action.option_strings and action.type else None
        except (argparse.ArgumentTypeError, ValueError, TypeError):
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            numeric.add(action.option_strings[0])
    assert numeric and numeric <= set(TRAINER_NUMERIC)
    for option in sorted(numeric):
        for value in ("-1", "0", "abc"):
            if value == "0" and TRAINER_NUMERIC[option]:
                parser.parse_args([f"{option}={value}"])  # zero is valid here
                continue
            with pytest.raises(SystemExit):
                parser.parse_args([f"{option}={value}"])
            assert f"argument {option}" in capsys.readouterr().err


def test_train_dqn_with_negative_steps_is_refused_before_training(capsys):
    assert cli.main(["train", "dqn", "--steps", "-5", "--baselines-dir", str(ROOT / "baselines")]) == 2
    assert "argument --steps: expected an integer >= 1, got '-5'" in capsys.readouterr().err


def test_call_limit_minus_one_names_the_option_and_the_value(capsys):
    message = parse_error(capsys, ["evaluate", "baselines/pure_pursuit", "--call-limit", "-1"])
    assert "argument --call-limit: expected a number > 0, got '-1'" in message


def test_sweep_seeds_and_workers_are_refused_when_parsed(capsys):
    assert "argument --seeds: bad seed -3" in parse_error(capsys, ["sweep", "out", "--seeds=-3"])
    assert "argument --workers: expected an integer >= 1, got '0'" in parse_error(
        capsys, ["sweep", "out", "--workers", "0"]
    )


def test_submit_of_a_missing_path_says_it_does_not_exist_before_asking_for_a_name(capsys):
    message = parse_error(capsys, ["submit", "/no/such/path"]).splitlines()[-1]
    assert message.startswith("gs-marl submit: error: argument SPEC: '/no/such/path' does not exist")
    assert "--name" not in message


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["evaluate", "x", "--variant", "fast_red"], "did you mean fast-red?"),
        (["evaluate", "x", "--track", "canonicl"], "did you mean canonical?"),
        (["submit", "x", "--tracks", "canonical", "fair-100"], "did you mean fair-1000?"),
        (["evaluate", "x", "--set", "red_sped=0.12"], "did you mean red_speed"),
        (["evaluate", "x", "--preset", "papr"], "did you mean paper?"),
        (["exploit", "x", "--preset", "reference:max_step=50"], "did you mean max_steps"),
        (["sweep", "out", "--variants", "reference,agile_red"], "did you mean agile-red?"),
    ],
)
def test_a_misspelled_name_gets_the_close_match(capsys, argv, expected):
    message = parse_error(capsys, argv)
    assert message is not None and expected in message, message


def test_a_misspelled_baseline_gets_the_close_match(capsys):
    assert cli.main(["train", "dqnn"]) == 2
    assert "did you mean dqn?" in capsys.readouterr().err
