"""The synthetic demonstrator: HAL performing a task's script (:mod:`.scripts`: the thesis's three tasks, or a
plug-in) in PyBullet, seen by a camera, and the keyframe demonstrator of any task file (the tool along the file's
keyframes).

``demonstrate(task, n_demos, seed, render=...)`` scripts and records demonstrations (ground truth,
and camera frames of ArUco markers when rendered); ``perceive(run)`` turns a run's frames into a
Demonstration through :mod:`dbnimit.perception`; ``perception_error(run, demo)`` compares the two.
Details: docs/demonstrator.md.
"""

from __future__ import annotations

from .recording import DEFAULT_FPS, DEFAULT_RATE, DemoRun, default_camera, demonstrate
from .tasks import default_context, demos_of, sample_context

__all__ = ["DemoRun", "demonstrate", "default_camera", "default_context", "sample_context", "demos_of",
           "DEFAULT_FPS", "DEFAULT_RATE"]
from .perceive import perceive, perception_error  # noqa: E402

__all__ += ["perceive", "perception_error"]
