"""Task-space demonstrations of a task with a scripted demonstrator, made up without a demonstrator body.

The task file's ``demonstrator.script`` names the script (:mod:`dbnimit.demonstrator.scripts`); its
``synthetic`` makes each demonstration: minimum-jerk paths through via points (start → approach →
grasp → transport → place …), with per-demonstration variation of the start, the object positions,
the phase timings and the duration, as the demonstrator varies them (thesis §6.1.1, §6.2.1, §6.3.1),
in the scene of the task handed in. They stand in for the HAL demonstrations in fast tests and in
``dbnimit demo --synthetic``; the effector's orientation is the robot's tool orientation, so no
retargeting is needed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..demonstration import Demonstration
from ..errors import ConfigError

__all__ = ["synthetic_demonstrations"]


def synthetic_demonstrations(task: Any, n: int, seed: int = 0, samples: int = 150) -> list[Demonstration]:
    """``n`` made-up demonstrations of ``task`` (a Task, a shipped name or a task file whose demonstrator script
    has a ``synthetic``), reproducible from ``seed``, ``samples`` time steps each."""
    from ..demonstrator.tasks import task_module
    from .contexts import task_of

    spec = task_of(task)
    module = task_module(spec)
    if not callable(getattr(module, "synthetic", None)):
        raise ConfigError(f"{spec.source or spec.name}: demonstrator.script: the script {spec.demonstrator.script!r} "
                          f"makes no task-space demonstrations (its module defines no synthetic())")
    if n < 1:
        raise ConfigError(f"n: expected at least one demonstration, got {n}")
    rng = np.random.default_rng(seed)
    return [module.synthetic(spec, rng, k, samples) for k in range(n)]
