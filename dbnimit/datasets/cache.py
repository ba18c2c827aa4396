"""Where downloaded data sets live: one user cache folder, chosen the same way by every command."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_VAR", "cache_folder"]

ENV_VAR = "DBNIMIT_DATA"
"""Environment variable naming the data cache folder (overrides the XDG default)."""


def cache_folder(override: str | os.PathLike | None = None) -> Path:
    """The data cache: ``override``, else ``$DBNIMIT_DATA``, else ``$XDG_CACHE_HOME/dbnimit``
    (``~/.cache/dbnimit`` when XDG_CACHE_HOME is unset)."""
    if override is not None:
        return Path(override).expanduser()
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dbnimit"
