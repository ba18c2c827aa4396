"""Public data sets that dbnimit downloads on request (``dbnimit data fetch NAME``) into a user cache.

Each data set is a module with ``NAME``, ``fetch(cache, ...)`` and ``describe(cache)``; the
cache folder is :func:`cache_folder` ($DBNIMIT_DATA, else the XDG cache).
"""

from __future__ import annotations

from types import ModuleType

from ..errors import ConfigError
from . import pbdlib_source
from .cache import ENV_VAR, cache_folder

__all__ = ["DATASETS", "dataset", "cache_folder", "ENV_VAR"]

DATASETS: dict[str, ModuleType] = {pbdlib_source.NAME: pbdlib_source}


def dataset(name: str) -> ModuleType:
    """The data set module called ``name`` (ConfigError listing the known ones otherwise)."""
    if name not in DATASETS:
        raise ConfigError(f"data set: expected one of {', '.join(sorted(DATASETS))}, got {name!r}")
    return DATASETS[name]
