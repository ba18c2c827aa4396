"""Checks before work: a scene against the skill and the robot, demonstrations for units, a plan
for what the simulator can execute (docs/errors.md, "Checks before work").

Each check raises a :class:`~dbnimit.errors.DbnimitError` subclass whose message names the file,
the key and what was expected, before any inference or simulation starts: an input that would
otherwise give a plan of 1831 s, an NLL of 4.6e10 or a simulation that never ends fails in a
fraction of a second instead. The commands call them; the library functions stay permissive.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import DataError, SceneError
from .task_checks import off_table

__all__ = ["check_scene", "check_room_for_the_task", "task_rooms", "check_demonstrations", "check_plan",
           "load_plan_checked", "reach_sphere", "stale_demonstrations",
           "MAX_POSITION_M", "MAX_TIME_STEP_S", "MAX_ALIGNED_SAMPLES", "MAX_DURATION_S", "MAX_PLAN_SECONDS", "REACH_SLACK_M",
           "GRASP_ROOM_M", "APPROACH_ROOM_M",
           "TABLE_TOLERANCE_M"]

MAX_POSITION_M = 5.0
"""Largest coordinate (m) of a demonstration for a robot task: a robot's workspace is about a metre;
a value beyond this is almost surely in millimetres."""
MAX_TIME_STEP_S = 1.0
"""Largest median time step (s) of a demonstration: recordings run at 5–50 Hz; beyond a second the
time stamps are almost surely in milliseconds."""
MAX_ALIGNED_SAMPLES = 6000
"""Most samples per demonstration when the task aligns them: DTW holds a T × T cost matrix
(6000 samples: 290 MB per matrix; 50 000 would need 20 GB)."""
MAX_DURATION_S = 3600.0
"""Longest demonstration or skill (s)."""
MAX_PLAN_SECONDS = 600.0
"""Longest plan ``dbnimit simulate`` executes (s of simulated time; the thesis tasks take 10–40 s)."""
REACH_SLACK_M = 0.02
"""How far (m) beyond the reach sphere an object may be before it counts as out of reach."""
TABLE_TOLERANCE_M = 0.01
"""How far (m) below the table top an object's position may be (a target marker lies on it)."""
GRASP_ROOM_M = 0.02
"""Room (m) beside an object to be grasped, and beside the place it is put, that no obstacle may take: the fingers
close around it there."""
APPROACH_ROOM_M = 0.10
"""Room (m) over an object to be grasped, and over its place, that no obstacle may take: the hand comes down over
it and leaves (the demonstrators approach and leave from 10 cm above)."""


def _unit_hint(value: float, kind: str) -> str:
    """The likely wrong unit of an out-of-range position or time, for the message."""
    if kind == "position":
        return " (in millimetres? dbnimit expects metres)" if value > 100 else " (in centimetres? dbnimit expects metres)"
    return " (in milliseconds? dbnimit expects seconds)"


# ---------------------------------------------------------------------------------- demonstrations
def check_demonstrations(task: Any, demos: Sequence[Any], sources: Sequence[str | os.PathLike] | None = None) -> None:
    """Each demonstration in seconds (median step <= 1 s) and, for a robot task, in metres (|p| <= 5 m)."""
    for k, demo in enumerate(demos):
        src = str(sources[k]) if sources is not None and k < len(sources) else demo.name
        steps = np.diff(np.asarray(demo.t, dtype=float))
        median = float(np.median(steps))
        if median > MAX_TIME_STEP_S:
            raise DataError(f"{src}: t: expected seconds (a median time step of at most {MAX_TIME_STEP_S:g} s), got a "
                            f"median step of {median:g}{_unit_hint(median, 'time')}")
        if demo.duration > MAX_DURATION_S:
            raise DataError(f"{src}: t: expected a demonstration of at most {MAX_DURATION_S:g} s, got {demo.duration:g} s"
                            f"{_unit_hint(demo.duration, 'time')}")
        aligns = task is not None and getattr(getattr(task, "alignment", None), "method", "none") != "none"
        if aligns and demo.length > MAX_ALIGNED_SAMPLES:
            raise DataError(f"{src}: t: expected at most {MAX_ALIGNED_SAMPLES} samples (alignment compares every pair "
                            f"of samples), got {demo.length}; resample the demonstration (e.g. to 50 Hz)")
        if task is not None and getattr(task, "is_point", False):
            continue   # a free point has no physical scale to check against
        trajectories = [("effector.position", demo.effector.position)] + [
            (f"objects.{name}.position", tr.position) for name, tr in demo.objects.items()]
        for key, p in trajectories:
            largest = float(np.max(np.abs(p))) if np.size(p) else 0.0
            if largest > MAX_POSITION_M:
                raise DataError(f"{src}: {key}: expected metres (coordinates within {MAX_POSITION_M:g} m of the robot's "
                                f"base), got {largest:g}{_unit_hint(largest, 'position')}")


def stale_demonstrations(folder: str | os.PathLike) -> list[Path]:
    """Demonstration files in ``folder`` not written together with the others (by the last
    :func:`dbnimit.save_demonstrations` into it, per its manifest); empty without a manifest."""
    from .demonstration import written_together

    folder = Path(folder)
    listed = written_together(folder)
    if listed is None:
        return []
    return [p for p in sorted(folder.glob("*.npz")) if p.name not in listed]


# ------------------------------------------------------------------------------------------- scene
def reach_sphere(chain: Any) -> tuple[np.ndarray, float]:
    """A sphere every reachable tip position lies in: centre the first joint's origin, radius the
    summed distances between consecutive joint origins and the tip (triangle inequality)."""
    q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    state = chain.state(q[None], spheres=False)
    points = np.vstack([state.joint_origins[0], state.tip[0][:3, 3][None]])
    return points[0].copy(), float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _chain_of(robot: Any) -> Any:
    """The robot chain of a skill's task, or None for a point robot."""
    if robot is None or robot == "point":
        return None
    if hasattr(robot, "fk"):
        return robot
    from . import robots

    return robots.load(robot)


def check_scene(skill: Any, context: Any, start: Any, source: str | os.PathLike, robot: Any = None) -> None:
    """The scene file's context fits the skill and the robot before any solving (SceneError naming the key):
    the task matches, every object a relation needs is there, each is within the robot's reach, above the
    table and outside every obstacle, and start_q has one angle per joint inside the joint range."""
    src = str(source)
    task = skill.task
    if context.task != task.name:
        raise SceneError(f"{src}: task: expected {task.name!r} (the skill's task), got {context.task!r}; "
                         f"this scene is for another task")
    named = robot if isinstance(robot, str) else task.robot
    scene = context.scene(start, robot=None if named == "point" else named)   # "home": the skill's robot's
    needed = [r.object for r in skill.relations if r.object != "effector"]
    missing = [n for n in dict.fromkeys(needed) if n not in scene.objects]
    if missing:
        raise SceneError(f"{src}: objects: expected {', '.join(map(repr, missing))} (needed by the skill's relations), "
                         f"the scene has {', '.join(sorted(context.objects)) or 'none'}")
    for i, ob in enumerate(context.obstacles):
        if np.shape(ob.center) != (3,):
            raise SceneError(f"{src}: obstacles[{i}].center: expected [x, y, z], got {np.asarray(ob.center).tolist()}")
    chain = _chain_of(robot if robot is not None else task.robot)
    spec = getattr(context, "spec", None)
    table = spec.layout.table if spec is not None and spec.layout is not None else None
    if table is not None:
        for name, (p, _) in context.objects.items():
            if p[2] < table.top - TABLE_TOLERANCE_M:
                raise SceneError(f"{src}: objects.{name}.position: expected a point on or above the table "
                                 f"(top at z = {table.top:g} m), got z = {p[2]:g} m")
            if name in spec.bodies and spec.bodies[name].placement.on == "table":
                from scipy.spatial.transform import Rotation

                from .execution.contexts import body_pose

                centre, quat = body_pose(context, name)
                off = off_table(table, centre, np.abs(Rotation.from_quat(quat).as_matrix()) @ (context.size(name) / 2))
                if off:
                    raise SceneError(f"{src}: objects.{name}.position: expected {name!r} {off}")
    _check_not_inside_obstacles(context, src)
    check_room_for_the_task(context, src, chain, scene.start_q)
    if chain is None:
        return
    _check_reach(skill, scene, chain, src)
    _check_start(scene, chain, src)


def _check_not_inside_obstacles(context: Any, src: str) -> None:
    """No object's position inside an obstacle (a surface with a forbidden region, the whiteboard's patch, is
    where the tool wipes: exempt)."""
    from .geometry import signed_distance

    exempt = context.forbidden[0] if getattr(context, "forbidden", None) else None
    for name, (p, _) in context.objects.items():
        if name == exempt:
            continue
        for i, ob in enumerate(context.obstacles):
            sd, _ = signed_distance(ob, np.asarray(p, dtype=float)[None])
            if float(sd[0]) < 0.0:
                kind = type(ob).__name__.lower()
                raise SceneError(f"{src}: objects.{name}.position: expected a point outside every obstacle, got "
                                 f"{np.round(p, 4).tolist()} inside obstacles[{i}] ({kind}, {-float(sd[0]) * 100:.1f} cm deep)")


def _within_nodes(node: Any) -> list[dict]:
    """The parameters of every ``within`` predicate of a success tree that names a target object (``of``)."""
    from .predicates import named

    return [p for p in named(node, "within") if isinstance(p.get("of"), str) and p["of"] != "start"]


def task_rooms(context: Any) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The room the task needs free of obstacles, as boxes (what, centre (3,), rotation (3, 3), half extents (3,),
    and the object's own box centre and half extents):
    around each object the gripper is to take where it stands and around the place a ``within`` predicate puts it
    (the object standing there on the table, as it stood at its start), each box grown by GRASP_ROOM_M on its four
    sides (the fingers close around it) and by APPROACH_ROOM_M over its top (the hand comes down and leaves)."""
    from scipy.spatial.transform import Rotation

    from .execution.contexts import body_pose

    spec = getattr(context, "spec", None)
    if spec is None or not spec.bodies:
        return []
    boxes: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
    for name, body in spec.bodies.items():
        if body.graspable and name in context.objects:
            centre, quat = body_pose(context, name)
            boxes.append((f"{name!r} where it stands (the gripper takes it there)", np.asarray(centre, float),
                          Rotation.from_quat(quat).as_matrix(), context.size(name) / 2))
    table = spec.layout.table if spec.layout is not None else None
    if spec.success is not None and table is not None:
        for p in _within_nodes(spec.success.tree):
            obj, target = p["object"], p["of"]
            if obj not in context.objects or obj not in spec.bodies:
                continue
            _, quat = body_pose(context, obj)
            R = Rotation.from_quat(quat).as_matrix()
            half = context.size(obj) / 2
            at = context.position(target)
            standing = np.array([at[0], at[1], table.top + float((np.abs(R) @ half)[2])])
            boxes.append((f"{obj!r} put on {target!r} (success: within)", standing, R, half))
    rooms = []
    for what, centre, R, half in boxes:
        up = int(np.argmax(np.abs(R[2])))                      # the object's axis nearest the world's vertical
        grow = np.full(3, GRASP_ROOM_M)
        grow[up] = 0.0
        lift = np.zeros(3)
        lift[up] = 0.5 * APPROACH_ROOM_M * np.sign(R[2, up])   # the room over the top, not under the table
        room_half = half + grow
        room_half[up] += 0.5 * APPROACH_ROOM_M
        rooms.append((what, centre + R @ lift, R, room_half, centre, half))
    return rooms


def check_room_for_the_task(context: Any, src: str, robot: Any = None, start_q: Any = None) -> None:
    """A scene the task cannot be done in is refused before solving (SceneError naming the obstacle and why): an
    obstacle in the room the task needs (:func:`task_rooms`: in or beside an object the gripper is to take, over
    it, at or over the place it is to be put), or, given the ``robot`` (a name or chain) and its ``start_q``,
    around the start configuration (an obstacle into one of the robot's collision spheres there)."""
    from .geometry import box_points, distances

    obstacles = list(getattr(context, "obstacles", ()) or ())
    if not obstacles:
        return
    for what, centre, R, half, body_centre, body_half in task_rooms(context):
        sd = distances(obstacles, box_points(half) @ R.T + centre)[0]          # (P, O)
        depth = -sd.min(axis=0)
        for i in np.flatnonzero(depth > 0.0):
            kind = type(obstacles[i]).__name__.lower()
            into = float(-distances([obstacles[i]], box_points(body_half) @ R.T + body_centre)[0].min())
            where_ = "into the object's box" if into > 0.0 else (
                f"into the room the gripper needs ({GRASP_ROOM_M * 100:g} cm beside it, {APPROACH_ROOM_M * 100:g} cm "
                f"over it)")
            raise SceneError(f"{src}: obstacles[{i}]: expected room for {what}, got a {kind} "
                             f"{max(into, depth[i]) * 100:.1f} cm {where_}: the task cannot be done in this scene")
    chain = _chain_of(robot)
    if chain is None or start_q is None:
        return
    q = np.asarray(start_q, dtype=float)
    if q.shape != (chain.n,):
        return                                       # check_scene reports a start of the wrong size
    centers = np.asarray(chain.sphere_centers(q), float)
    radii = np.asarray(chain.sphere_radii, float)
    sd = distances(obstacles, centers)[0] - radii[:, None]                     # (S, O)
    from .execution.reach import open_gripper

    sd[~open_gripper(chain)] = np.inf                      # every run starts with the gripper open
    s, i = np.unravel_index(int(np.argmin(sd)), sd.shape)
    if sd[s, i] < 0.0:
        kind = type(obstacles[i]).__name__.lower()
        links = getattr(chain.collision_spheres, "links", None)
        link = f" of link {links[s]!r}" if links is not None else ""
        raise SceneError(f"{src}: obstacles[{i}]: expected the robot's start configuration clear of it, got a {kind} "
                         f"{-sd[s, i] * 100:.1f} cm into {chain.name}'s collision sphere {s}{link} at start_q: "
                         f"the task cannot be done in this scene")


def _check_reach(skill: Any, scene: Any, chain: Any, src: str) -> None:
    """Each related object close enough that the learned offsets bring the tip into the reach sphere."""
    center, radius = reach_sphere(chain)
    for rel in skill.relations:
        if rel.object == "effector" or rel.object not in scene.objects:
            continue
        positions = np.asarray(scene.objects[rel.object].position, dtype=float)
        nearest = float(np.min(np.linalg.norm(positions - center, axis=1)))
        offset = float(np.min(np.linalg.norm(np.asarray(rel.position_mean, dtype=float), axis=1)))
        if nearest - offset > radius + REACH_SLACK_M:
            raise SceneError(f"{src}: objects.{rel.object}.position: expected a point within the reach of "
                             f"{chain.name} ({radius:.2f} m around {np.round(center, 3).tolist()}, plus the learned "
                             f"{offset:.2f} m offset), got one {nearest:.2f} m away")


def _check_start(scene: Any, chain: Any, src: str) -> None:
    """start_q: one angle per joint, inside the joint range (1e-6 rad tolerance)."""
    q = scene.start_q
    if q is None:
        return
    q = np.asarray(q, dtype=float)
    if q.shape != (chain.n,):
        raise SceneError(f"{src}: start_q: expected {chain.n} joint angles for {chain.name}, got {q.size}")
    lower, upper = np.asarray(chain.lower, float), np.asarray(chain.upper, float)
    bad = np.flatnonzero((q < lower - 1e-6) | (q > upper + 1e-6))
    if bad.size:
        j = int(bad[0])
        raise SceneError(f"{src}: start_q[{j}]: expected an angle inside {chain.name}'s joint range "
                         f"[{lower[j]:.3g}, {upper[j]:.3g}] rad, got {q[j]:g}")


# -------------------------------------------------------------------------------------------- plan
def load_plan_checked(path: str | os.PathLike, chain: Any = None) -> Any:
    """:func:`dbnimit.execution.plan_io.load_plan` with every malformed field a DataError naming the file
    (a JSON list as metadata, a scalar ``t``, missing keys), then :func:`check_plan`."""
    from .errors import DbnimitError
    from .execution.plan_io import load_plan

    try:
        plan = load_plan(path)
    except DbnimitError:
        raise
    except (KeyError, TypeError, AttributeError, IndexError, ValueError) as exc:
        raise DataError(f"{path}: not a valid dbnimit plan file ({type(exc).__name__}: {exc})") from None
    check_plan(plan, path, chain)
    return plan


def check_plan(plan: Any, source: str | os.PathLike, chain: Any = None) -> None:
    """A plan the simulator can execute: finite, increasing time of at most MAX_PLAN_SECONDS, finite q of
    one angle per joint (DataError naming the file and field)."""
    src = str(source)
    t = np.asarray(plan.t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise DataError(f"{src}: t: expected at least 2 finite time stamps, got {t.size if t.ndim == 1 else t.shape}")
    if np.any(np.diff(t) < 0):
        i = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise DataError(f"{src}: t: expected non-decreasing time, t[{i + 1}] = {t[i + 1]:g} < t[{i}] = {t[i]:g}")
    duration = float(t[-1] - t[0])
    if duration > MAX_PLAN_SECONDS:
        raise DataError(f"{src}: t: expected a plan of at most {MAX_PLAN_SECONDS:g} s, got {duration:g} s"
                        f"{_unit_hint(duration, 'time') if duration > 10 * MAX_PLAN_SECONDS else ''}")
    if plan.q is None:
        raise DataError(f"{src}: q: expected the joint trajectory (a plan for a robot, not a point)")
    q = np.asarray(plan.q, dtype=float)
    if q.ndim != 2 or q.shape[0] != t.size:
        raise DataError(f"{src}: q: expected shape ({t.size}, n), got {q.shape}")
    if not np.all(np.isfinite(q)):
        row, col = (int(v) for v in np.argwhere(~np.isfinite(q))[0])
        raise DataError(f"{src}: q: expected finite joint angles, found {q[row, col]} at slice {row}, joint {col}")
    if chain is not None and q.shape[1] != chain.n:
        raise DataError(f"{src}: q: expected {chain.n} joint angles per slice for {chain.name}, got {q.shape[1]}")
    grasp = plan.extras.get("grasp") if isinstance(plan.extras, dict) else None
    if grasp is not None:
        g = np.asarray(grasp, dtype=float)
        if g.shape != (t.size,) or not np.all(np.isfinite(g)):
            raise DataError(f"{src}: grasp: expected {t.size} finite probabilities, got shape {g.shape}")
