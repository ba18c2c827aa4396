"""The robot's joint torques along a motion (PyBullet's inverse dynamics), and how much slower a motion must be
played for its motors to give them.

The URDF's acceleration limits do not say what the motors can do in every pose: a Panda detour timed within
them asked 87 N·m (the effort limit) of the shoulder for 0.3 s, the joint sagged 0.13 rad behind the plan and
the tool left the checked path by 87 mm (docs/benchmarks.md "Motion the arm can follow"). Played s times
slower, a motion's dynamic torque τ − g(q) (inertia and Coriolis terms) shrinks by s², gravity g(q) stays:
:func:`torque_stretch` gives the s each sample needs.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["joint_torques", "torque_stretch", "TORQUE_FRACTION"]

TORQUE_FRACTION = 0.8
"""Fraction of each motor's effort limit a planned motion may ask (the rest is the controller's, to correct)."""


def _movable(world) -> tuple[list[int], np.ndarray]:
    """Indices of the robot's movable joints (PyBullet's order for inverse dynamics) and where the chain's are."""
    p = world.client
    movable = [j for j in range(p.getNumJoints(world.robot_id))
               if p.getJointInfo(world.robot_id, j)[2] != p.JOINT_FIXED]
    return movable, np.array([movable.index(j) for j in world.joint_indices])


def joint_torques(world, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
    """Torques (K, n) of the chain's joints to move along positions ``Q``, velocities ``QD``, accelerations ``QDD``
    (K, n) each, the fingers held where they are now (the held object's mass is not included)."""
    p = world.client
    movable, chain = _movable(world)
    rest = np.array([s[0] for s in p.getJointStates(world.robot_id, movable)])
    out = np.empty((len(Q), len(chain)))
    for k in range(len(Q)):
        q, qd, qdd = rest.copy(), np.zeros(len(movable)), np.zeros(len(movable))
        q[chain], qd[chain], qdd[chain] = Q[k], QD[k], QDD[k]
        out[k] = np.asarray(p.calculateInverseDynamics(world.robot_id, q.tolist(), qd.tolist(), qdd.tolist()))[chain]
    return out


def torque_stretch(world, fraction: float = TORQUE_FRACTION) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """A function (Q, QD, QDD) -> (K,): the factor s ≥ 0 by which each sample's timing must grow for every motor to
    stay within ``fraction`` of its effort limit, s = max_j sqrt(|τ_j − g_j| / (fraction·τmax_j − |g_j|)) (joints
    whose gravity load alone exceeds that are not counted: slowing down cannot help them)."""
    limits = fraction * np.asarray(world._forces, float)
    cache: dict[bytes, np.ndarray] = {}     # the timing iterations ask again and again at the same waypoints

    def stretch(Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
        key = np.ascontiguousarray(Q).tobytes()
        if key not in cache:
            zero = np.zeros_like(Q)
            cache.clear()
            cache[key] = joint_torques(world, Q, zero, zero)
        gravity = cache[key]
        dynamic = np.abs(joint_torques(world, Q, QD, QDD) - gravity)
        room = limits[None, :] - np.abs(gravity)
        ratio = np.where(room > 0, dynamic / np.where(room > 0, room, 1.0), 0.0)
        return np.sqrt(ratio.max(axis=1))

    return stretch
