"""The sandbox's cost per submission, isolated and not, measured in one run.

Two tables, medians of ``--repeats`` runs on the canonical track:

1. in this process (gs_marl imported once): ``check_and_score`` (no sandbox) against
   ``sandbox.run`` with Landlock isolation and with detection only (``isolation="off"``);
2. end to end, as a user runs it: ``gs-marl evaluate SPEC`` against
   ``gs-marl evaluate SPEC --no-sandbox`` (a fresh interpreter each, the board guarded in
   both); the difference is what the sandbox adds to the command.

    python benchmarks/sandbox.py [--repeats 3] [SPEC ...]    # default: three baselines
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SPECS = ("baselines/pure_pursuit", "baselines/value_iteration", "baselines/dqn")


def _median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        ok = fn()
        times.append(time.perf_counter() - start)
        if not ok:
            raise SystemExit(f"a run failed: {fn}")
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("specs", nargs="*", default=list(DEFAULT_SPECS))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)

    from gs_marl import sandbox
    from gs_marl.sandbox import isolation
    from gs_marl.scoring.tracks import get_track

    track = get_track("canonical")
    limits = sandbox.Limits()
    print(f"protection here: {isolation.describe()}; canonical track (80 cases); median of {args.repeats}")
    sandbox.check_and_score(args.specs[0], [track], limits)  # imports and kernel, once

    print("\nin one process (s per submission)")
    print(
        f"| {'submission':<28} | in process | sandbox, isolated | sandbox, detection only "
        "| isolated minus in process |"
    )
    print("|---|---:|---:|---:|---:|")
    for spec in args.specs:
        direct = _median_seconds(
            lambda spec=spec: sandbox.check_and_score(spec, [track], limits).verdict.ok, args.repeats
        )
        isolated = _median_seconds(
            lambda spec=spec: sandbox.run(spec, [track], limits).verdict.ok, args.repeats
        )
        detected = _median_seconds(
            lambda spec=spec: sandbox.run(spec, [track], limits, isolation="off").verdict.ok, args.repeats
        )
        print(
            f"| {spec:<28} | {direct:10.2f} | {isolated:17.2f} | {detected:23.2f} | "
            f"{isolated - direct:+25.2f} |"
        )

    exe = Path(sys.executable).parent / "gs-marl"
    command = [str(exe)] if exe.exists() else [sys.executable, "-m", "gs_marl.cli"]
    print("\nend to end: gs-marl evaluate SPEC (s per command)")
    print(f"| {'submission':<28} | --no-sandbox | sandbox | added by the sandbox |")
    print("|---|---:|---:|---:|")
    for spec in args.specs:

        def cli(*extra, spec=spec):
            done = subprocess.run(
                [*command, "evaluate", spec, *extra], cwd=ROOT, capture_output=True, text=True
            )
            return done.returncode == 0

        plain = _median_seconds(lambda: cli("--no-sandbox"), args.repeats)
        boxed = _median_seconds(lambda: cli(), args.repeats)
        print(f"| {spec:<28} | {plain:12.2f} | {boxed:7.2f} | {boxed - plain:+20.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
