"""Cut a demonstration into its sub-actions at the grasps (thesis §7.2).

Every closing of the gripper (``Demonstration.grasp`` crossing 0.5 upwards) up to its opening is one
sub-action: the grasp and release of the object that moves most while the gripper is closed. The cut
between two sub-actions is where the tool stops rising after the release of the one (:func:`lift_end`:
the hand lifted off the laid piece, before it turns to the next), so every sub-action ends above its
place and holds the whole way to its object; the sample at the cut ends one segment and starts the next
(the arm's end configuration is the next one's start). Each segment is a
:class:`~dbnimit.demonstration.Demonstration` of its own, its time from 0, whose objects are where they
stand in it (a piece laid earlier is at its place): learned as it is, the sub-action's relations to its
objects "as they stand at the start" mean at the start of the sub-action.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..demonstration import Demonstration, Trajectory
from ..errors import DataError

__all__ = ["Segment", "grasp_intervals", "held_object", "lift_end", "segment_demonstration", "MIN_CARRY"]

MIN_CARRY = 0.01
"""Smallest travel (m) of the object held while the gripper is closed: less is a grasp of nothing."""


@dataclass(frozen=True)
class Segment:
    """One sub-action of one demonstration: its ``name``, the object ``held``, the samples ``start``..``end``
    (inclusive) of the demonstration, the times of its grasp and release (s, demonstration time) and the
    segment itself as a demonstration (``demo``, time from 0)."""

    name: str
    held: str
    start: int
    end: int
    grasp_time: float
    release_time: float
    demo: Demonstration


def grasp_intervals(demo: Demonstration, threshold: float = 0.5) -> list[tuple[int, int]]:
    """(closing, opening) sample indices of every grasp of ``demo`` (an opening past the end: the last sample)."""
    if demo.grasp is None:
        raise DataError(f"demonstration {demo.name!r}: grasp: expected the gripper signal to find the sub-actions "
                        f"by (a demonstration without grasps has none)")
    closed = np.asarray(demo.grasp, float) >= threshold
    edges = np.flatnonzero(np.diff(closed.astype(int))) + 1
    starts = ([0] if closed[0] else []) + [int(i) for i in edges if closed[i]]
    ends = [int(i) for i in edges if not closed[i]]
    if len(ends) < len(starts):
        ends.append(len(closed) - 1)
    return list(zip(starts, ends))


def held_object(demo: Demonstration, closing: int, opening: int) -> str:
    """The object that travels farthest between samples ``closing`` and ``opening`` (DataError when none moves
    :data:`MIN_CARRY`)."""
    travel = {}
    for name, traj in demo.objects.items():
        p = np.asarray(traj.position, float)
        if p.ndim == 2:
            travel[name] = float(np.linalg.norm(p[opening] - p[closing]))
    if not travel or max(travel.values()) < MIN_CARRY:
        raise DataError(f"demonstration {demo.name!r}: the grasp at {demo.t[closing]:.2f} s carries no object "
                        f"(none moves {MIN_CARRY * 100:.0f} cm before the release at {demo.t[opening]:.2f} s)")
    return max(travel, key=travel.get)


def lift_end(demo: Demonstration, release: int, grasp: int) -> int:
    """The sample between a ``release`` and the next ``grasp`` where the tool stops rising: the first after its
    fastest climb whose upward speed is below a tenth of that; half-way between them when the tool never climbs."""
    z = np.asarray(demo.effector.position, float)[release:grasp + 1, -1]
    if len(z) < 3:
        return int(round(0.5 * (release + grasp)))
    vz = np.gradient(z, np.asarray(demo.t, float)[release:grasp + 1])
    half = max(2, len(vz) // 2)
    peak = int(np.argmax(vz[:half]))
    if vz[peak] <= 0.0:
        return int(round(0.5 * (release + grasp)))
    after = np.flatnonzero(vz[peak:] < 0.1 * vz[peak])
    return release + peak + (int(after[0]) if len(after) else len(vz) - 1 - peak)


def _slice(demo: Demonstration, lo: int, hi: int, name: str) -> Demonstration:
    """Samples lo..hi (inclusive) of ``demo``, time from 0; constant objects stay constant."""
    span = slice(lo, hi + 1)

    def cut(traj: Trajectory) -> Trajectory:
        p = np.asarray(traj.position, float)
        if p.ndim == 1:
            return traj
        q = None if traj.orientation is None else np.asarray(traj.orientation, float)[span]
        return Trajectory(position=p[span], orientation=q)

    return Demonstration(t=np.asarray(demo.t, float)[span] - float(demo.t[lo]), effector=cut(demo.effector),
                         objects={n: cut(tr) for n, tr in demo.objects.items()},
                         joints=None if demo.joints is None else np.asarray(demo.joints)[span],
                         grasp=None if demo.grasp is None else np.asarray(demo.grasp, float)[span],
                         name=f"{demo.name}.{name}", metadata={**dict(demo.metadata), "subaction": name,
                                                               "samples": [int(lo), int(hi)]})


def segment_demonstration(demo: Demonstration, spec=None) -> list[Segment]:
    """The sub-actions of ``demo`` in the order it shows them (module docstring). ``spec`` (a
    :class:`~.spec.SubactionsSpec` with declared sub-actions) names them by the object each grasps; a grasp of an
    object no declared sub-action grasps, or a declared sub-action grasped twice or never, is a DataError."""
    intervals = grasp_intervals(demo)
    if not intervals:
        raise DataError(f"demonstration {demo.name!r}: grasp: the gripper never closes; expected one grasp per "
                        f"sub-action")
    held = [held_object(demo, a, b) for a, b in intervals]
    declared = spec.by_object() if spec is not None and not spec.found else None
    if declared is not None:
        unknown = [h for h in held if h not in declared]
        if unknown:
            raise DataError(f"demonstration {demo.name!r}: grasps {unknown[0]!r}, which no sub-action of the task "
                            f"grasps ({', '.join(declared)})")
        names = [declared[h].name for h in held]
        missing = [s.name for s in declared.values() if s.name not in names]
        if missing:
            raise DataError(f"demonstration {demo.name!r}: expected every sub-action once, {missing[0]!r} never "
                            f"grasps its object {declared_object(declared, missing[0])!r}")
    else:
        names = list(held)
    if len(set(names)) != len(names):
        twice = [n for n in names if names.count(n) > 1][0]
        raise DataError(f"demonstration {demo.name!r}: sub-action {twice!r} is done {names.count(twice)} times; "
                        f"expected once (declare its grasps apart in the task file's subactions)")
    cuts = [0] + [lift_end(demo, intervals[k][1], intervals[k + 1][0]) for k in range(len(intervals) - 1)] \
        + [len(demo.t) - 1]
    t = np.asarray(demo.t, float)
    return [Segment(name=names[k], held=held[k], start=cuts[k], end=cuts[k + 1], grasp_time=float(t[a]),
                    release_time=float(t[b]), demo=_slice(demo, cuts[k], cuts[k + 1], names[k]))
            for k, (a, b) in enumerate(intervals)]


def declared_object(declared: dict, name: str) -> str:
    """The object the declared sub-action ``name`` grasps."""
    return next(obj for obj, s in declared.items() if s.name == name)
