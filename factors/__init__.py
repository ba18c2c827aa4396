"""Factor types of the DBN, one module per type, installed as ``dbnimit.factors``.

A factor type is found by its module name (the name a task file's ``reproduction.factors`` uses);
adding a type is adding a module here, nothing else to touch. The protocol of a module::

    NAME: str                                   # == the module name
    DESCRIPTION: str                            # one line, shown in docs and the DBN figure
    JUDGED: bool = True                         # optional: the verdict checks its rows at 3σ (docs/inference.md)
    def build(problem) -> list[SliceTerm | PairTerm | PriorTerm | DifferenceTerm | GraphTerm]

The term kinds are defined in :mod:`dbnimit.factors._terms`; the default set is
:data:`dbnimit.inference.settings.DEFAULT_FACTORS`.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import lru_cache
from types import ModuleType

from ..errors import ConfigError
from ._terms import (DifferenceTerm, GraphTerm, PairContext, PairTerm, PriorTerm, SliceContext, SliceTerm,
                     SparseResidual, SparseRows)

__all__ = ["available", "shipped", "get", "SliceContext", "SliceTerm", "PairContext", "PairTerm", "PriorTerm", "DifferenceTerm",
           "GraphTerm", "SparseRows", "SparseResidual"]


def shipped() -> list[str]:
    """Names of the factor types of this package (its module names)."""
    return list(_shipped(tuple(__path__)))


@lru_cache(maxsize=4)
def _shipped(path: tuple[str, ...]) -> tuple[str, ...]:
    """The module names in the package folders ``path``, listed once per process (every problem build asks for each
    of its factor types: a folder listing per ask cost ~1 ms each)."""
    return tuple(sorted(m.name for m in pkgutil.iter_modules(list(path)) if not m.name.startswith("_")))


def available() -> list[str]:
    """Names of the factor types installed: this package's modules and the plug-ins (:mod:`dbnimit.plugins`)."""
    from .. import plugins

    return sorted(set(shipped()) | set(plugins.names("factors")))


def get(name: str) -> ModuleType:
    """The module of factor type ``name``; an unknown name is a ConfigError listing the known ones."""
    if name not in available():
        raise ConfigError(f"unknown factor type {name!r}; available: {', '.join(available()) or 'none'}")
    if name in shipped():
        module = importlib.import_module(f"{__name__}.{name}")
    else:
        from .. import plugins

        module = plugins.load("factors", name)
    if not callable(getattr(module, "build", None)):
        raise ConfigError(f"factor type {name!r}: module {module.__name__} defines no build(problem)")
    return module
