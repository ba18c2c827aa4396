"""The three demonstrated tasks of thesis chapter 6 by name, and their scene contexts."""

from __future__ import annotations

from types import ModuleType

import numpy as np

from ..errors import ConfigError
from . import pick_and_place, pouring, whiteboard

__all__ = ["TASKS", "DEFAULT_DEMOS", "task_module", "default_context", "sample_context"]

TASKS: dict[str, ModuleType] = {m.NAME: m for m in (pick_and_place, pouring, whiteboard)}
DEFAULT_DEMOS = {"pick_and_place": 8, "pouring": 4, "whiteboard": 2}   # as many as the thesis recorded


def task_module(task: str) -> ModuleType:
    """The module scripting ``task`` ("pick_and_place" | "pouring" | "whiteboard")."""
    if task not in TASKS:
        raise ConfigError(f"task: expected one of {', '.join(TASKS)}, got {task!r}")
    return TASKS[task]


def sample_context(task: str, rng: np.random.Generator) -> dict:
    """A random scene and variation (object positions, board pose/size, duration, time warp, path jitter)."""
    return task_module(task).sample_context(rng)


def default_context(task: str, seed: int | None = None) -> dict:
    """The nominal scene of ``task`` (centred object ranges, no variation) for ``seed=None``, else
    ``sample_context(task, numpy.random.default_rng(seed))``."""
    if seed is None:
        return task_module(task).sample_context(None)
    return sample_context(task, np.random.default_rng(seed))
