"""Factor types of the DBN, one module per type, installed as ``dbnimit.factors``.

A factor type is found by its module name (the name a task file uses); adding a type is adding
a module here, nothing else to touch.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

from ..errors import ConfigError


def available() -> list[str]:
    """Names of the factor types installed (module names in this package)."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def get(name: str) -> ModuleType:
    """The module of factor type ``name``; an unknown name is a ConfigError listing the known ones."""
    if name not in available():
        raise ConfigError(f"unknown factor type {name!r}; available: {', '.join(available()) or 'none'}")
    return importlib.import_module(f"{__name__}.{name}")
