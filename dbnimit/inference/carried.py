"""The object in the gripper is part of the robot while it is held, and which of the robot's spheres act when.

A plan that carries a bottle around a sphere must keep the bottle clear, not only the arm: without it, pouring
plans with a sphere near the path carried the bottle through it in 20 of 20 runs (docs/benchmarks.md). While the
skill's learned grasp holds (``problem.grasp`` ≥ 0.5, from its first closed slice to the opening), the grasped
body's boxes, covered by spheres (:func:`covering_spheres`), ride on the tool frame at the transform the skill
teaches at the grasp: the tool pose of the body's relation at the grasp slice (its mean; the orientation from the
problem's own seed where the relation is position-only), the body where the scene puts it. The spheres join the
robot's (:meth:`ChainKinematics.with_tool_spheres`), so every obstacle factor, the constraint strategy, the
collision check and the judge see them; :attr:`Problem.sphere_active` says per slice which spheres act: the
carried ones while held, and the gripper's ``open`` or ``closed`` spheres (:func:`dbnimit.robots.spheres.gripper_masks`)
as the grasp says, so the space between open fingers, the grasped object's place, is free.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..grasping import closed_slices
from .problem import Problem

__all__ = ["CarriedBody", "carried_body", "covering_spheres", "held_slices", "with_carried", "gripper_activity", "CELL_HALF"]

CELL_HALF = 0.0125
"""m: the largest half side of a covering cell; a cell's sphere reaches its half diagonal minus its shortest half side
outside the box (9 mm for a cube of this half side), and no point of the box is uncovered."""


@dataclass(frozen=True)
class CarriedBody:
    """A graspable body as the planner carries it: ``name`` (the object its relation refers to) and the boxes
    (centre (3,), half extents (3,)) it is made of, in the frame that relation refers to (m)."""

    name: str
    boxes: tuple[tuple[np.ndarray, np.ndarray], ...]


def covering_spheres(boxes, cell_half: float = CELL_HALF) -> tuple[np.ndarray, np.ndarray]:
    """Centres (P, 3) and radii (P,) of spheres that cover ``boxes`` ((centre, half extents) pairs): each box cut into
    equal cells of half side ≤ ``cell_half`` along every axis, one sphere per cell at its centre with the cell's
    half diagonal as radius (every point of the box is inside the sphere of its cell)."""
    centres, radii = [], []
    for centre, half in boxes:
        centre, half = np.asarray(centre, float).reshape(3), np.asarray(half, float).reshape(3)
        if not np.all(half > 0):
            raise ConfigError(f"carried body: half extents {half.tolist()}: expected three positive numbers (m)")
        cells = np.maximum(np.ceil(half / cell_half - 1e-9), 1).astype(int)
        step = half / cells   # each cell's half side
        axes = [(-h + s * (2 * np.arange(c) + 1)) for h, s, c in zip(half, step, cells)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        centres.append(grid + centre)
        radii.append(np.full(len(grid), float(np.linalg.norm(step))))
    if not centres:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(centres), np.concatenate(radii)


def carried_body(task, problem: Problem) -> CarriedBody | None:
    """The graspable body of ``task`` the grasp takes: of its graspable bodies that a relation refers to, the one
    whose relation is tightest in position at the first held slice; None when the task has none (or no grasp)."""
    bodies = getattr(task, "bodies", None) or {}
    held = held_slices(problem.grasp, problem.L)
    names = [r.object for r in problem.relations]
    candidates = [n for n, b in bodies.items() if getattr(b, "graspable", False) and n in names]
    if not candidates or not held.any():
        return None
    g, D = int(np.flatnonzero(held)[0]), problem.kin.dim
    spread = {r.object: float(np.sum(r.var[g, :D])) for r in problem.relations if r.object in candidates}
    name = min(candidates, key=lambda n: spread[n])
    body = bodies[name]
    size = np.asarray(body.size, dtype=float)
    at = np.asarray(body.body_at, dtype=float) * size     # the body's centre in its frame
    return CarriedBody(name, tuple((at + np.asarray(c, float), np.asarray(h, float)) for c, h in body.boxes(size)))


def held_slices(grasp, L: int) -> np.ndarray:
    """(L,) bool: the slices at which the gripper holds (grasp probability ≥ 0.5); none without a grasp signal."""
    if grasp is None:
        return np.zeros(L, dtype=bool)
    return closed_slices(grasp)


def _tool_pose_at_grasp(problem: Problem, name: str, g: int) -> tuple[np.ndarray, np.ndarray]:
    """World tool pose (p, R) the skill asks for at slice ``g`` relative to ``name``: its relation's mean (the
    orientation from the problem's seed where the relation has none)."""
    rel = next((r for r in problem.relations if r.object == name), None)
    if rel is None:
        raise ConfigError(f"carried body {name!r}: no relation of the skill refers to it; expected one whose object "
                          f"is the graspable body (relations: {[r.object for r in problem.relations]})")
    D = problem.kin.dim
    mu = rel.mean[g, :D]
    p = rel.obj_p[g] + (rel.obj_R[g] @ mu if rel.frame == "object" else mu)
    if rel.dims == "pose" and rel.rot_mean_R is not None:
        R = rel.obj_R[g] @ rel.rot_mean_R[g] @ Rotation.from_rotvec(rel.mean[g, D:D + 3]).as_matrix()
    else:
        from .seeds import fused_seed

        R = problem.kin.evaluate(fused_seed(problem)[g:g + 1]).R[0]
    return np.asarray(p, float), np.asarray(R, float)


def gripper_activity(problem: Problem) -> np.ndarray | None:
    """(L, S) bool: which of the robot's spheres act at each slice from the gripper state the grasp signal gives
    (:func:`dbnimit.robots.spheres.gripper_masks`); None when every sphere always acts (no grasp signal, or a
    sphere table without gripper states)."""
    spheres = getattr(getattr(problem.kin, "chain", None), "collision_spheres", None)
    if problem.grasp is None or spheres is None or all(s == "any" for s in spheres.states):
        return None
    from ..robots.spheres import gripper_masks

    return gripper_masks(spheres, problem.grasp)


def with_carried(problem: Problem, body: CarriedBody | None = None, gripper: bool = True) -> Problem:
    """``problem`` with ``body``'s covering spheres riding on the tool while the grasp holds, and (``gripper``) the
    gripper's spheres acting by its state; the same problem when neither applies (point mode, no grasp)."""
    kin = problem.kin
    if kin.point or problem.grasp is None:
        return problem
    L = problem.L
    S = getattr(kin, "robot_spheres", len(kin.sphere_radii))
    active = gripper_activity(problem) if gripper else None
    held = held_slices(problem.grasp, L)
    if body is None or not held.any():
        if active is None:
            return problem
        return replace(problem, sphere_active=np.broadcast_to(active, (L, S)).copy())
    g = int(np.flatnonzero(held)[0])
    p, R = _tool_pose_at_grasp(problem, body.name, g)
    rel = next(r for r in problem.relations if r.object == body.name)
    world_p, world_R = rel.obj_p[g], rel.obj_R[g]
    centres, radii = covering_spheres(body.boxes)
    local = (R.T @ ((world_p + centres @ world_R.T) - p).T).T   # the body's spheres in the tool frame
    robot = np.ones((L, S), dtype=bool) if active is None else np.broadcast_to(active, (L, S)).copy()
    fingers, finger_radii = _fingers_on(kin, body, world_p, world_R, p, R)
    if len(finger_radii) and active is not None:   # the fingers where they rest on the body, not swept over their travel
        sweep = np.array([state == "closed" for state in kin.chain.collision_spheres.states[:S]])
        robot[np.ix_(held, sweep)] = False
    carrying = kin.with_tool_spheres(np.vstack([fingers, local]), np.concatenate([finger_radii, radii]))
    riding = np.repeat(held[:, None], len(finger_radii) + len(radii), axis=1)
    mask = np.concatenate([robot, riding], axis=1)
    return replace(problem, kin=carrying, sphere_active=mask, carried=(body.name, g, len(radii)))


def _fingers_on(kin, body: CarriedBody, world_p, world_R, p, R) -> tuple[np.ndarray, np.ndarray]:
    """The gripper's finger spheres (tool frame) at the opening the held ``body`` gives them (its width across the
    fingers at the grasp, :mod:`dbnimit.robots.opening`); none where the robot's table cannot place its fingers."""
    from ..errors import RobotModelError
    from ..robots.opening import closed_tool_spheres, object_widths

    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    corners = np.vstack([np.asarray(c, float) + signs * np.asarray(h, float) for c, h in body.boxes])
    tool = (R.T @ ((world_p + corners @ np.asarray(world_R).T) - p).T).T
    try:
        return closed_tool_spheres(kin.chain, *object_widths(tool))
    except RobotModelError:      # no profiled gripper, no widths line or no finger column: no fingers to place
        return np.zeros((0, 3)), np.zeros(0)
