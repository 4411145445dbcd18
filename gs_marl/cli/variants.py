"""``gs-marl variants [--json]``: the registered variants (ids, what differs, purpose)."""

from __future__ import annotations

import argparse
import json

HELP = "list the registered variants (ids, what differs, purpose)"


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object per variant (id, name, version, purpose, "
        "overrides, config, config_hash) as a list",
    )


def run(args) -> int:
    from gs_marl.variants import describe, list_variants, table

    if args.json:
        print(json.dumps([describe(v) for v in list_variants()], indent=2))
    else:
        print(table())
    return 0
