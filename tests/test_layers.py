"""The package's layers import one way: each imports only the layers below it (read with ast).

:data:`LAYERS` is the map, bottom first; docs/architecture.md's table is drawn from it (a test
below keeps the two the same). A module may import its own layer's modules too, except in the
tools layer, where each unit (``gs_marl.exploit``, ``gs_marl.sweep``, ...) is an island: the
tools share only what lies below them. Besides no upward import, no import cycle among modules,
and no function-level first-party import outside ``gs_marl.cli`` (the commands import what
their ``run`` needs when it runs); an optional dependency may load lazily
(:data:`OPTIONAL`, which checks only that such an import is not first-party).
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gs_marl"

#: (layer, what it holds, its units: module prefixes), bottom first.
LAYERS: list[tuple[str, str, list[str]]] = [
    (
        "core",
        "the rules and their data: configuration, kernel, suites, variants (data only), the action "
        "contract, atomic writes and locks, the search grid, statistics, game theory, frames",
        [
            "gs_marl.version",
            "gs_marl.config",
            "gs_marl.kernel",
            "gs_marl.suites",
            "gs_marl.variants",
            "gs_marl.actions",
            "gs_marl.io",
            "gs_marl.grid",
            "gs_marl.stats",
            "gs_marl.gametheory",
            "gs_marl.render",
        ],
    ),
    ("policies", "the policy protocol, scripted laws, batched play", ["gs_marl.policies", "gs_marl.rollout"]),
    (
        "submissions",
        "spec paths, loading, manifests, writing a submission directory",
        ["gs_marl.submissions"],
    ),
    (
        "envs",
        "thin views over the kernel, every gym/pettingzoo registration, RL-library adapters",
        ["gs_marl.envs", "gs_marl.registration", "gs_marl.integrations"],
    ),
    ("scoring", "the tracks, batched evaluation into tidy rows, figures of engagements", ["gs_marl.scoring"]),
    (
        "sandbox",
        "verdicts, guards, child, parent (run_contained), isolation (Landlock), network (seccomp), validation",
        ["gs_marl.sandbox"],
    ),
    ("training", "what trainers share: finding a trainer, common options, logs", ["gs_marl.training"]),
    (
        "tools",
        "exploit, crossplay, sweep, report, certify, compliance checks: islands",
        [
            "gs_marl.exploit",
            "gs_marl.crossplay",
            "gs_marl.sweep gs_marl.report",
            "gs_marl.certify",
            "gs_marl.testing gs_marl.pytest_plugin",
        ],
    ),
    (
        "board",
        "the only reader and writer of leaderboard/: results, tables, README, figures",
        ["gs_marl.board"],
    ),
    ("cli", "one module per command: argparse, printing for people, exit codes", ["gs_marl.cli"]),
]

#: Optional dependencies a module may import inside a function (heavy, or an extra).
OPTIONAL = {
    "gymnasium",  # gs_marl.registration registers when the library is imported, not before
    "pettingzoo",
    "torch",
    "ray",
    "stable_baselines3",
    "torchrl",
    "tensordict",
    "pygame",
    "matplotlib",
    "tqdm",
    "PIL",
    "numba",
    "scipy",
    "pandas",
    "tomllib",
    "tomli",
    "filelock",
}

#: Modules whose function-level first-party imports belong to work in flight, with the reason.
PENDING: dict[str, str] = {}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def unit_of(module: str) -> tuple[int, str] | None:
    """(layer index, unit) of a module: the longest prefix in LAYERS."""
    best = None
    for i, (_, _, units) in enumerate(LAYERS):
        for unit in units:
            for prefix in unit.split():
                if module == prefix or module.startswith(prefix + "."):
                    if best is None or len(prefix) > best[2]:
                        best = (i, unit, len(prefix))
    return None if best is None else best[:2]


def resolve(name: str) -> str:
    """The module an imported dotted name lives in (``gs_marl.sandbox.Limits`` -> ``gs_marl.sandbox``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def imports(module: str) -> list[tuple[str, bool, int]]:
    """``(imported module, at function level, line)`` for each first-party import."""
    path = MODULES[module]
    tree = ast.parse(path.read_text())
    top_level = {id(node) for node in tree.body}
    for node in tree.body:  # imports under `if TYPE_CHECKING:` or try/except at the top count as top
        if isinstance(node, ast.If | ast.Try):
            top_level |= {id(n) for n in ast.walk(node)}
    out = []
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] if base.startswith("gs_marl") else [base]
        for name in names:
            if name == "gs_marl" or name.startswith("gs_marl."):
                entry = (resolve(name), id(node) not in top_level, node.lineno)
                if entry not in out:
                    out.append(entry)
            elif id(node) not in top_level:
                out.append((name, True, node.lineno))
    return out


def test_every_module_has_a_layer():
    missing = [m for m in MODULES if m != "gs_marl" and unit_of(m) is None]
    assert not missing, f"modules in no layer of LAYERS (tests/test_layers.py): {missing}"


def test_no_upward_import_and_tools_are_islands():
    problems = []
    for module in MODULES:
        if module == "gs_marl":
            continue
        layer, unit = unit_of(module)
        for target, _, line in imports(module):
            if not target.startswith("gs_marl"):
                continue
            if target == "gs_marl":
                problems.append(f"{module}:{line} imports the package root (import the module itself)")
                continue
            t_layer, t_unit = unit_of(target)
            if t_layer > layer:
                problems.append(
                    f"{module}:{line} ({LAYERS[layer][0]}) imports {target} ({LAYERS[t_layer][0]}), a layer above"
                )
            elif t_layer == layer and LAYERS[layer][0] == "tools" and t_unit != unit:
                problems.append(
                    f"{module}:{line} imports {target}: the tools share only what lies below them"
                )
    assert not problems, "\n".join(problems)


def test_no_import_cycle():
    graph = {m: {t for t, fn, _ in imports(m) if t.startswith("gs_marl") and t != m} for m in MODULES}
    cycles, state = [], {}

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(path[path.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_function_level_imports_only_in_the_cli_or_optional():
    problems = []
    for module in MODULES:
        if module.startswith("gs_marl.cli"):
            continue
        for target, at_function, line in imports(module):
            if not at_function:
                continue
            if target.startswith("gs_marl"):
                if module not in PENDING:
                    problems.append(f"{module}:{line} imports {target} inside a function")
            elif target.split(".")[0] not in OPTIONAL | set(sys.stdlib_module_names):
                problems.append(
                    f"{module}:{line} imports {target} inside a function: import it at the top, or "
                    "name it in OPTIONAL if it is an optional or heavy dependency"
                )
    assert not problems, "\n".join(problems)


def test_the_architecture_page_draws_the_same_layers():
    page = (ROOT / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| (\w+) \| ([^|]+) \| ([^|]+) \|$", page, flags=re.M)
    expected = [
        (name, ", ".join(f"`{u}`" for unit in units for u in unit.split()), holds)
        for name, holds, units in reversed(LAYERS)
    ]
    assert [(n, m.strip(), h.strip()) for n, m, h in rows if n != "layer"] == expected, (
        "docs/architecture.md's layer table differs from tests/test_layers.py's LAYERS; "
        "its rows, top first:\n" + "\n".join(f"| {n} | {m} | {h} |" for n, m, h in expected)
    )


def test_import_gs_marl_is_light_and_registers_in_either_order():
    """``import gs_marl`` loads no heavy library; the ids are in Gymnasium's and PettingZoo's
    registries whichever is imported first (gs_marl.registration's post-import hook)."""
    import subprocess

    light = (
        "import sys, gs_marl; heavy = {'gymnasium', 'pettingzoo', 'numpy', 'numba', 'pandas'} & set(sys.modules); "
        "assert not heavy, heavy"
    )
    count = (
        "import gymnasium, pettingzoo; "
        "print(sum(k.startswith('gs_marl/') for k in gymnasium.registry), "
        "sum(k.startswith('gs_marl/') for k in pettingzoo.parallel_registry), "
        "sum(k.startswith('gs_marl/') for k in pettingzoo.aec_registry))"
    )
    runs = {
        "light": light,
        "gs_marl first": f"import gs_marl; {count}",
        "gymnasium first": f"import gymnasium; import gs_marl; {count}",
        "pettingzoo first": f"import pettingzoo; import gs_marl; {count}",
    }
    out = {}
    for name, code in runs.items():
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
        assert done.returncode == 0, f"{name}: {done.stderr}"
        out[name] = done.stdout.split()
    assert out["gs_marl first"] == out["gymnasium first"] == out["pettingzoo first"]
    gym_ids, parallel_ids, aec_ids = map(int, out["gs_marl first"])
    assert gym_ids >= 20 and parallel_ids == aec_ids >= 10


#: Library modules outside gs_marl.cli that may import argparse, each with its reason.
ARGPARSE_OUTSIDE_CLI = {
    "gs_marl.training": "the trainer protocol is argparse-shaped (configure(parser), main(args)), "
    "and the sweep, below the cli, runs trainers: trainer_parser is the one parser there",
}


def test_argparse_only_in_the_cli():
    """The command line (argparse, parsing options) lives in gs_marl.cli; the library takes
    plain values or requests."""
    offenders = []
    for module in MODULES:
        if module.startswith("gs_marl.cli") or module in ARGPARSE_OUTSIDE_CLI:
            continue
        tree = ast.parse(MODULES[module].read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            if any(n.split(".")[0] == "argparse" for n in names):
                offenders.append(f"{module}:{node.lineno} imports argparse")
    assert not offenders, "\n".join(offenders)
