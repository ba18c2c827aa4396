"""A task file's simulated scene is buildable, checked when the file loads (docs/tasks.md, "Checks before any
work"): each body standing on the table stays on it, colliding bodies do not overlap, the object of an ``inside``
fits its container, and a keyframe that closes the gripper has the tool at the object. Each failure is a
ConfigError naming the file and the key.

Moved out of :mod:`dbnimit.checks` (which checks plans, scenes and demonstrations against skills and robots)
so that :mod:`dbnimit.task` can run these at load: they need only the placement of a Task's bodies
(:mod:`dbnimit.placement`), not the modules that load tasks.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import ConfigError, where
from .placement import body_pose, nominal_context, place_body

__all__ = ["check_task_scene", "off_table", "EDGE_TOLERANCE_M", "OVERLAP_TOLERANCE_M", "GRASP_REACH_M"]

EDGE_TOLERANCE_M = 0.001
"""How far (m) a body standing on the table may reach beyond the table's edge."""
OVERLAP_TOLERANCE_M = 0.001
"""How deep (m) two colliding bodies may overlap in a task file's default context (touching is fine)."""
GRASP_REACH_M = 0.02
"""How far (m) from a graspable body's box the tool may be where a keyframe closes the gripper (it holds
what is between its fingers: farther, the object would be carried floating below it)."""


def check_task_scene(task: Any) -> None:
    """A task file's simulated scene is buildable before any work (ConfigError naming the file and key): every
    body standing on the table stays on it over its ranges, no two colliding bodies overlap where they stand,
    the object of each ``inside`` fits its container's inside, and a keyframe that closes the gripper has the
    tool at the object it grasps. (A cylinder's equal x and y is checked when its body is read.)"""
    if not task.simulated:
        return
    context = nominal_context(task)
    index = {o.name: i for i, o in enumerate(task.objects)}
    _check_on_table(task, index)
    _check_overlaps(task, context, index)
    _check_containers(task, context, index)
    _check_grasp_keyframes(task, context)


def _fail(task: Any, key: str, text: str) -> ConfigError:
    return ConfigError(f"{where(task.source or task.name, key)}: {text}")


def _world_boxes(context: Any, name: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(centre, rotation matrix, half extents) in the world of each box body ``name`` is made of, in ``context``."""
    centre, quat = body_pose(context, name)
    R = Rotation.from_quat(quat)
    return [(centre + R.apply(c), R.as_matrix(), half) for c, half in context.spec.bodies[name].boxes(context.size(name))]


def _check_on_table(task: Any, index: dict[str, int]) -> None:
    """Each body with ``stands_on: table``, at its nominal place and at every corner of its ranges (its largest
    size), has its footprint on the table top."""
    table = task.layout.table
    for name, body in task.bodies.items():
        placement = body.placement
        if placement.on != "table":
            continue
        size = np.asarray(body.size, float).copy()
        for axis, (_, top) in body.size_ranges.items():
            size["xyz".index(axis)] = top
        corners = [("position", np.asarray(placement.position, float))]
        axes = list(placement.ranges)
        for ends in itertools.product(*(placement.ranges[a] for a in axes)):
            p = np.asarray(placement.position, float).copy()
            for a, v in zip(axes, ends):
                p["xyz".index(a)] = v
            corners.append(("range", p))
        R = Rotation.from_quat(placement.orientation)
        for where_key, anchor in corners:
            frame, _ = place_body(task, body, size, anchor)
            off = off_table(table, frame + R.apply(np.asarray(body.body_at) * size), np.abs(R.as_matrix()) @ (size / 2))
            if off:
                raise _fail(task, f"objects[{index[name]}].at.{where_key}", f"expected {name!r} {off} at "
                            f"{np.round(anchor, 3).tolist()}" + (" (a corner of at.range)" if where_key == "range" else ""))


def off_table(table: Any, centre: np.ndarray, half: np.ndarray) -> str:
    """'' when a footprint (box ``centre``, world-axis ``half`` extents) lies on the table top, else what reaches over."""
    lo = np.asarray(table.center[:2], float) - np.asarray(table.size[:2], float) / 2
    hi = np.asarray(table.center[:2], float) + np.asarray(table.size[:2], float) / 2
    low, high = centre[:2] - half[:2], centre[:2] + half[:2]
    if np.all(low >= lo - EDGE_TOLERANCE_M) and np.all(high <= hi + EDGE_TOLERANCE_M):
        return ""
    axis = int(np.argmax(np.maximum(lo - low, high - hi)))
    reach = low[axis] if lo[axis] - low[axis] > high[axis] - hi[axis] else high[axis]
    return (f"on the table ({'xy'[axis]} from {lo[axis]:g} to {hi[axis]:g} m), got its footprint reaching "
            f"{'xy'[axis]} = {reach:.3f} m")


def _box_overlap(a: tuple, b: tuple) -> float:
    """Depth (m) two oriented boxes (centre, rotation matrix, half extents) overlap; <= 0 when apart (the
    separating axis test over both boxes' axes and their cross products)."""
    (ca, Ra, ha), (cb, Rb, hb) = a, b
    axes = [Ra[:, i] for i in range(3)] + [Rb[:, i] for i in range(3)]
    axes += [np.cross(Ra[:, i], Rb[:, j]) for i in range(3) for j in range(3)]
    depth = np.inf
    d = np.asarray(cb, float) - np.asarray(ca, float)
    for axis in axes:
        norm = np.linalg.norm(axis)
        if norm < 1e-9:
            continue
        u = axis / norm
        reach = np.abs(Ra.T @ u) @ ha + np.abs(Rb.T @ u) @ hb
        depth = min(depth, reach - abs(float(d @ u)))
    return float(depth)


def _check_overlaps(task: Any, context: Any, index: dict[str, int]) -> None:
    """No two colliding bodies (``collides: true``) overlap in the default context (a body attached to another
    may touch it)."""
    names = [n for n, b in task.bodies.items() if b.collides]
    boxes = {n: _world_boxes(context, n) for n in names}
    for j, second in enumerate(names):
        for first in names[:j]:
            bodies = task.bodies
            if bodies[second].placement.attached_to == first or bodies[first].placement.attached_to == second:
                continue
            depth = max(_box_overlap(a, b) for a in boxes[first] for b in boxes[second])
            if depth > OVERLAP_TOLERANCE_M:
                raise _fail(task, f"objects[{index[second]}].at.position",
                            f"expected {second!r} clear of {first!r}, got them overlapping by {depth * 100:.1f} cm "
                            f"where they stand (the default context)")


def _inside_nodes(node: Any) -> list[dict]:
    """The parameters of every ``inside`` predicate of a success tree."""
    from .predicates import named

    return named(node, "inside")


def _free_width(body: Any, size: np.ndarray, centre: np.ndarray, axis: int) -> float:
    """Width (m) of the free space along ``axis`` through ``centre`` (the body's centre frame) between its boxes,
    within its bounding box (0 when ``centre`` is inside a box: a solid body has no inside)."""
    lo, hi = -size[axis] / 2, size[axis] / 2
    others = [k for k in range(3) if k != axis]
    for c, half in body.boxes(size):
        if any(abs(centre[k] - c[k]) >= half[k] for k in others):
            continue                       # the line passes beside this box
        start, end = c[axis] - half[axis], c[axis] + half[axis]
        if start <= centre[axis] <= end:
            return 0.0
        if end < centre[axis]:
            lo = max(lo, end)
        else:
            hi = min(hi, start)
    return float(hi - lo)


def _check_containers(task: Any, context: Any, index: dict[str, int]) -> None:
    """The object of each ``inside`` fits, horizontally, in its container's free space at the region's centre."""
    for p in _inside_nodes(task.success.tree):
        container, obj = p["of"], p["object"]
        body = task.bodies[container]
        size = context.size(container)
        centre = np.asarray(p["region"]["center"], float) * size
        R = Rotation.from_quat(context.orientation(container))
        R_obj = Rotation.from_quat(context.orientation(obj))
        width = 2 * np.abs((R.inv() * R_obj).as_matrix()) @ (context.size(obj) / 2)   # along the container's axes
        free = [_free_width(body, size, centre, axis) for axis in (0, 1)]
        if all(width[axis] < free[axis] for axis in (0, 1)):
            continue
        what = "parts" if body.parts else "size"
        raise _fail(task, f"objects[{index[container]}].{what}",
                    f"expected {container!r} with room for {obj!r} inside (success: inside), got an inside of "
                    f"{free[0] * 100:.1f} x {free[1] * 100:.1f} cm for {obj!r} of {width[0] * 100:.1f} x "
                    f"{width[1] * 100:.1f} cm" + ("" if body.parts else f" ({container!r} is solid: a compound of "
                                                  f"parts has an inside)"))


def _check_grasp_keyframes(task: Any, context: Any) -> None:
    """Where a keyframe closes the gripper, the tool is within GRASP_REACH_M of the graspable body it takes."""
    spec = task.demonstrator
    graspable = [n for n, b in task.bodies.items() if b.graspable]
    if spec is None or not spec.keyframes or not graspable:
        return

    def outside(name: str, point: np.ndarray) -> float:
        centre, quat = body_pose(context, name)
        local = Rotation.from_quat(quat).inv().apply(point - centre)
        return float(np.linalg.norm(np.maximum(np.abs(local) - context.size(name) / 2, 0.0)))

    for k, frame in enumerate(spec.keyframes):
        if not frame.grasp:
            continue
        if frame.relative_to is not None and frame.relative_to != "start":
            point = context.position(frame.relative_to) + np.asarray(frame.offset, float)
            key = f"demonstrator.keyframes[{k}].offset"
        elif frame.position is not None:
            point, key = np.asarray(frame.position, float), f"demonstrator.keyframes[{k}].position"
        else:
            continue
        name = min(graspable, key=lambda n: outside(n, point))
        gap = outside(name, point)
        if gap > GRASP_REACH_M:
            raise _fail(task, key, f"expected the tool within {GRASP_REACH_M * 100:g} cm of {name!r}'s body where the "
                        f"gripper closes, got it {gap * 100:.1f} cm outside (the object would be carried floating "
                        f"beside the gripper)")
