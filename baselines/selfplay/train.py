"""PSRO self-play (``gs-marl selfplay`` / ``gs-marl train selfplay``): progress bar, CSV log, figures, snapshots.

Writes to ``--out``: ``args.json``; ``log.csv`` (one row per iteration: the meta-game value,
both sides' best-response gains and their sum, the NashConv estimate, both meta-strategies,
the payoff matrix, the newest blue's canonical wins against the greedy shooter and its losses
to the best-response red search, the newest red's canonical wins against the shipped DQN);
``payoff.csv`` (the last matrix, blue's payoff, rows and columns named); ``nash_conv.png``
and ``payoff.png``; ``pool/selfplay_blue_sS_itN`` and ``pool/selfplay_red_sS_itN`` (every
best response as a submission directory, named after the run's seed S and iteration N, never
a shipped entry's name); a copy of each side's pick (:func:`pick_blue`, :func:`pick_red`)
beside ``pool``, ready for ``gs-marl submit``, its choice printed with the figures behind it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
from pathlib import Path

from gs_marl import training
from gs_marl.cli.selfplay import add_arguments
from gs_marl.config import parse_assignments

psro = training.load_module(Path(__file__).resolve().parent / "psro.py")  # the trainer, beside this file


def configure(parser: argparse.ArgumentParser) -> None:
    add_arguments(parser)


def build_args(ns: argparse.Namespace) -> psro.Args:
    overrides = {"seed": ns.seed, "preset": ns.preset}
    for name in ("iterations", "meta", "budget_minutes"):
        if getattr(ns, name, None) is not None:
            overrides[name] = getattr(ns, name)
    try:
        overrides.update(parse_assignments(ns.set, psro.Args))
        args = psro.Args(**overrides)
        psro.check_args(args)
        psro.engagement(args.preset)
    except (ValueError, KeyError) as exc:
        raise SystemExit(f"gs-marl selfplay: {exc}") from None
    return args


def total_steps(args: psro.Args) -> int:
    """Oracle transitions of the full run (the progress bar's total)."""
    first = args.first_oracle_steps
    later = args.oracle_steps if args.warm_start else first
    fresh_blue = first if args.blue_start == "fresh" else 0
    # iteration 1: red is fresh, blue is warm; later iterations: both warm
    return (
        fresh_blue + first + later + max(args.iterations - 1, 0) * 2 * later
        if args.iterations
        else fresh_blue
    )


def pick_blue(rows: list[dict]) -> int:
    """The iteration whose blue the run ships: among those winning 80/80 against the greedy
    shooter, the fewest losses to the best-response search (unsearched rows last), then the
    latest; if none wins 80/80, the most canonical wins, then the latest."""

    def key(row):
        losses = row["blue_exploit_losses"]
        return (
            row["blue_canonical_vs_greedy"] == 80,
            row["blue_canonical_vs_greedy"] if row["blue_canonical_vs_greedy"] < 80 else 80,
            -(losses if math.isfinite(losses) else 1e9),
            row["iteration"],
        )

    return max(rows, key=key)["iteration"]


def pick_red(rows: list[dict]) -> int:
    """The iteration whose red the run ships: the most canonical wins against the shipped DQN
    (where it plays: the reference red form), then the latest."""
    return max(rows, key=lambda row: (row["red_canonical_vs_dqn"], row["iteration"]))["iteration"]


def blue_pick(rows: list[dict]) -> tuple[int, str]:
    """:func:`pick_blue`'s iteration and why it was picked, with the figures."""
    it = pick_blue(rows)
    row = next(r for r in rows if r["iteration"] == it)
    wins = row["blue_canonical_vs_greedy"]
    perfect = [r for r in rows if r["blue_canonical_vs_greedy"] == 80]
    if not perfect:
        best = max(r["blue_canonical_vs_greedy"] for r in rows)
        tied = sum(r["blue_canonical_vs_greedy"] == best for r in rows)
        return it, (
            f"iteration {it}: {wins}/80 vs the greedy shooter, the most of {len(rows)}"
            + (f" (the latest of {tied} with {best})" if tied > 1 else "")
            + "; none reached 80/80"
        )
    losses = row["blue_exploit_losses"]
    searched = (
        f"{losses:.0f} losses to the capped best-response search" if math.isfinite(losses) else "not searched"
    )
    return it, (
        f"iteration {it}: 80/80 vs the greedy shooter ({len(perfect)} of {len(rows)} iterations reached it), "
        f"{searched}: the fewest of those, then the latest"
    )


def red_pick(rows: list[dict]) -> tuple[int, str]:
    """:func:`pick_red`'s iteration and why it was picked, with the figures."""
    it = pick_red(rows)
    wins = next(r for r in rows if r["iteration"] == it)["red_canonical_vs_dqn"]
    if wins < 0:
        return it, f"iteration {it}: the latest of {len(rows)} (no shipped DQN plays under this preset)"
    tied = sum(r["red_canonical_vs_dqn"] == wins for r in rows)
    return it, (
        f"iteration {it}: {wins}/80 wins vs the shipped DQN, the most of {len(rows)}"
        + (f" (the latest of {tied} with {wins})" if tied > 1 else "")
    )


def plot(frame, payoff, blue_names, red_names, out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(frame["iteration"], frame["nash_conv"], "o-", lw=2, label="NashConv estimate")
    ax.plot(frame["iteration"], frame["blue_gain"], "s--", label="blue's best-response gain")
    ax.plot(frame["iteration"], frame["red_gain"], "^--", label="red's best-response gain")
    ax.set_xlabel("PSRO iteration")
    ax.set_ylabel("gain over the meta-game value (blue's payoff units)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "nash_conv.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(1.2 + 0.55 * len(red_names), 1.2 + 0.45 * len(blue_names)))
    im = ax.imshow(payoff, cmap="RdBu", vmin=-1, vmax=1)
    ax.set_xticks(range(len(red_names)), red_names, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(blue_names)), blue_names, fontsize=7)
    for i in range(payoff.shape[0]):
        for j in range(payoff.shape[1]):
            ax.text(j, i, f"{payoff[i, j]:.2f}", ha="center", va="center", fontsize=6)
    ax.set_xlabel("red")
    ax.set_ylabel("blue")
    fig.colorbar(im, ax=ax, label="P(blue wins) - P(red wins)")
    ax.set_title("payoff matrix (the payoff suite)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "payoff.png", dpi=110)
    plt.close(fig)


def main(ns: argparse.Namespace) -> int:
    import pandas as pd

    args = build_args(ns)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2))
    bar = training.progress_bar(total_steps(args), disable=ns.no_progress, desc=f"selfplay seed {args.seed}")
    rows = []

    def log_row(row):
        rows.append(row)
        pd.DataFrame(rows).to_csv(out / "log.csv", index=False)
        bar.set_postfix(
            it=row["iteration"],
            nash_conv=f"{row['nash_conv']:.3f}",
            greedy=f"{row['blue_canonical_vs_greedy']}/80",
            refresh=False,
        )

    result = psro.run(args, out, progress=bar.update, log_row=log_row)
    bar.close()
    if not rows:
        print("gs-marl selfplay: no iteration ran", file=sys.stderr)
        return 1
    blue_names = [m.name for m in result["blues"]]
    red_names = [m.name for m in result["reds"]]
    pd.DataFrame(result["payoff"], index=blue_names, columns=red_names).to_csv(out / "payoff.csv")
    frame = pd.DataFrame(rows)
    plot(
        frame,
        result["payoff"],
        blue_names,
        red_names,
        out,
        f"PSRO ({args.meta}), {args.preset}, seed {args.seed}",
    )
    for side, (it, why) in (("blue", blue_pick(rows)), ("red", red_pick(rows))):
        # the pick is a copy of its snapshot, name and all: one name, one policy
        name = psro.snapshot_name(args, side, it)
        target = out / name
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(out / "pool" / name, target)
        print(f"{side} pick {name}: {why} ({target})")
    last = rows[-1]
    print(
        f"{len(rows)} iterations in {last['seconds_with_exploit']:.0f} s; NashConv "
        f"{rows[0]['nash_conv']:.3f} -> {last['nash_conv']:.3f}; wrote {out / 'log.csv'}, "
        f"{out / 'nash_conv.png'}, {out / 'payoff.png'}"
    )
    return 0
