"""One DQN gradient update, as `train()` makes it now and as it made it before (a script, not a test).

Commit f1d5181 made the same update in fewer torch calls: the features of obs and next_obs
in one call, shared by the online and the target net; in-place ReLU; Adam's multi-tensor
implementation; the soft updates on parameter lists made once. The runs are bitwise the
same (tests/test_dqn.py and docs/dqn.md, "Twelfth round"). This times both in one process,
alternating rounds, so that the machine's changing speed falls on both alike: the earlier
`dqn.py` is read from git at ``--before`` (default 49a5315, the commit before).

    python benchmarks/dqn_update_speed.py                        # 1 and 2 torch threads
    python benchmarks/dqn_update_speed.py --threads 2 --rounds 12

Each round makes ``--updates`` updates of the default recipe (128 x 3, batch 512, double
DQN, Huber, the target's and the evaluated weights' soft updates) on a replay of random
transitions; the table has the median and the fastest round of each, and their ratio.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines" / "dqn"))
import dqn  # noqa: E402


def load_before(rev: str):
    """``baselines/dqn/dqn.py`` as it was at ``rev``, imported as its own module."""
    text = subprocess.run(["git", "show", f"{rev}:baselines/dqn/dqn.py"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / f"dqn_{rev}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def updater(module, now: bool, args: dqn.Args):
    """One update of ``args``'s recipe with ``module``'s network and loss: the way train()
    makes it now (``now``) or made it before f1d5181 (Adam's default, modules walked)."""
    torch.manual_seed(0)
    q = module.make_q_network(1, kind=args.features, hidden=args.hidden)
    target, shown = copy.deepcopy(q), copy.deepcopy(q)
    rng = np.random.default_rng(0)
    n = 100_000
    buffer = module.ReplayBuffer(n)
    buffer.add(rng.uniform(-1, 1, (n, 3)).astype(np.float32), rng.integers(0, 10, n),
               rng.normal(0, 0.1, n).astype(np.float32), rng.uniform(-1, 1, (n, 3)).astype(np.float32),
               np.full(n, args.gamma ** args.n_step, np.float32))
    optimizer = dqn.make_optimizer(q, args) if now else torch.optim.Adam(q.parameters(), lr=args.learning_rate)
    # now: the soft updates take parameter lists made once; before: they walked the modules
    pulled, sources = ((list(target.parameters()), list(shown.parameters())), list(q.parameters())) if now \
        else ((target, shown), q)

    def update() -> float:
        loss = module.td_loss(q, target, buffer.sample(args.batch_size, rng))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        module.soft_update(pulled[0], sources, args.tau)
        module.soft_update(pulled[1], sources, args.eval_ema)
        return loss.item()

    return update


def main(argv=None) -> pd.DataFrame:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="49a5315", help="the revision whose dqn.py is timed as before")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts")
    parser.add_argument("--rounds", type=int, default=8, help="alternating rounds per thread count")
    parser.add_argument("--updates", type=int, default=200, help="updates timed per round")
    ns = parser.parse_args(argv)
    before, args = load_before(ns.before), dqn.Args()
    rows = []
    for threads in ns.threads:
        torch.set_num_threads(threads)
        updates = {"before": updater(before, False, args), "now": updater(dqn, True, args)}
        ms = {k: [] for k in updates}
        for _ in range(ns.rounds):
            for name, update in updates.items():
                for _ in range(10):
                    update()
                start = time.perf_counter()
                for _ in range(ns.updates):
                    update()
                ms[name].append(1000.0 * (time.perf_counter() - start) / ns.updates)
        rows.append({"threads": threads, "before_ms_median": np.median(ms["before"]),
                     "now_ms_median": np.median(ms["now"]), "ratio_median": np.median(ms["now"]) / np.median(ms["before"]),
                     "before_ms_min": min(ms["before"]), "now_ms_min": min(ms["now"]),
                     "ratio_min": min(ms["now"]) / min(ms["before"]), "cpu": torch.backends.cpu.get_cpu_capability()})
    table = pd.DataFrame(rows)
    print(table.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    return table


if __name__ == "__main__":
    main()
