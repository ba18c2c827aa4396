"""Demonstrations of any task from the keyframes its task file declares, without a camera.

Each demonstration draws a new context of the task (:func:`dbnimit.execution.sample_context`: the
file's object ranges), puts the keyframes there (a world position, or an offset from an object as
it stands at the start, or from the task's start pose), varies them as a person would — keyframe
times by ±1.2 % of the task, free via points by ``jitter`` m, the duration within ``duration``, the
pace by a random time warp (:mod:`.timewarp`, strength ``time_warp``) — and moves the tool along
them by minimum-jerk segments (orientations by Slerp). Where a keyframe switches the grasp on, the
graspable body nearest the tool is carried rigidly until a keyframe switches it off. The effector
is the tool itself (the robot's gripper), so the demonstrations need no retargeting; HAL's body
and camera frames are not simulated for keyframe tasks (the scripted thesis tasks have them).

With ``subactions`` (a task laid out of sub-actions, thesis §7.2) each demonstration draws an order
that keeps the file's ``before`` pairs (:func:`random_order`) and lays the sub-actions' keyframes back
to back after the start (:func:`sequence_spec`), each sub-action lasting one draw of ``duration``; the
order is in ``metadata["order"]``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError
from .run import DemoRun
from .timewarp import TimeWarp, random_time_warp

__all__ = ["demonstrate_keyframes", "random_order", "sequence_spec", "SOURCE", "KNOT_JITTER", "LEAD_IN"]

SOURCE = "dbnimit keyframes (tool space)"
"""``metadata["source"]`` of keyframe demonstrations (not ``dbnimit.demonstrator...``: nothing to retarget)."""
KNOT_JITTER = 0.012
"""Largest shift of an interior keyframe's time, as a fraction of the task (a person's timing varies)."""


LEAD_IN = 0.15
"""Share of each sub-action's time spent reaching its first keyframe from where the last one ended (or the start)."""


def random_order(names: list[str], before: tuple[tuple[str, str], ...], rng: np.random.Generator) -> list[str]:
    """A random order of ``names`` that keeps every (a, b) of ``before`` (a first): at each step one of the
    sub-actions whose predecessors are all done, drawn uniformly."""
    order: list[str] = []
    left = list(names)
    while left:
        ready = [n for n in left if all(a in order for a, b in before if b == n)]
        pick = ready[int(rng.integers(len(ready)))]
        order.append(pick)
        left.remove(pick)
    return order


def sequence_spec(spec, order: list[str], duration: float):
    """``spec`` with one sequence of keyframes: the start, then each sub-action of ``order`` in turn (its keyframes'
    progress scaled into its share of the task after a lead-in of :data:`LEAD_IN`); the duration fixed to
    ``duration`` s."""
    from dataclasses import replace

    from .spec import Keyframe

    blocks = dict(spec.subactions)
    K = len(order)
    frames = [Keyframe(at=0.0, relative_to="start")]
    for k, name in enumerate(order):
        for frame in blocks[name]:
            frames.append(replace(frame, at=(k + LEAD_IN + (1.0 - LEAD_IN) * frame.at) / K))
    return replace(spec, keyframes=tuple(frames), subactions=(), duration=(duration, duration))


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def _keyframe_points(task, spec, context, rng: np.random.Generator) -> tuple[np.ndarray, Rotation]:
    """World positions (K, 3) and orientations of the keyframes in ``context``, free via points jittered."""
    start = np.asarray(task.start.effector, float)
    grasp_at = {(k.relative_to, k.offset, k.position) for k in spec.keyframes if k.grasp is not None}
    points, rotations = [], []
    for k in spec.keyframes:
        if k.position is not None:
            p = np.asarray(k.position, float)
        elif k.relative_to == "start":
            p = start + np.asarray(k.offset)
        else:
            p = context.position(k.relative_to) + np.asarray(k.offset)
        if k.grasp is None and (k.relative_to, k.offset, k.position) not in grasp_at and spec.jitter > 0:
            p = p + rng.normal(0.0, spec.jitter, 3)
        points.append(p)
        rotations.append(k.orientation if k.orientation is not None else spec.orientation)
    return np.array(points), Rotation.from_quat(np.array(rotations, float))


def _one(task, spec, context, rng: np.random.Generator, name: str) -> Demonstration:
    points, rotations = _keyframe_points(task, spec, context, rng)
    knots = np.array([k.at for k in spec.keyframes], float)
    gaps = np.diff(knots).min()
    knots[1:-1] += rng.uniform(-1, 1, len(knots) - 2) * min(KNOT_JITTER, 0.3 * gaps)
    duration = float(rng.uniform(*spec.duration))
    warp = random_time_warp(rng, spec.time_warp) if spec.time_warp > 0 else TimeWarp()
    t = np.linspace(0.0, duration, int(round(duration * spec.rate)) + 1)
    s = warp(t / duration)
    seg = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, len(knots) - 2)
    tau = (s - knots[seg]) / (knots[seg + 1] - knots[seg])
    position = points[seg] + _min_jerk(tau)[:, None] * (points[seg + 1] - points[seg])
    quats = rotations.as_quat()
    orientation = np.empty((len(s), 4))
    for k in np.unique(seg):
        mask = seg == k
        slerp = Slerp([0.0, 1.0], Rotation.from_quat(quats[k:k + 2]))
        orientation[mask] = slerp(_min_jerk(tau[mask])).as_quat()
    for k in range(1, len(orientation)):          # sign-continuous quaternions
        if orientation[k] @ orientation[k - 1] < 0:
            orientation[k] = -orientation[k]
    tool = Rotation.from_quat(orientation)
    # the grasp, switched at the keyframes; the carried body follows the tool rigidly
    closed = np.zeros(len(s), bool)
    state, switches = False, []
    for k, frame in enumerate(spec.keyframes):
        if frame.grasp is not None and frame.grasp != state:
            switches.append((knots[k], frame.grasp))
            state = frame.grasp
    for at, on in switches:
        closed[s >= at] = on
    graspable = [n for n, b in task.bodies.items() if b.graspable]
    tracks = {n: (np.tile(context.position(n), (len(s), 1)), np.tile(context.orientation(n), (len(s), 1)))
              for n in task.bodies}
    k = 0
    while k < len(s):
        if not closed[k]:
            k += 1
            continue
        end = k
        while end + 1 < len(s) and closed[end + 1]:
            end += 1
        if not graspable:
            raise ConfigError(f"{task.source or task.name}: demonstrator.keyframes: a keyframe closes the grasp but "
                              f"no object is graspable (objects[].graspable)")
        held = min(graspable, key=lambda n: float(np.linalg.norm(tracks[n][0][k] - position[k])))
        p0, q0 = tracks[held][0][k], Rotation.from_quat(tracks[held][1][k])
        tool_p_obj = tool[k].inv().apply(p0 - position[k])
        tool_R_obj = tool[k].inv() * q0
        span = slice(k, end + 1)
        tracks[held][0][span] = position[span] + tool[span].apply(tool_p_obj)
        tracks[held][1][span] = (tool[span] * tool_R_obj).as_quat()
        tracks[held][0][end + 1:] = tracks[held][0][end]
        tracks[held][1][end + 1:] = tracks[held][1][end]
        k = end + 1
    objects = {}
    for n, (p, q) in tracks.items():
        moving = np.ptp(p, axis=0).max() > 1e-12 or np.ptp(q, axis=0).max() > 1e-12
        objects[n] = Trajectory(position=p, orientation=q) if moving else Trajectory(position=p[0], orientation=q[0])
    for n in task.frames:                      # frames of bodies: constant here (their body does not move)
        objects[n] = Trajectory(position=context.position(n), orientation=context.orientation(n))
    return Demonstration(t=t, effector=Trajectory(position=position, orientation=orientation), objects=objects,
                         grasp=closed.astype(float) if switches else None, name=name,
                         metadata={"source": SOURCE, "task": task.name, "context": context.to_dict(),
                                   "duration_s": duration, "time_warp": list(warp.coefficients)})


def demonstrate_keyframes(task, n_demos: int | None = None, seed: int = 0, orders=None) -> list:
    """``n_demos`` (default: the file's ``demonstrator.demos``) keyframe demonstrations of ``task``,
    reproducible from ``seed``, as :class:`~dbnimit.demonstrator.DemoRun` (ground truth only). A task of
    sub-actions draws each demonstration's order, or takes ``orders`` (lists of sub-action names) in turn."""
    from ..execution.contexts import sample_context, task_of

    task = task_of(task)
    spec = task.demonstrator
    n = spec.demos if n_demos is None else int(n_demos)
    if n < 1:
        raise ConfigError(f"n_demos: expected at least 1 demonstration, got {n}")
    rng = np.random.default_rng(seed)
    runs = []
    for k in range(n):
        context = sample_context(task, rng)
        name = f"{task.name}_{k:02d}"
        if spec.subactions:
            names = [a for a, _ in spec.subactions]
            order = random_order(names, spec.before, rng) if not orders else list(orders[k % len(orders)])
            if orders and (sorted(order) != sorted(names) or any(order.index(a) > order.index(b)
                                                                  for a, b in spec.before)):
                raise ConfigError(f"orders: expected each of the sub-actions {', '.join(names)} once, keeping "
                                  f"{', '.join(f'{a} before {b}' for a, b in spec.before) or 'any order'}; got "
                                  f"{', '.join(order)}")
            duration = float(sum(rng.uniform(*spec.duration) for _ in order))
            demo = _one(task, sequence_spec(spec, order, duration), context, rng, name)
            demo = replace(demo, metadata={**demo.metadata, "order": order})
        else:
            demo = _one(task, spec, context, rng, name)
        runs.append(DemoRun(name=name, task=task.name, truth=demo, context=context.to_dict(), camera=None,
                            marker_map=None, spec=task))
    return runs
