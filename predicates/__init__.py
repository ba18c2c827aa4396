"""Success predicates of a task file's ``success`` section, one module per predicate, installed as
``dbnimit.predicates``.

A predicate is found by its module name (what the task file writes: ``{within: {...}}``); adding one is
adding a module here, nothing else to touch. The protocol of a module::

    NAME: str                                    # == the module name
    DESCRIPTION: str                             # one line, shown in docs/tasks.md
    def parse(source, params, key, names, bodies) -> dict   # checked parameters (ConfigError naming key)
    def measure(ex, params) -> Verdict                       # on an Execution (dbnimit.execution.execute)

``names`` are the task's objects, ``bodies`` those with a simulated body. Predicates compose:
``{all: [p, ...]}`` holds when every one holds, ``{any: [p, ...]}`` when one does.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import lru_cache
from types import ModuleType
from typing import Any, Mapping

from ..errors import ConfigError, key_text, where
from ._common import Verdict

__all__ = ["available", "shipped", "get", "parse_tree", "evaluate_tree", "named", "Verdict"]

COMPOSITES = ("all", "any")


def named(tree: Mapping[str, Any] | None, name: str) -> list[Any]:
    """The parameters of every ``name`` predicate of a parsed success tree (``all`` / ``any`` nested), in order; none
    for no tree. Why: the scene checks, the bench's sphere draw and lay_table's contact count each ask which predicates
    of a kind the task has (``within``, ``inside``, ``covers``, ``rests_on``)."""
    if not tree:
        return []
    (key, value), = tree.items()
    if key in COMPOSITES:
        return [p for child in value for p in named(child, name)]
    return [value] if key == name else []


def shipped() -> list[str]:
    """Names of the predicates of this package (its module names)."""
    return list(_shipped(tuple(__path__)))


@lru_cache(maxsize=4)
def _shipped(path: tuple[str, ...]) -> tuple[str, ...]:
    """The module names in the package folders ``path``, listed once per process (a plan's outcome prediction asks
    for each predicate of the task: a folder listing per ask)."""
    return tuple(sorted(m.name for m in pkgutil.iter_modules(list(path)) if not m.name.startswith("_")))


def available() -> list[str]:
    """Names of the installed predicates: this package's modules and the plug-ins (:mod:`dbnimit.plugins`)."""
    from .. import plugins

    return sorted(set(shipped()) | set(plugins.names("predicates")))


def get(name: str) -> ModuleType:
    """The module of predicate ``name``; an unknown name is a ConfigError listing the known ones."""
    if name not in available():
        raise ConfigError(f"unknown predicate {name!r}; available: {', '.join(available())}")
    if name in shipped():
        module = importlib.import_module(f"{__name__}.{name}")
    else:
        from .. import plugins

        module = plugins.load("predicates", name)
    if not callable(getattr(module, "measure", None)) or not callable(getattr(module, "parse", None)):
        raise ConfigError(f"predicate {name!r}: module {module.__name__} defines no parse() and measure()")
    return module


def parse_tree(source: str | None, node: Any, key: str, names: set[str], bodies: set[str]) -> dict:
    """A checked predicate tree: ``{all: [...]}``, ``{any: [...]}`` or ``{predicate: params}``."""
    if not isinstance(node, Mapping) or len(node) != 1:
        raise ConfigError(f"{where(source, key)}: expected one of all, any or a predicate "
                          f"({', '.join(available())}) as the only key, got {node!r}")
    (name, value), = node.items()
    if not isinstance(name, str):
        raise ConfigError(f"{where(source, key)}: expected all, any or a predicate name as the key, got {name!r}")
    if name in COMPOSITES:
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{where(source, f'{key}.{name}')}: expected a non-empty list of predicates, got {value!r}")
        return {name: [parse_tree(source, item, f"{key}.{name}[{i}]", names, bodies) for i, item in enumerate(value)]}
    if name not in available():
        raise ConfigError(f"{where(source, f'{key}.{key_text(name)}')}: unknown predicate; expected all, any or one of "
                          f"{', '.join(available())}")
    return {name: get(name).parse(source, value, f"{key}.{name}", names, bodies)}


def evaluate_tree(ex, node: dict) -> Verdict:
    """The verdict of a checked tree on an execution: ok, every measured quantity, the failed predicates."""
    (name, value), = node.items()
    if name in COMPOSITES:
        parts = [evaluate_tree(ex, child) for child in value]
        ok = all(p.ok for p in parts) if name == "all" else any(p.ok for p in parts)
        metrics: dict[str, Any] = {}
        for p in parts:
            metrics.update(p.metrics)
        failed = [] if ok else [r for p in parts for r in p.failed]
        failed_by = [] if ok else [r for p in parts for r in p.failed_by]
        return Verdict(ok, metrics, failed, failed_by)
    verdict = get(name).measure(ex, value)
    verdict.failed_by = [name] * len(verdict.failed)
    return verdict
