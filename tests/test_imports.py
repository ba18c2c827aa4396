"""The house: no library module imports the benchmarks, and the modules import each other without cycles.

The import graph is read from the source (every ``import`` statement, those inside functions too), with
the folders installed inside the package (factors/, predicates/, tasks/, bench/) under their installed
names, so a cycle through ``dbnimit.factors`` is seen as one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"dbnimit": ROOT / "dbnimit", "dbnimit.factors": ROOT / "factors", "dbnimit.predicates": ROOT / "predicates",
           "dbnimit.tasks": ROOT / "tasks", "dbnimit.bench": ROOT / "bench"}

KNOWN_CYCLES = [
    # One cycle remains: Skill.update imports the updater that builds Skills (learning.skill <-> learning.update <->
    # learning.pipeline; issue 23's branch). The task file's check at load (task_checks, on placement),
    # the relation spec (relation.py, below scene and task) and the predicates' body_pose (placement)
    # were cut from the one strongly connected group of 41 modules. Any other cycle fails.
    {"dbnimit.learning.pipeline", "dbnimit.learning.skill", "dbnimit.learning.update"},
]


def _modules() -> dict[str, tuple[Path, bool]]:
    mods = {}
    for package, folder in FOLDERS.items():
        for path in folder.rglob("*.py"):
            parts = [p for p in path.relative_to(folder).with_suffix("").parts if p != "__init__"]
            if package == "dbnimit" and parts and f"dbnimit.{parts[0]}" in FOLDERS:
                continue
            mods[".".join([package, *parts])] = (path, path.name == "__init__.py")
    return mods


def _graph() -> nx.DiGraph:
    mods = _modules()
    graph = nx.DiGraph()
    for name, (path, is_package) in mods.items():
        graph.add_node(name)
        base = name if is_package else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = base.split(".")
                    module = ".".join(parts[:len(parts) - node.level + 1] + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in mods else module for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for target in targets:
                while target and target not in mods:
                    target = target.rsplit(".", 1)[0] if "." in target else ""
                if target and target != name and target != "dbnimit":   # dbnimit/__init__ re-exports lazily
                    graph.add_edge(name, target)
    return graph


def test_the_graph_sees_the_imports():
    graph = _graph()
    assert graph.has_edge("dbnimit.inference.gtsam_graph", "dbnimit.factors.observation")
    assert graph.has_edge("dbnimit.factors.grasp_approach", "dbnimit.inference.obstacles")
    assert graph.has_edge("dbnimit.commands.bench", "dbnimit.bench")


def test_no_library_module_imports_the_benchmarks():
    graph = _graph()
    into_bench = [(a, b) for a, b in graph.edges
                  if b.startswith("dbnimit.bench") and not a.startswith(("dbnimit.bench", "dbnimit.commands.bench"))]
    assert not into_bench


def test_no_import_cycles_but_the_known_one():
    cycles = [set(c) for c in nx.strongly_connected_components(_graph()) if len(c) > 1]
    unexpected = [sorted(c) for c in cycles if not any(c <= known for known in KNOWN_CYCLES)]
    assert not unexpected, f"import cycles: {unexpected}"


def test_the_modules_a_task_file_loads_import_first():
    """Each module the loading of a task file reaches imports in a fresh interpreter before any other: a package's
    __init__ that reads the shipped task files at import (dbnimit.execution) would close a cycle the static graph
    above cannot see."""
    import subprocess
    import sys

    for module in ("dbnimit.relation", "dbnimit.placement", "dbnimit.task_checks", "dbnimit.predicates",
                   "dbnimit.scene", "dbnimit.task"):
        done = subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT, capture_output=True, text=True)
        assert done.returncode == 0, f"import {module}: {done.stderr[-2000:]}"
