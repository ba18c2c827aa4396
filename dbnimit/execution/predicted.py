"""The task's outcome predicted from a plan alone: the task file's success predicates evaluated on the motion the plan
describes, before anything is simulated.

A plan says more than "the rows are met": it says where the tool goes, when the gripper closes and opens, and so
where a grasped object is carried and let go. :func:`kinematic_execution` turns that into an
:class:`~dbnimit.execution.execute.Execution` built from kinematics only — the tool frame from forward kinematics at
every slice; at a closing of the learned grasp the nearest graspable object is taken when the tool frame is inside
its box (widened by :data:`GRASP_REACH`), then carried rigidly; at the opening it falls from where it is let go
onto what is under it, by rigid-body physics (:func:`dropped`: the scene's bodies without the robot in PyBullet, the
simulator's own, for :data:`DROP_SECONDS`): a box let go 6.7 cm above the target 12° tilted lands 2.3 cm off it in
the simulator and 2.8 cm by this fall, where a fall straight down and a turn about its lowest edge put it 1.4 cm
off. Past its tipping angle
(:func:`_settled`: the edge it leans to) it lands on its side (a box carried at 45° around a sphere and let go lies
on its side 3 cm off the target: no success is predicted for it); objects not held stay
where they stand; the robot's clearance is its collision-sphere model's, and a carried object's surface counts
against the obstacles too. :func:`predict` evaluates the same predicate tree on it that
:func:`dbnimit.execution.success.evaluate` evaluates on a simulation, so "the box is released 3 cm beside the
target" is known from the plan (docs/inference.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry import box_points, distances
from .contexts import Context, body_pose
from .execute import Execution, grasp_switches, graspable

__all__ = ["Prediction", "kinematic_execution", "predict", "context_for", "dropped", "GRASP_REACH", "DROP_SECONDS"]

#: How far (m) outside an object's box the tool frame may be when the gripper closes and still grasp it (the jaws
#: reach ~1 cm past the tool frame; the simulator attaches an object both fingers touch within 5 mm).
GRASP_REACH = 0.01

#: How long (s) a let-go object falls and settles in :func:`dropped` (a box let go 7 cm up is still in 0.3 s).
DROP_SECONDS = 1.0

#: Surface samples per box edge of a carried object (its clearance to the obstacles while held).
_SAMPLES = 5


@dataclass(frozen=True)
class Prediction:
    """``success`` of the task's predicates on the plan's kinematics (None: the task declares no success
    predicates, or the scene lacks a body they need), ``failed`` what would not hold, ``metrics`` the predicted
    quantities (the task's metric among them), ``release`` (object, slice) of every predicted release."""

    success: bool | None
    failed: list[str] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    releases: list[tuple[str, int]] = field(default_factory=list)

    def __str__(self) -> str:
        if self.success is None:
            return "not predicted"
        return "success" if self.success else "fails: " + "; ".join(self.failed)


def context_for(task, scene) -> Context | None:
    """A simulator context for ``task`` from a :class:`dbnimit.Scene` (bodies where the scene puts their frames, the
    task's sizes and orientations where the scene gives none); None when the task has no simulated scene or the
    scene lacks one of its bodies."""
    if task is None or not getattr(task, "simulated", False):
        return None
    objects = {}
    for name, body in task.bodies.items():
        obj = scene.objects.get(name)
        if obj is None:
            return None
        position = np.asarray(obj.position[0], float)
        if position.shape != (3,):
            return None
        quat = np.asarray(obj.orientation[0], float) if obj.orientation is not None else \
            np.asarray(body.placement.orientation, float)
        objects[name] = (position, quat)
    return Context(task.name, objects, obstacles=tuple(scene.obstacles), spec=task)


def _box_of(context: Context, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, rotation (3, 3) and half extents of body ``name``'s bounding box in ``context``."""
    centre, quat = body_pose(context, name)
    return np.asarray(centre, float), Rotation.from_quat(quat).as_matrix(), context.size(name) / 2


def _support_top(context: Context, name: str, xy: np.ndarray, bottom: float, placed: dict[str, np.ndarray]) -> float:
    """Height of the highest support under ``xy`` whose top is at or below ``bottom`` (the released object's centre:
    an object let go a few mm into the table rests on it): the table top where the table is, another body's top where
    its box covers ``xy`` (bodies already placed by ``placed`` centre), else the floor (0)."""
    spec = context.spec
    best = 0.0
    table = spec.layout.table if spec.layout is not None else None
    if table is not None:
        c, h = np.asarray(table.center, float)[:2], np.asarray(table.size, float)[:2] / 2
        if np.all(np.abs(xy - c) <= h) and table.top <= bottom + 1e-6:
            best = max(best, float(table.top))
    for other, body in spec.bodies.items():
        if other == name or not body.collides:
            continue
        centre, R, _ = _box_of(context, other)
        centre = placed.get(other, centre)
        for offset, half in body.boxes(context.size(other)):   # a compound body's parts (a bin's floor and walls)
            part = centre + R @ np.asarray(offset, float)
            extent = np.abs(R) @ np.asarray(half, float)
            top = float(part[2] + extent[2])
            if np.all(np.abs(xy - part[:2]) <= extent[:2]) and top <= bottom + 1e-6:
                best = max(best, top)
    return best


def _settled(centre: np.ndarray, R: np.ndarray, half: np.ndarray, top: float
             ) -> tuple[np.ndarray, np.ndarray, tuple[float, float] | None]:
    """Where a box (centre, rotation R, half extents) let go above a support at height ``top`` comes to rest: it
    drops straight down onto the edge it leans to and turns about that edge — back onto its face when its centre of
    mass is over the edge (a rigid turn about that edge), onto its side past its tipping angle.
    Returns the centre and rotation at rest and, when it tipped over, (tilt, tipping angle) in degrees."""
    up = np.array([0.0, 0.0, 1.0])
    a = int(np.argmax(np.abs(R.T @ up)))                 # the box axis nearest the vertical: the face it lands on
    axis = R[:, a] * np.sign(R[:, a] @ up)
    tilt = float(np.arccos(np.clip(axis @ up, -1.0, 1.0)))
    lean = axis - (axis @ up) * up                        # where its top leans, horizontally
    drop = float((np.abs(R) @ half)[2])
    centre = np.array([centre[0], centre[1], top + drop])
    if tilt < 1e-6 or np.linalg.norm(lean) < 1e-9:
        return centre, R, None
    lean /= np.linalg.norm(lean)
    local = R.T @ lean                                    # the lean in the box frame: the edge it pivots on
    local[a] = 0.0
    support = float(np.abs(local) @ half) / max(float(np.linalg.norm(local)), 1e-12)
    limit = float(np.arctan2(support, half[a]))
    local_corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    face = local_corners[local_corners[:, a] * np.sign(R[:, a] @ up) < 0] @ R.T + centre   # the face it lands on
    reach = (face - centre) @ lean
    # the edge (or corner) of that face farthest along the lean: its lowest, however slight the tilt (picked by
    # height, a 0.1° tilt left all four corners of a 5 cm face within tolerance and the face's middle as the pivot)
    pivot = face[reach >= reach.max() - 1e-4].mean(axis=0)
    if tilt <= limit:   # its centre of mass over that edge: it falls back onto its face, turning about the edge
        fall = Rotation.from_rotvec(-np.cross(up, lean) / np.linalg.norm(np.cross(up, lean)) * tilt).as_matrix()
        R_flat = fall @ R
        landed = np.array([0.0, 0.0, top - pivot[2]])     # dropped until the edge touches the support
        rest = pivot + landed + fall @ (centre - pivot)
        rest[2] = top + float((np.abs(R_flat) @ half)[2])
        return rest, R_flat, None
    turn = Rotation.from_rotvec(np.cross(up, lean) / np.linalg.norm(np.cross(up, lean)) * (np.pi / 2 - tilt))
    R_rest = turn.as_matrix() @ R
    rest = pivot + half[a] * lean
    rest[2] = top + float((np.abs(R_rest) @ half)[2])
    return rest, R_rest, (float(np.degrees(tilt)), float(np.degrees(limit)))


def dropped(context: Context, name: str, centre: np.ndarray, R: np.ndarray, others: dict[str, np.ndarray]
            ) -> tuple[np.ndarray, np.ndarray]:
    """Where body ``name`` let go at rest at (``centre``, ``R``) comes to rest: the scene of ``context`` (table, bodies
    at ``others``' poses (7,), obstacles; no robot) in PyBullet with the simulator's own bodies and timestep, the body
    falling for :data:`DROP_SECONDS`. Returns its centre (3,) and rotation (3, 3)."""
    from ..sim import World
    from .execute import build_world

    with World(robot=None) as world:
        build_world(world, context)
        for other, pose in others.items():
            if other in world.body_names and not context.spec.bodies[other].fixed:
                world.set_object_pose(other, (pose[:3], pose[3:]))
        world.set_object_pose(name, (np.asarray(centre, float), Rotation.from_matrix(R).as_quat()))
        world.step(int(round(DROP_SECONDS / world.timestep)))
        p, q = world.object_pose(name)
    return np.asarray(p, float), Rotation.from_quat(q).as_matrix()


def _carried_gap(context: Context, shapes: list, spans: list[tuple[str, int, int]],
                 poses: dict[str, np.ndarray]) -> np.ndarray:
    """(L,) m: the carried object's smallest signed distance to ``shapes`` (obstacles, or a body's Box) while it is
    held (``spans``: (object, first slice, end) of every carry; ``poses`` its poses), from its box's surface
    samples; inf elsewhere."""
    L = len(next(iter(poses.values())))
    gap = np.full(L, np.inf)
    for name, start, end in spans:
        if end <= start:
            continue
        local = box_points(context.size(name) / 2, _SAMPLES, surface=True)
        R = Rotation.from_quat(poses[name][start:end, 3:]).as_matrix()
        pts = np.einsum("kij,pj->kpi", R, local) + poses[name][start:end, None, :3]
        sd, _ = distances(shapes, pts.reshape(-1, 3))
        gap[start:end] = np.minimum(gap[start:end], sd.min(axis=1).reshape(end - start, -1).min(axis=1))
    return gap


def kinematic_execution(context: Context, t: np.ndarray, Q: np.ndarray, tip: np.ndarray, grasp: np.ndarray | None,
                        robot_clearance: np.ndarray, sphere_centers: np.ndarray | None = None,
                        sphere_radii: np.ndarray | None = None) -> Execution:
    """The :class:`Execution` a plan describes (module docstring): ``tip`` (L, 4, 4) world_T_tool per slice,
    ``grasp`` (L,) the learned probability that the gripper is closed, ``robot_clearance`` (L,) the collision-sphere
    model's clearance to the obstacles (sweep included), ``sphere_centers`` (L, S, 3) / ``sphere_radii`` (S,) for the
    robot's distance to each body."""
    L = len(Q)
    names = list(context.spec.bodies)
    poses = {n: np.tile(np.concatenate(body_pose(context, n)), (L, 1)) for n in names}
    events: list[dict[str, Any]] = []
    held: tuple[str, np.ndarray, int] | None = None
    held_spans: list[tuple[str, int, int]] = []   # (object, first slice, end) of every carry
    obstacles = list(context.obstacles)
    placed: dict[str, np.ndarray] = {}
    topples: list = []
    switches = grasp_switches(grasp) if grasp is not None else []
    for index, closes in switches + [(L, None)]:
        if held is not None:   # carried rigidly from the slice it was taken up to this switch
            name, tip_T_obj, start = held
            held_spans.append((name, start, min(index + 1, L)))
            for k in range(start, min(index + 1, L)):
                T = tip[k] @ tip_T_obj
                poses[name][k] = np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()])
        if closes is None:
            break
        if closes and held is None:
            candidates = graspable(context)
            if candidates:
                p = tip[index][:3, 3]
                name = min(candidates, key=lambda n: float(np.linalg.norm(poses[n][index, :3] - p)))
                centre, quat = poses[name][index, :3], poses[name][index, 3:]
                R = Rotation.from_quat(quat).as_matrix()
                inside = np.abs(R.T @ (p - centre)) <= context.size(name) / 2 + GRASP_REACH
                ok = bool(np.all(inside))
                events.append({"time": float(t[index]), "slice": int(index), "action": "grasp", "object": name,
                               "ok": ok})
                if ok:
                    obj = np.eye(4)
                    obj[:3, :3], obj[:3, 3] = R, centre
                    held = (name, np.linalg.inv(tip[index]) @ obj, index)
        elif not closes and held is not None:
            name = held[0]
            held = None
            events.append({"time": float(t[index]), "slice": int(index), "action": "release", "object": name,
                           "ok": True})
            centre, quat = poses[name][index, :3], poses[name][index, 3:]
            R = Rotation.from_quat(quat).as_matrix()
            half = context.size(name) / 2
            top = _support_top(context, name, centre[:2], centre[2], placed)   # pressed into it: on it
            flat, R_flat, tipped = _settled(centre, R, half, top)
            if tipped is None:     # it lands on its face: where, the fall decides (it slides and turns from high up)
                low = float((np.abs(R) @ half)[2])
                start = np.array([centre[0], centre[1], max(float(centre[2]), top + low)])
                rest, R = dropped(context, name, start, R, {n: poses[n][index] for n in names if n != name})
            else:
                rest, R = flat, R_flat
            if tipped is not None:
                topples.append((*tipped, name, int(index)))
            placed[name] = rest
            poses[name][index + 1:] = np.concatenate([rest, Rotation.from_matrix(R).as_quat()])
    carried_clear = _carried_gap(context, obstacles, held_spans, poses) if obstacles else np.full(L, np.inf)
    body_distance, carried_distance = {}, {}
    from ..scene import Box

    grasped = {e["object"] for e in events if e["action"] == "grasp"}
    for n in names:
        if not context.spec.bodies[n].collides:
            continue
        centre, R, half = _box_of(context, n)
        box = Box(center=centre, half_extents=half, orientation=Rotation.from_matrix(R).as_quat())
        if sphere_centers is not None and sphere_radii is not None:
            sd, _ = distances([box], sphere_centers.reshape(-1, 3))
            per = (sd[:, 0].reshape(sphere_centers.shape[:2]) - np.asarray(sphere_radii)[None, :]).min(axis=1)
            body_distance[n] = np.full(L, np.inf) if n in grasped else per   # the grasped object is meant to be touched
        if n not in grasped:
            carried_distance[n] = _carried_gap(context, [box], held_spans, poses)
    ex = Execution(task=context.task, context=context, t=np.asarray(t, float), q=np.asarray(Q, float),
                   tip=np.asarray(tip, float), objects=poses, events=events,
                   obstacle_distance=np.minimum(np.asarray(robot_clearance, float), carried_clear),
                   collisions=[], body_distance=body_distance, carried_distance=carried_distance)
    ex.toppled = topples   # (tilt deg, tipping angle deg, object, release sample) of every release that tips over
    return ex


def predict(context: Context | None, t: np.ndarray, Q: np.ndarray, tip: np.ndarray, grasp: np.ndarray | None,
            robot_clearance: np.ndarray, sphere_centers: np.ndarray | None = None,
            sphere_radii: np.ndarray | None = None) -> Prediction:
    """The task file's success predicates on :func:`kinematic_execution` (a :class:`Prediction`; ``success`` None
    without a context or success predicates)."""
    if context is None or context.spec is None or getattr(context.spec, "success", None) is None:
        return Prediction(None)
    from ..predicates import evaluate_tree

    ex = kinematic_execution(context, t, Q, tip, grasp, robot_clearance, sphere_centers, sphere_radii)
    verdict = evaluate_tree(ex, context.spec.success.tree)
    releases = [(e["object"], e["slice"]) for e in ex.events if e["action"] == "release"]
    metrics = {k: v for k, v in verdict.metrics.items() if isinstance(v, (bool, int, float, str)) or v is None}
    # where a let-go object comes to rest after it tips over is not what the plan decides: no success is predicted
    failed = list(verdict.failed) + [f"{name} let go {tilt:.0f}° tilted at {ex.t[k]:.1f} s (tips over past "
                                     f"{limit:.0f}°)" for tilt, limit, name, k in ex.toppled]
    return Prediction(bool(verdict.ok) and not ex.toppled, failed, metrics, releases)
