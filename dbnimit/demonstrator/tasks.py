"""Which demonstrator a task has (its task file's ``demonstrator`` section) and its scene contexts."""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

from ..errors import ConfigError
from .spec import script_module

__all__ = ["demonstrator_of", "task_module", "default_context", "sample_context", "demos_of"]


def demonstrator_of(task: Any):
    """(Task, its DemonstratorSpec) for a Task, a shipped name or a task file; ConfigError without one."""
    from ..task import Task

    t = task if isinstance(task, Task) else Task.load(task)
    if t.demonstrator is None:
        raise ConfigError(f"{t.source or t.name}: demonstrator: expected a demonstrator section (script or keyframes, "
                          f"docs/demonstrator.md) to demonstrate task {t.name!r}")
    return t, t.demonstrator


def demos_of(task: Any) -> int:
    """How many demonstrations the task file asks for (``demonstrator.demos``)."""
    return demonstrator_of(task)[1].demos


def task_module(task: Any) -> ModuleType:
    """The module scripting ``task`` (its file's ``demonstrator.script``)."""
    t, spec = demonstrator_of(task)
    if spec.script is None:
        raise ConfigError(f"{t.source or t.name}: demonstrator.script: task {t.name!r} is demonstrated by keyframes, "
                          f"not a script")
    return script_module(spec.script)


def sample_context(task: Any, rng: np.random.Generator) -> dict:
    """A random scene and variation of a scripted task (object positions, board pose/size, duration, time warp, path jitter)."""
    return task_module(task).sample_context(rng)


def default_context(task: Any, seed: int | None = None) -> dict:
    """The nominal scene of a scripted task (centred object ranges, no variation) for ``seed=None``, else
    ``sample_context(task, numpy.random.default_rng(seed))``."""
    if seed is None:
        return task_module(task).sample_context(None)
    return sample_context(task, np.random.default_rng(seed))
