"""``gs-marl certify``: build the safety certificate, check it, and write the game-value table.

gs-marl certify build [--out FILE] [--n-theta N] [--n-phi N] [--leaf M] [--red-split S]
gs-marl certify check [--cases 1-80] [--certificate FILE]
gs-marl certify table [--out leaderboard/game_values.csv]
gs-marl certify check-table [--cases 1-80] [--table leaderboard/game_values.csv]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict
from pathlib import Path

from gs_marl import suites
from gs_marl.certify import certificate as certmod
from gs_marl.certify.abstraction import Grid, build
from gs_marl.certify.check import CheckFailed, check
from gs_marl.certify.values import TableError, check_rows, read, table
from gs_marl.config import make_config

CERTIFICATE = Path("baselines") / "robust" / "certificate_reference.npz"


def _positive_int(name, low=1):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{name} must be at least {low}, got {v}")
        return v

    return parse


def _positive_float(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not v > 0 or v != v or v == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} must be a positive number, got {text}")
        return v

    return parse


def _cases(text):
    try:
        out = []
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            a, b = int(lo), int(hi or lo)
            if not 1 <= a <= b <= 80:
                raise ValueError
            out.extend(range(a, b + 1))
        return sorted(set(out))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--cases must be case numbers or ranges in 1..80 (e.g. 1-5,9), got {text!r}"
        ) from None


def configure_certify(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="compute the certificate (value iteration over steps left)")
    b.add_argument("--preset", default="reference", choices=["reference", "paper"])
    b.add_argument("--out", type=Path, default=CERTIFICATE, help=f"file written (default {CERTIFICATE})")
    b.add_argument(
        "--n-theta", type=_positive_int("--n-theta", 8), default=96, help="bearing cells (default 96)"
    )
    b.add_argument("--n-phi", type=_positive_int("--n-phi", 8), default=96, help="heading cells (default 96)")
    b.add_argument(
        "--leaf",
        type=_positive_float("--leaf"),
        default=0.002,
        help="finest distance piece, m (default 0.002)",
    )
    b.add_argument(
        "--depth", type=_positive_int("--depth"), default=14, help="levels of the distance tree (default 14)"
    )
    b.add_argument(
        "--red-split",
        type=_positive_int("--red-split"),
        default=1,
        help="pieces of red's turn per heading cell",
    )
    c = sub.add_parser("check", help="re-verify the certificate for canonical starts (independent checker)")
    c.add_argument("--preset", default="reference", choices=["reference", "paper"])
    c.add_argument("--certificate", type=Path, default=CERTIFICATE)
    c.add_argument("--cases", type=_cases, default=list(range(1, 81)), help="canonical cases (default 1-80)")
    t = sub.add_parser("table", help="write leaderboard/game_values.csv (runs the checker)")
    t.add_argument("--preset", default="reference", choices=["reference"])
    t.add_argument("--certificate", type=Path, default=CERTIFICATE)
    t.add_argument("--losses", type=Path, default=Path("leaderboard") / "unavoidable_losses.csv")
    t.add_argument("--out", type=Path, default=Path("leaderboard") / "game_values.csv")
    r = sub.add_parser(
        "check-table", help="re-verify a game-value table's safe rows against their certificates"
    )
    r.add_argument("--preset", default="reference", choices=["reference"])
    r.add_argument("--table", type=Path, default=Path("leaderboard") / "game_values.csv")
    r.add_argument("--cases", type=_cases, default=None, help="canonical cases (default: every safe row)")


def run_certify(args) -> int:

    config = make_config(args.preset)
    if args.action == "build":
        grid = Grid(
            n_theta=args.n_theta, n_phi=args.n_phi, leaf=args.leaf, depth=args.depth, red_split=args.red_split
        )
        t0 = time.perf_counter()

        def show(k, r, a):
            if k % 10 == 0:
                print(f"  {k} steps left: {time.perf_counter() - t0:.0f} s", flush=True)

        thr, acts = build(config, grid, progress=show)
        made = (
            f"gs-marl certify build --preset {args.preset} --n-theta {args.n_theta} --n-phi {args.n_phi} "
            f"--leaf {args.leaf} --depth {args.depth} --red-split {args.red_split}"
        )
        cert = certmod.make(thr, acts, config, asdict(grid), made)
        certmod.save(cert, args.out)
        print(
            f"wrote {args.out} ({args.out.stat().st_size:,} bytes, digest {cert.digest}) in {time.perf_counter() - t0:.0f} s"
        )
        return 0
    if args.action == "check":
        suite = suites.canonical()
        keep = suite["case"].isin(args.cases).to_numpy()
        try:
            cert = certmod.load(args.certificate)
            report = check(cert, config, suites.to_states(suite)[keep], [int(c) for c in suite["case"][keep]])
        except (certmod.CertificateError, CheckFailed) as e:
            print(f"refused: {e}")
            return 1
        safe = [c for c, v in report.safe.items() if v is True]
        print(
            f"{len(safe)} of {len(report.safe)} starts safe for {config.max_steps} steps against every red "
            f"({report.claims_verified:,} claims verified, {report.seconds:.1f} s)"
        )
        for c, v in report.safe.items():
            if v is not True:
                print(f"  case {c}: not certified: {v}")
        return 0
    if args.action == "table":
        df = table(config, args.certificate, args.losses)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(args.out, index=False)
        counts = df["value"].value_counts().to_dict()
        print(f"wrote {args.out}: " + ", ".join(f"{counts.get(v, 0)} {v}" for v in ("lost", "safe", "open")))
        return 0

    try:
        out = check_rows(read(args.table), config, args.cases)
    except (certmod.CertificateError, TableError) as e:
        print(f"refused: {e}")
        return 1
    print(f"{len(out)} safe rows of {args.table} re-verified")
    return 0
