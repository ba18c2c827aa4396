"""The task definitions shipped with dbnimit (YAML files), installed as ``dbnimit.tasks``."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError

TASKS_DIR = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the shipped task files (without ``.yaml``)."""
    return sorted(p.stem for p in TASKS_DIR.glob("*.yaml"))


def path(name: str) -> Path:
    """Path of a shipped task file by name (``"pick_and_place"``)."""
    p = TASKS_DIR / f"{name}.yaml"
    if not p.is_file():
        raise ConfigError(f"unknown task {name!r}; shipped tasks: {', '.join(available()) or 'none'}")
    return p
