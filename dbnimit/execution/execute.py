"""Run a Plan on the simulated robot: build the context's world, follow q, grasp where the skill says.

The joint trajectory is cut where the learned grasp probability crosses 0.5 (thesis §5.2: the
grasp is one more learned signal); each piece is followed within the robot's velocity and
acceleration limits, each interval timed on its own (:mod:`dbnimit.execution.timing`), and at a crossing upwards the
gripper closes on the nearest graspable object (:meth:`World.grasp`), at a crossing downwards it
opens. Every few physics steps the joint angles, the tip pose, the objects' poses and the robot's
distance to the obstacles and to each body are logged for :mod:`dbnimit.execution.success`. The
world is built from the task file's bodies and table (:func:`build_world`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, DataError
from ..grasping import grasp_switches
from .contexts import Context, body_pose
from .timing import MAX_WAYPOINT_STEP, retime_intervals, split_path

__all__ = ["Execution", "execute", "build_world", "grasp_switches", "graspable", "default_camera"]


def graspable(context: Context) -> tuple[str, ...]:
    """The objects the gripper may close on: the bodies the task file marks ``graspable``."""
    return tuple(name for name, body in context.spec.bodies.items() if body.graspable)


@dataclass
class Execution:
    """What happened in the simulator: logged every ``log_every`` physics steps.

    ``t`` (K,) s; ``q`` (K, n); ``tip`` (K, 4, 4) world_T_tip; ``objects[name]`` (K, 7) position +
    xyzw; ``events`` the grasp/release attempts; ``obstacle_distance`` (K,) the robot's smallest
    signed distance to any obstacle (inf without obstacles); ``collisions`` (robot link, body)
    pairs seen touching an obstacle; ``frames`` the recorded images (if a camera was given).
    """

    task: str
    context: Context
    t: np.ndarray
    q: np.ndarray
    tip: np.ndarray
    objects: dict[str, np.ndarray]
    events: list[dict[str, Any]]
    obstacle_distance: np.ndarray
    collisions: list[tuple[str, str]]
    frames: list[np.ndarray] = field(default_factory=list)
    body_distance: dict[str, np.ndarray] = field(default_factory=dict)
    """(K,) m per body: the robot's smallest signed distance to it (inf beyond 0.3 m)."""
    carried_distance: dict[str, np.ndarray] = field(default_factory=dict)
    """(K,) m per body: the held object's smallest signed distance to it (inf while nothing is held, for the held
    object itself and beyond 0.3 m): what the carried object touches (``no_contact`` with ``carried: true``)."""
    seconds: float = 0.0
    slice_times: np.ndarray | None = None
    """(L,) s: when the executed motion passed each plan slice (NaN for slices skipped after a release).
    The grasp switches at these slices, not at plan time: execution pauses to settle and close the gripper."""
    limit_excess: float = 0.0
    """rad: how far the plan went past the robot's joint range at worst; the controller clips the command to the
    range (as a real one would), so a non-zero value means the robot did not follow the plan there."""
    tool_deviation: np.ndarray | None = None
    """(L,) m: the largest distance of the executed tool from the plan's, over the motion from slice k−1 to k, the
    plan taken as the straight joint-space path between its slices that the sweep check clears (NaN: skipped)."""
    joint_lag: np.ndarray | None = None
    """(L,) rad: the largest joint difference between executed and planned over the same motion (NaN: skipped)."""

    @property
    def grasped(self) -> bool:
        """True when every grasp attempt attached its object."""
        tries = [e for e in self.events if e["action"] == "grasp"]
        return bool(tries) and all(e["ok"] for e in tries)


def default_camera(task, width: int = 320, height: int = 240):
    """The camera of the task file's ``layout.camera`` (for GIFs), or one from beside the table;
    ``task`` is a Task, a Context or a task name."""
    from ..sim import Camera

    spec = getattr(task, "spec", task)
    if isinstance(spec, str):
        from .contexts import task_of

        spec = task_of(spec)
    camera = spec.layout.camera if spec.layout is not None else None
    if camera is None:
        return Camera.look_at(eye=[1.2, -0.85, 1.5], target=[0.4, 0.0, 0.95], width=width, height=height, fov=50.0)
    return Camera.look_at(eye=list(camera.eye), target=list(camera.target), width=width, height=height, fov=camera.fov)


def build_world(world, context: Context) -> dict[str, str]:
    """Add the table, the task's bodies (task file geometry, at the context's poses and sizes) and the
    obstacles of ``context`` to ``world``; returns name -> kind. A body with ``collides: false`` (a marker
    on the table, the compliant whiteboard: wiping is measured geometrically) lets the robot pass through."""
    spec = context.spec
    table = spec.layout.table if spec.layout is not None else None
    if table is not None:
        world.add_table(position=list(table.center), half_extents=(np.asarray(table.size) / 2).tolist())
    for name, body in spec.bodies.items():
        pose = body_pose(context, name)
        size = context.size(name)
        mass = 0.0 if body.fixed else body.mass
        if body.shape == "box":
            body_id = world.add_box(name, size / 2, pose, mass=mass, rgba=body.colour)
        elif body.shape == "cylinder":
            body_id = world.add_cylinder(name, radius=float(size[0]) / 2, height=float(size[2]), pose=pose, mass=mass,
                                         rgba=body.colour)
        elif body.shape == "compound":      # one rigid body of boxes (an open bin)
            body_id = world.add_compound(name, body.boxes(size), pose, mass=mass, rgba=body.colour)
        elif body.shape == "sphere":
            body_id = world.add_sphere(name, float(size[0]) / 2, pose[0], mass=mass, rgba=body.colour)
        else:
            body_id = world.add_mesh(name, body.mesh, size, pose, mass=mass, rgba=body.colour)
        if not body.collides:
            _no_collision(world, body_id)
    for name, body in spec.bodies.items():      # a body attached to a movable one moves with it
        parent = body.placement.attached_to
        if parent is not None and not spec.bodies[parent].fixed:
            world.attach_bodies(name, parent)
    if not context.virtual_obstacles:
        world.add_obstacles(list(context.obstacles))
    return world.body_names


def model_clearance(chain, Q: np.ndarray, obstacles) -> np.ndarray:
    """Smallest signed distance (m) of the robot's collision spheres to ``obstacles`` (Sphere / Box)
    per configuration (K,): the robot's own model of the scene (virtual obstacles)."""
    from ..geometry import distances

    centres = chain.sphere_centers(np.atleast_2d(Q))
    if not len(obstacles):
        return np.full(centres.shape[0], np.inf)
    sd, _ = distances(list(obstacles), centres)          # (K, S, O): the obstacle factors' distance code
    return (sd - chain.sphere_radii[:, None]).min(axis=(1, 2))


def _no_collision(world, body: int) -> None:
    """Let the robot pass through a body (the marker on the table, the compliant board); nothing to do without one."""
    if world.robot_id is None:
        return
    for link in range(-1, world.client.getNumJoints(world.robot_id)):
        world.client.setCollisionFilterPair(world.robot_id, body, link, -1, 0)


class _Logger:
    """Samples the world's state every ``every`` physics steps (called from the control loop)."""

    def __init__(self, world, names: list[str], obstacles: list[str], every: int, virtual=()):
        self.world, self.names, self.obstacles, self.every = world, names, obstacles, max(1, int(every))
        self.virtual = list(virtual)
        self.t, self.q, self.tip, self.dist = [], [], [], []
        self.poses = {n: [] for n in names}
        self.body_dist = {n: [] for n in names}
        self.carried_dist = {n: [] for n in names}
        #: the table is no body of the task's, but an arm pressing on it is a fact a task may judge (``no_contact``)
        self.table = "table" if "table" in world.body_names and "table" not in names else None
        if self.table:
            self.body_dist[self.table] = []
            self.carried_dist[self.table] = []
        self.collisions: set[tuple[str, str]] = set()
        self.steps = 0
        #: where along the plan the commanded motion is (fractional slice index; NaN off the plan: a pause, a
        #: retreat, the way back to the plan), logged with every sample for :func:`_tracking`
        self.progress_now = np.nan
        self.progress: list[float] = []

    def sample(self) -> None:
        w = self.world
        self.t.append(self.steps * w.timestep)
        self.progress.append(self.progress_now)
        self.q.append(w.joint_positions())
        self.tip.append(w.tip_pose())
        for n in self.names:
            p, q = w.object_pose(n)
            self.poses[n].append(np.r_[p, q])
            self.body_dist[n].append(np.inf if n == w.held_object else w.closest_distance(n, max_distance=0.3))
        if self.table:
            self.body_dist[self.table].append(w.closest_distance(self.table, max_distance=0.3))
        held = w.held_object
        for n in self.carried_dist:
            gap = np.inf
            if held is not None and n != held:
                points = w.client.getClosestPoints(w._body(held).body_id, w._body(n).body_id, 0.3)
                gap = min((c[8] for c in points), default=np.inf)
            self.carried_dist[n].append(gap)
        d = np.inf
        for ob in self.obstacles:
            d = min(d, w.closest_distance(ob, max_distance=0.3))
        if self.virtual:
            d = min(d, float(model_clearance(w.chain, w.joint_positions(), self.virtual)[0]))
            if d < 0.0:
                self.collisions.add(("robot model", "virtual obstacle"))
        self.dist.append(d)
        if self.obstacles and d < 0.0:
            self.collisions.update(pair for pair in w.collisions(0.0) if pair[1] in self.obstacles)
        if held is not None and self.obstacles:     # the carried object is part of the arm while it is held
            body = w._body(held).body_id
            for ob in self.obstacles:
                points = w.client.getClosestPoints(body, w._body(ob).body_id, 0.3)
                gap = min((c[8] for c in points), default=np.inf)
                if gap < 0.0:
                    self.collisions.add((held, ob))
                d = min(d, gap)
            self.dist[-1] = d

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.world.step()
            self.steps += 1
            if self.steps % self.every == 0:
                self.sample()


def polyline_waypoints(q: np.ndarray, dt: float, max_step: float = MAX_WAYPOINT_STEP,
                       max_split: int = 32) -> tuple[np.ndarray, float]:
    """The plan's piecewise-linear joint path (what its collision check sweeps) cut into equal parts of at most
    ``max_step`` rad per joint (the same count k in every interval, at most ``max_split``) and their spacing dt/k.

    The simulated controller follows a cubic spline through its waypoints; through the plan's slices alone it
    overshoots a sharp turn between two large steps (0.065 rad off the linear path, 2 cm into the whiteboard's
    patch, measured on one plan), through the cut path it stays on the path the plan was checked along.
    """
    waypoints, k = split_path(q, max_step, max_split)
    return waypoints, dt / k


TIMINGS = ("intervals", "uniform")
"""How :func:`execute` times the plan: per interval (:mod:`dbnimit.execution.timing`) or one uniform stretch."""


def _follow(world, log: _Logger, q: np.ndarray, dt: float, settle: int = 120, timing: str = "intervals",
            torques: bool = True, plan_index: int | None = None, rejoins: bool = False) -> np.ndarray:
    """Follow the joint path ``q`` (one row every ``dt``, the demonstrated pace) within the robot's limits, then
    settle; returns the logged time (s) at which the commanded motion passed each row of ``q``.

    ``plan_index``: the plan slice row 0 of ``q`` is (None: ``q`` is not part of the plan), logged as the progress
    along the plan; ``rejoins``: row 0 is where the robot left the plan, so the move to row 1 is not on it.

    ``timing`` "intervals": each interval as fast as the limits (and with ``torques``, the motors' effort limits:
    :func:`dbnimit.sim.dynamics.torque_stretch`) allow but not faster than ``dt``
    (:func:`dbnimit.execution.timing.retime_intervals`); "uniform": the whole path stretched by one factor
    (:func:`dbnimit.sim.retime_path`, the earlier behaviour)."""
    from ..sim import retime_path
    from ..sim.dynamics import torque_stretch

    begin = log.steps * world.timestep
    if len(q) < 2 or np.ptp(q, axis=0).max() < 1e-9:
        return np.full(len(q), begin)
    if timing == "intervals":
        profile, rows = retime_intervals(q, dt, world.velocity_limits, world.acceleration_limits, world.timestep,
                                         stretch=torque_stretch(world) if torques else None)
    else:
        waypoints, spacing = polyline_waypoints(q, dt)
        profile = retime_path(waypoints, spacing, world.velocity_limits, world.acceleration_limits, world.timestep)
        rows = profile.duration * np.linspace(0.0, 1.0, len(q))    # a uniform stretch passes row k at k/(T-1)
    lower, upper = world.chain.lower, world.chain.upper
    progress = _progress(q, rows, profile.t, profile.q)
    if plan_index is None:
        progress[:] = np.nan
    else:
        progress = np.where(progress >= 1.0 if rejoins else True, plan_index + progress, np.nan)
    for k in range(1, len(profile.t)):
        world.command(np.clip(profile.q[k], lower, upper), profile.qd[k])
        log.progress_now = progress[k]
        log.step()
    goal = np.clip(profile.q[-1], lower, upper)
    world.command(goal, np.zeros_like(goal))
    for _ in range(settle):
        if np.max(np.abs(world.joint_positions() - goal)) <= 2e-3:
            break
        log.step()
    log.progress_now = np.nan
    return begin + rows


def _progress(q: np.ndarray, rows: np.ndarray, t: np.ndarray, commanded: np.ndarray) -> np.ndarray:
    """Where along the joint path ``q`` (T, n) each commanded sample (``t`` (K,), ``commanded`` (K, n)) is, as a
    fractional row index: its row interval by time (``rows``: when each row is passed), the fraction by projecting
    the commanded configuration onto that interval's straight segment (the speed varies within an interval)."""
    i = np.clip(np.searchsorted(rows, t, side="right") - 1, 0, len(q) - 2)
    d = q[i + 1] - q[i]
    length = np.einsum("kn,kn->k", d, d)
    frac = np.einsum("kn,kn->k", commanded - q[i], d) / np.where(length > 0, length, 1.0)
    return i + np.clip(np.where(length > 0, frac, 1.0), 0.0, 1.0)


def _box_clearance(chain, Q: np.ndarray, pose: tuple[np.ndarray, np.ndarray], half: np.ndarray) -> np.ndarray:
    """Smallest distance (m) of the robot's collision spheres to a box at ``pose``, per configuration (K,)."""
    centres = chain.sphere_centers(np.atleast_2d(Q))                       # (K, S, 3)
    local = Rotation.from_quat(pose[1]).inv().apply((centres - pose[0]).reshape(-1, 3)).reshape(centres.shape)
    outside = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=-1) - chain.sphere_radii
    return outside.min(axis=1)


def _retreat(world, log: _Logger, q: np.ndarray, index: int, name: str, half: np.ndarray, distance: float,
             dt: float, clearance: float = 0.02, timing: str = "intervals", torques: bool = True
             ) -> tuple[np.ndarray, int]:
    """Back the open gripper off ``distance`` along its approach axis (a straight line by pose IK,
    warm-started step by step; stops early at a branch jump), then find the first later plan slice
    from which the rest of the plan, and the joint-space move there, keep the robot ``clearance``
    from the released object. Returns (current q, that slice); the slice is the plan's last one
    when there is none (the rest of the plan is then skipped: it would sweep the object)."""
    from ..ik import IKSettings, solve

    chain = world.chain
    tip = world.tip_pose()
    path = [world.joint_positions()]
    for s in np.linspace(0.0, distance, 9)[1:]:    # a straight line, IK warm-started step by step
        goal = tip.copy()
        goal[:3, 3] -= s * tip[:3, 2]
        res = solve(chain, goal, q0=path[-1], settings=IKSettings.for_pose_targets())
        if res.residual >= 0.005 or np.max(np.abs(res.q - path[-1])) > 0.3:
            break                                   # out of reach or a branch jump: stop backing off
        path.append(np.clip(res.q, chain.lower, chain.upper))
    if len(path) > 1:
        _follow(world, log, np.array(path), dt, timing=timing, torques=torques)
    here = world.joint_positions()
    pose = world.object_pose(name)
    ahead = _box_clearance(chain, q[index:], pose, half)
    clear_after = np.minimum.accumulate(ahead[::-1])[::-1] >= clearance    # the rest of the plan stays clear
    for k in np.flatnonzero(clear_after):
        move = here + np.linspace(0.0, 1.0, 12)[:, None] * (q[index + k] - here)
        if _box_clearance(chain, move, pose, half).min() >= clearance:
            return here, index + int(k)
    return here, len(q) - 1


def _close_coupled(world, log: _Logger, name: str, increments: int = 40, steps_per_increment: int = 6,
                   touch: float = 0.001) -> bool:
    """Close the fingers together, as a parallel gripper's coupled jaws do, until both touch ``name``.

    PyBullet drives each finger on its own: the first to reach the object pushes it across the table
    until the other arrives (measured: a box centred on the tip to 1 mm ended 14 mm off it, and the
    offset turned with the wrist during transport into a 2 cm place error). The uncoupled squeeze is
    unstable too: two fingers pushing a box with equal force from both sides slide it, with one finger
    driven back to its open stop (measured: fingers ended at 0.0 and 0.03 of 0.034). Moving both fingers to
    the same opening step by step, and stopping there, keeps the object centred between the jaws.
    Returns True when both fingers touch the object (then attach it without squeezing further)."""
    p, body = world.client, world._body(name).body_id
    fingers = list(world._finger_indices)
    if not fingers:
        return False
    opened, closed = np.asarray(world._finger_open, float), np.asarray(world._finger_closed, float)
    for s in np.linspace(0.0, 1.0, increments + 1)[1:]:
        world._command_fingers(opened + s * (closed - opened))
        log.step(steps_per_increment)
        if all(p.getClosestPoints(world.robot_id, body, touch, linkIndexA=link) for link in world._contact_indices):
            return True
    return False


def _nearest_graspable(world, context: Context) -> str | None:
    names = graspable(context)
    if not names:
        return None
    tip = world.tip_pose()[:3, 3]
    return min(names, key=lambda n: float(np.linalg.norm(world.object_pose(n)[0] - tip)))


def _grasp_of(plan, grasp: np.ndarray | None) -> np.ndarray | None:
    if grasp is None:
        grasp = plan.extras.get("grasp") if isinstance(plan.extras, dict) else None
    if grasp is None:
        return None
    grasp = np.asarray(grasp, float).reshape(-1)
    if grasp.shape[0] != plan.q.shape[0]:
        raise DataError(f"grasp: expected one probability per plan slice ({plan.q.shape[0]}), got {grasp.shape[0]}")
    return grasp


def execute(plan, context: Context, grasp: np.ndarray | None = None, robot: str | None = None, camera=None,
            record_every: int = 12, log_every: int = 6, gui: bool = False, retreat: float | None = None,
            max_frames: int = 150, timing: str = "intervals", torques: bool = True) -> Execution:
    """Run ``plan`` (q per slice) in a fresh World built from ``context`` and log the outcome.

    ``grasp`` (L,) is the learned probability that the gripper is closed (default:
    ``plan.extras["grasp"]``); ``camera`` (a :class:`dbnimit.sim.Camera`) records a frame every
    ``record_every`` physics steps (fewer if that would exceed ``max_frames``) into
    ``Execution.frames``. After a release the open gripper
    backs off ``retreat`` m (default: the task file's ``tool.retreat``) along its approach axis before
    rejoining the plan (0 = never), so its
    fingers do not drag the object along a sideways retreat the demonstrator's hand could make; it
    rejoins where the rest of the plan keeps 2 cm from the object (or ends there, event "plan_ended").
    ``timing`` "intervals" (default) times each interval of the plan by the robot's limits, no faster than
    the demonstrated pace (``plan.t`` / ``plan.time_scale``); "uniform" plays ``plan.t`` stretched by one
    factor where the limits need it (slower: the most demanding interval sets the pace of all). ``torques``
    (default True) also slows the intervals whose motion would ask a motor more than
    :data:`dbnimit.sim.dynamics.TORQUE_FRACTION` of its effort limit (PyBullet's inverse dynamics), so that the
    controller can track the plan. ``robot`` defaults to the task's.
    """
    from ..sim import World

    robot = context.spec.robot if robot is None else robot
    if retreat is None:
        retreat = context.spec.tool.retreat if context.spec.tool is not None else 0.12
    if plan.q is None:
        raise DataError("execute: the plan has no joint trajectory (point-mode plans cannot be simulated on a robot)")
    grasp = _grasp_of(plan, grasp)
    if timing not in TIMINGS:
        raise ConfigError(f"timing: expected one of {', '.join(TIMINGS)}, got {timing!r}")
    started = time.perf_counter()
    with World(robot=robot, gui=gui) as world:
        kinds = build_world(world, context)
        chain = world.chain
        planned = np.asarray(plan.q, float)
        if planned.ndim != 2 or planned.shape[1] != chain.n:
            raise DataError(f"plan.q: expected (L, {chain.n}) joint angles for robot {robot!r}, got shape {planned.shape}")
        q = np.clip(planned, chain.lower, chain.upper)
        limit_excess = float(np.max(np.abs(planned - q), initial=0.0))
        names = [n for n, k in kinds.items() if k == "object"]
        obstacles = [n for n, k in kinds.items() if k == "obstacle"]
        log = _Logger(world, names, obstacles, log_every, virtual=context.obstacles if context.virtual_obstacles else ())
        world.set_joint_positions(q[0])
        world.open_gripper(120)
        dt = float(plan.t[1] - plan.t[0]) if len(plan.t) > 1 else 0.1
        if timing == "intervals":   # the demonstrated pace: the plan's uniform stretch undone
            dt /= max(1.0, float(getattr(plan, "time_scale", 1.0) or 1.0))
        if camera is not None:  # at most ~max_frames frames over the (retimed) motion
            if timing == "intervals":
                duration = retime_intervals(q, dt, world.velocity_limits, world.acceleration_limits, 0.05)[0].duration
            else:
                duration = float(plan.t[-1])
            expected_steps = 1.3 * duration / world.timestep
            record_every = max(int(record_every), int(np.ceil(expected_steps / max_frames)))
        recorder = world.record(camera, every=record_every) if camera is not None else None
        log.progress_now = 0.0         # at the plan's first slice
        log.sample()
        log.progress_now = np.nan
        events: list[dict[str, Any]] = []
        slice_times = np.full(len(q), np.nan)   # when the executed motion passed each plan slice
        slice_times[0] = log.steps * world.timestep
        start = 0
        resume: np.ndarray | None = None   # where the robot is when it left the plan (after a retreat)
        for index, closes in grasp_switches(grasp) + [(len(q) - 1, None)]:
            if index > start:
                segment = q[start:index + 1] if resume is None else np.vstack([resume, q[start + 1:index + 1]])
                passed = _follow(world, log, segment, dt, timing=timing, torques=torques, plan_index=start,
                                 rejoins=resume is not None)
                slice_times[start + 1:index + 1] = passed[1:]   # start: passed already
                resume = None
            start = max(start, index)
            if closes is None:
                break
            when = log.steps * world.timestep
            if closes and world.held_object is None:
                name = _nearest_graspable(world, context)
                if name is not None:
                    # closed on the object by the coupled jaws: attach it there (no further squeeze)
                    ok = world.grasp(name, steps=0) if _close_coupled(world, log, name) else world.grasp(name)
                    events.append({"time": when, "slice": index, "action": "grasp", "object": name, "ok": bool(ok)})
            elif not closes and world.held_object is not None:
                name = world.release()
                events.append({"time": when, "slice": index, "action": "release", "object": name, "ok": True})
                if retreat > 0:
                    half = context.size(name) / 2      # a cylinder or sphere: its bounding box
                    resume, start = _retreat(world, log, q, index, name, half, retreat, dt, timing=timing,
                                             torques=torques)
                    if start == len(q) - 1:
                        events.append({"time": log.steps * world.timestep, "slice": index, "action": "plan_ended",
                                       "object": name, "ok": True})
        if resume is not None and start < len(q) - 1:
            slice_times[start + 1:] = _follow(world, log, np.vstack([resume, q[start + 1:]]), dt, timing=timing,
                                              torques=torques, plan_index=start, rejoins=True)[1:]
        log.step(120)  # let released objects settle
        log.sample()
        deviation, lag = _tracking(chain, q, np.asarray(log.progress), np.asarray(log.q))
        frames = []
        if recorder is not None:
            recorder.stop()
            frames = list(recorder.frames)
    return Execution(
        task=context.task,
        context=context,
        t=np.asarray(log.t),
        q=np.asarray(log.q),
        tip=np.asarray(log.tip),
        objects={n: np.asarray(v) for n, v in log.poses.items()},
        body_distance={n: np.asarray(v) for n, v in log.body_dist.items()},
        carried_distance={n: np.asarray(v) for n, v in log.carried_dist.items()},
        events=events,
        obstacle_distance=np.asarray(log.dist),
        collisions=sorted(log.collisions),
        frames=frames,
        seconds=time.perf_counter() - started,
        slice_times=slice_times,
        limit_excess=limit_excess,
        tool_deviation=deviation,
        joint_lag=lag,
    )


def _tracking(chain, q: np.ndarray, progress: np.ndarray, executed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far the executed motion was from the plan's checked path (the straight joint-space segments between its
    slices, which the sweep check clears): at every logged sample on the plan, the executed configuration against
    the plan's at the commanded progress. Returns per slice k (L,) the largest tool distance (m) and the largest
    joint difference (rad) over the samples between slice k−1 and k (slice 0: at it; NaN where not run)."""
    L = len(q)
    deviation, lag = np.full(L, np.nan), np.full(L, np.nan)
    on = np.flatnonzero(np.isfinite(progress))
    if not len(on):
        return deviation, lag
    s = np.clip(progress[on], 0.0, L - 1)
    lo = np.minimum(np.floor(s).astype(int), L - 2) if L > 1 else np.zeros(len(s), int)
    frac = (s - lo)[:, None]
    planned = q[lo] if L == 1 else (1.0 - frac) * q[lo] + frac * q[lo + 1]
    done = executed[on]
    joint = np.max(np.abs(done - planned), axis=1)
    tool = np.linalg.norm(np.asarray(chain.fk(planned), float)[:, :3, 3] - np.asarray(chain.fk(done), float)[:, :3, 3],
                          axis=1)
    slot = np.ceil(s - 1e-9).astype(int)              # the interval (k−1, k] a sample lies in
    for values, out in ((tool, deviation), (joint, lag)):
        np.fmax.at(out, slot, values)
    return deviation, lag
