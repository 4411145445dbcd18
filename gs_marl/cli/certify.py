"""``gs-marl certify build|check|table|check-table``: the safety certificate and the game values
(:mod:`gs_marl.certify`)."""

from __future__ import annotations

import argparse

HELP = "safety certificate: build, check, and the game-value table"


def configure(p: argparse.ArgumentParser) -> None:
    from gs_marl.certify.command import configure_certify

    configure_certify(p)


def run(args: argparse.Namespace) -> int:
    from gs_marl.certify.command import run_certify

    return run_certify(args)
