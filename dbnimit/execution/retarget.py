"""From the demonstrator's hand to the robot's tool, and a task's frames added to its demonstrations.

The demonstrations record HAL's hand frame (``hand_tcp``, docs/robots.md); the robot reproduces with
its tool frame: Zora's gripper tip (``gripper_tcp``: z = approach axis, fingers closing along x), and
every robot profile's ``tool`` follows the same convention (docs/robots.md, "Robot profiles"), so one
retargeted demonstration serves every robot. What a relation must carry over is the *tool's* pose
relative to the objects, so each demonstration's effector is re-expressed, before learning, as the pose
of a tool rigidly attached to the hand: a constant ``hand_T_tool`` that the task's demonstrator script
gives (``demonstrator.script`` of the task file, :mod:`dbnimit.demonstrator.scripts`), so a task file
of your own that names a script retargets as the script's task does.

Demonstrations not made by the demonstrator (``metadata["source"]``) keep their effector. Objects that
are frames of another object's body (``frame_of``: the whiteboard's corners) are added where a
demonstration has the body but not its frames, from the body's pose and its size in the metadata.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory
from ..errors import DataError

__all__ = ["hand_T_tool", "retarget", "from_demonstrator", "add_frames"]


def _task(task: Any):
    from ..task import Task

    return task if isinstance(task, Task) else Task.load(task)


def hand_T_tool(task: Any) -> np.ndarray:
    """The tool's pose (4, 4) in the demonstrator's hand frame for ``task`` (a Task, a shipped name or a task
    file): its demonstrator script's ``hand_T_tool()``."""
    t = _task(task)
    if t.demonstrator is None or t.demonstrator.script is None:
        raise DataError(f"{t.source or t.name}: demonstrator.script: expected the scripted HAL demonstrator whose hand "
                        f"the demonstrations record, to retarget them to the robot's tool")
    from ..demonstrator.scripts import get

    T = np.asarray(get(t.demonstrator.script).hand_T_tool(), float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DataError(f"demonstrator script {t.demonstrator.script!r}: hand_T_tool: expected a finite (4, 4) "
                        f"transform, got shape {T.shape}")
    return T


def from_demonstrator(demo: Demonstration) -> bool:
    """True when ``demo`` was made by :mod:`dbnimit.demonstrator` (its effector is HAL's hand)."""
    return str(demo.metadata.get("source", "")).startswith("dbnimit.demonstrator")


def _body_size(demo: Demonstration, body: str, task, sizes: dict | None) -> np.ndarray:
    """The size (3,) of ``body`` in ``demo``: ``sizes[body]``, else ``metadata["context"][body + "_size"]`` or
    ``metadata[body + "_size"]`` (a shorter one completed from the task file's size)."""
    key = f"{body}_size"
    context = demo.metadata.get("context") or {}
    size = (sizes or {}).get(body)
    if size is None:
        size = context.get(key) if isinstance(context, dict) else None
    if size is None:
        size = demo.metadata.get(key)
    if size is None:
        raise DataError(f"{demo.name}: metadata.context.{key}: expected the {body}'s size (width, height[, depth]) "
                        f"in m to place its frames")
    full = np.asarray(task.bodies[body].size, float).copy() if body in task.bodies else np.zeros(3)
    size = np.asarray(size, float).ravel()[:3]
    full[:len(size)] = size
    return full


def add_frames(demo: Demonstration, task: Any, sizes: dict | None = None) -> Demonstration:
    """``demo`` with the task's frames of bodies (``frame_of``) it lacks as objects, each at ``point`` (units of the
    body's size) in the body's frame and with the body's orientation; ``sizes`` (body -> size) defaults to the
    metadata's ``BODY_size`` (in ``metadata["context"]``, else in ``metadata``; a shorter one completed from the
    task file's size). ``demo`` itself when it lacks none."""
    t = _task(task)
    missing = {name: f for name, f in t.frames.items() if name not in demo.objects}
    if not missing:
        return demo
    objects = dict(demo.objects)
    for name, frame in missing.items():
        if frame.object not in demo.objects:
            raise DataError(f"{demo.name}: objects: expected {frame.object!r} (or its frames "
                            f"{', '.join(n for n, f in t.frames.items() if f.object == frame.object)})")
        body = demo.objects[frame.object]
        if body.orientation is None:
            raise DataError(f"{demo.name}: objects.{frame.object}.orientation: expected the {frame.object} frame's "
                            f"orientation")
        local = np.asarray(frame.point, float) * _body_size(demo, frame.object, t, sizes)
        objects[name] = Trajectory(position=body.position + Rotation.from_quat(body.orientation).apply(local),
                                   orientation=body.orientation)
    return _with(demo, demo.effector, objects)


def _with(demo: Demonstration, effector: Trajectory, objects, **metadata) -> Demonstration:
    return Demonstration(t=demo.t, effector=effector, objects=objects, joints=demo.joints, grasp=demo.grasp,
                         name=demo.name, metadata={**demo.metadata, **metadata})


def retarget(demo: Demonstration, task: Any) -> Demonstration:
    """``demo`` with its effector re-expressed as the robot's tool (:func:`hand_T_tool`) when it comes from the
    demonstrator, and with the task's frames of bodies added (:func:`add_frames`); ``task`` is a Task, a shipped
    name or a task file."""
    t = _task(task)
    out = demo
    if from_demonstrator(demo):
        if demo.effector.orientation is None:
            raise DataError(f"{demo.name}: effector.orientation: expected the hand's orientation to retarget it")
        T = hand_T_tool(t)
        R_hand = Rotation.from_quat(demo.effector.orientation)
        position = demo.effector.position + R_hand.apply(T[:3, 3])
        orientation = (R_hand * Rotation.from_matrix(T[:3, :3])).as_quat()
        out = _with(demo, Trajectory(position=position, orientation=orientation), demo.objects,
                    retargeted={"hand_T_tool": T.round(6).tolist()})
    return add_frames(out, t)
