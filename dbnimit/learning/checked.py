"""Demonstrations checked against a task, and resampled onto a skill's time axis (learning and updating both)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..demonstration import Demonstration
from ..errors import DataError

__all__ = ["check_demonstrations", "_on_axis"]


def check_demonstrations(task: "Task", demos: Sequence[Demonstration]) -> list[Demonstration]:
    """The demonstrations as a list, checked against the task (dimension, objects, joints, orientation)."""
    demos = list(demos)
    src = task.source or task.name
    if not demos:
        raise DataError(f"{src}: expected at least one demonstration, got none")
    for d in demos:
        if not isinstance(d, Demonstration):
            raise DataError(f"{src}: expected Demonstration objects, got {type(d).__name__}")
        if d.dim != task.dim:
            raise DataError(f"{d.name}: effector.position: expected dimension {task.dim} (task {task.name!r}), got {d.dim}")
        for name in task.object_names:
            if name not in d.objects:
                raise DataError(
                    f"{d.name}: objects: expected {name!r} (declared in task {task.name!r}), "
                    f"found {', '.join(d.objects) or 'none'}"
                )
        if task.joint_constraints and d.joints is None:
            raise DataError(f"{d.name}: joints: expected joint angles (task {task.name!r} has joint_constraints: on)")
        for rel in task.relations:
            if rel.dims == "pose" and d.effector.orientation is None:
                raise DataError(f"{d.name}: effector.orientation: expected orientations (relation {rel.key} has dims: pose)")
    if task.joint_constraints:
        n = {d.joints.shape[1] for d in demos}
        if len(n) > 1:
            raise DataError(f"{src}: joints: expected the same number of joints in every demonstration, got {sorted(n)}")
    return demos


def _on_axis(demo: Demonstration, time: np.ndarray) -> Demonstration:
    """``demo`` resampled at the normalised times ``time`` (for the overlays kept in the skill)."""
    return demo.resample(demo.t[0] + time * demo.duration)
