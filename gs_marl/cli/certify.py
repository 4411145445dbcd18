"""``gs-marl certify``: the safety certificate, the game values and the loss proofs.

gs-marl certify build [--out FILE] [--n-theta N] [--n-phi N] [--leaf M] [--depth D] [--red-split S]
gs-marl certify check [--cases 1-80] [--certificate FILE]
gs-marl certify table [--out leaderboard/game_values.csv]
gs-marl certify check-table [--cases 1-80] [--table leaderboard/game_values.csv]
gs-marl certify losses [--max-depth N] [--node-limit N] [--red-turns K] [--cases 1-80]
gs-marl certify losses --check CASES|all [--proofs FILE]

The work is :mod:`gs_marl.certify.command`'s and :mod:`gs_marl.exploit.unavoidable`'s;
``losses`` was ``python -m gs_marl.exploit.unavoidable`` (which still runs it, deprecated).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gs_marl.cli.options import COUNT, POSITIVE_FLOAT, case_list, case_list_or_all, number

HELP = "safety certificate: build, check, the game-value table, and the loss proofs"


def configure(p: argparse.ArgumentParser) -> None:
    from gs_marl.certify.command import CERTIFICATE
    from gs_marl.certify.values import LOSSES
    from gs_marl.certify.values import TABLE as GAME_VALUES

    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    _configure_build(
        sub.add_parser("build", help="compute the certificate (value iteration over steps left)")
    )
    c = sub.add_parser("check", help="re-verify the certificate for canonical starts (independent checker)")
    c.add_argument("--preset", default="reference", choices=["reference", "paper"])
    c.add_argument("--certificate", type=Path, default=CERTIFICATE)
    c.add_argument(
        "--cases", type=case_list, default=list(range(1, 81)), help="canonical cases (default 1-80)"
    )
    t = sub.add_parser("table", help="write leaderboard/game_values.csv (runs the checker)")
    t.add_argument("--preset", default="reference", choices=["reference"])
    t.add_argument("--certificate", type=Path, default=CERTIFICATE)
    t.add_argument("--losses", type=Path, default=LOSSES)
    t.add_argument("--out", type=Path, default=GAME_VALUES)
    r = sub.add_parser(
        "check-table", help="re-verify a game-value table's safe rows against their certificates"
    )
    r.add_argument("--preset", default="reference", choices=["reference"])
    r.add_argument("--table", type=Path, default=GAME_VALUES)
    r.add_argument("--cases", type=case_list, default=None, help="canonical cases (default: every safe row)")
    _configure_losses(
        sub.add_parser(
            "losses",
            help="prove canonical cases lost for every blue (min-max, red answering blue's action), "
            "or check the saved proofs",
        )
    )


def _configure_build(b: argparse.ArgumentParser) -> None:
    from gs_marl.certify.command import CERTIFICATE

    b.add_argument("--preset", default="reference", choices=["reference", "paper"])
    b.add_argument("--out", type=Path, default=CERTIFICATE, help=f"file written (default {CERTIFICATE})")
    b.add_argument("--n-theta", type=number(int, 8), default=96, help="bearing cells (default 96)")
    b.add_argument("--n-phi", type=number(int, 8), default=96, help="heading cells (default 96)")
    b.add_argument(
        "--leaf", type=POSITIVE_FLOAT, default=0.002, help="finest distance piece, m (default 0.002)"
    )
    b.add_argument("--depth", type=COUNT, default=14, help="levels of the distance tree (default 14)")
    b.add_argument("--red-split", type=COUNT, default=1, help="pieces of red's turn per heading cell")


def _configure_losses(p: argparse.ArgumentParser) -> None:
    from gs_marl.exploit.unavoidable import PROOFS, TABLE

    p.add_argument("--max-depth", type=COUNT, default=30, help="deepest forced win searched (default 30)")
    p.add_argument(
        "--node-limit", type=COUNT, default=100_000_000, help="children stepped per case (default 1e8)"
    )
    p.add_argument(
        "--red-turns", type=COUNT, default=9, help="red's fixed turns, linspace(-R, R, K) (default 9)"
    )
    p.add_argument("--no-ordering", action="store_true", help="no value-table move ordering")
    p.add_argument("--cases", type=case_list, default="1-80", help="canonical cases (default 1-80)")
    p.add_argument("--preset", default="reference", choices=["reference", "paper"])
    p.add_argument("--out", type=Path, default=TABLE, help=f"CSV written (default {TABLE})")
    p.add_argument(
        "--proofs", type=Path, default=PROOFS, help=f"proof file written or checked (default {PROOFS})"
    )
    p.add_argument(
        "--check",
        metavar="CASES",
        type=case_list_or_all,
        help="check the saved proofs of these cases ('all': every one) and exit",
    )


def run(args: argparse.Namespace) -> int:
    runs = {
        "build": _run_build,
        "check": _run_check,
        "table": _run_table,
        "check-table": _run_check_table,
        "losses": _run_check_losses if args.check else _run_losses,
    }
    return runs[args.action](args)


def _run_build(args) -> int:
    from gs_marl.certify.abstraction import Grid
    from gs_marl.certify.command import build_certificate

    grid = Grid(
        n_theta=args.n_theta, n_phi=args.n_phi, leaf=args.leaf, depth=args.depth, red_split=args.red_split
    )
    t0 = time.perf_counter()

    def show(k, r, a):
        if k % 10 == 0:
            print(f"  {k} steps left: {time.perf_counter() - t0:.0f} s", flush=True)

    cert = build_certificate(args.preset, grid, args.out, progress=show)
    print(
        f"wrote {args.out} ({args.out.stat().st_size:,} bytes, digest {cert.digest}) in {time.perf_counter() - t0:.0f} s"
    )
    return 0


def _run_check(args) -> int:
    from gs_marl.certify.certificate import CertificateError
    from gs_marl.certify.command import check_certificate
    from gs_marl.config import make_config

    try:
        report = check_certificate(args.preset, args.certificate, args.cases)
    except CertificateError as e:  # CheckFailed is one
        print(f"refused: {e}")
        return 1
    safe = [c for c, v in report.safe.items() if v is True]
    print(
        f"{len(safe)} of {len(report.safe)} starts safe for {make_config(args.preset).max_steps} steps "
        f"against every red ({report.claims_verified:,} claims verified, {report.seconds:.1f} s)"
    )
    for c, v in report.safe.items():
        if v is not True:
            print(f"  case {c}: not certified: {v}")
    return 0


def _run_table(args) -> int:
    from gs_marl.certify.command import write_table

    df = write_table(args.preset, args.certificate, args.losses, args.out)
    counts = df["value"].value_counts().to_dict()
    print(f"wrote {args.out}: " + ", ".join(f"{counts.get(v, 0)} {v}" for v in ("lost", "safe", "open")))
    return 0


def _run_check_table(args) -> int:
    from gs_marl.certify.certificate import CertificateError
    from gs_marl.certify.command import check_table
    from gs_marl.certify.values import TableError

    try:
        out = check_table(args.preset, args.table, args.cases)
    except (CertificateError, TableError) as e:
        print(f"refused: {e}")
        return 1
    print(f"{len(out)} safe rows of {args.table} re-verified")
    return 0


def _run_check_losses(args) -> int:
    """``--check``: replay the saved proofs of the cases (all: every one the file claims)."""
    from gs_marl.config import make_config
    from gs_marl.exploit.unavoidable import ProofError, check_loss, proved_cases

    config = make_config(args.preset)
    todo = proved_cases(args.proofs) if args.check == "all" else args.check
    bad = 0
    for case in todo:
        t0 = time.perf_counter()
        try:
            r = check_loss(case, args.proofs, config)
        except ProofError as exc:
            print(f"REFUSED {exc}", flush=True)
            bad += 1
            continue
        how = (
            f"{r['entries']:,} entries, {r['leaves']:,} winning leaves replayed"
            if r["replayed"]
            else ("tree not stored: re-proved by the search")
        )
        print(
            f"case {case:2d}: lost within {r['depth']} steps, proof holds ({how}, {time.perf_counter() - t0:.2f} s)"
        )
    print(f"{len(todo) - bad} of {len(todo)} proofs hold")
    return 1 if bad else 0


def _run_losses(args) -> int:
    """The search over the cases, writing the table and the proofs."""
    from gs_marl.config import make_config
    from gs_marl.exploit.unavoidable import LOST, prove

    t0 = time.perf_counter()

    def show(v) -> None:
        print(f"case {v.case:2d}: {v.status} {v.depth} ({v.nodes:,} nodes, {v.seconds:.1f} s)", flush=True)

    df = prove(
        make_config(args.preset),
        args.out,
        args.proofs,
        max_depth=args.max_depth,
        red_turns=args.red_turns,
        node_limit=args.node_limit,
        cases=set(args.cases),
        ordering=not args.no_ordering,
        progress=show,
    )
    lost = df[df["status"] == LOST]
    print(
        f"{len(lost)} of {len(df)} proven lost; {time.perf_counter() - t0:.0f} s; wrote {args.out}, {args.proofs}"
    )
    return 0
