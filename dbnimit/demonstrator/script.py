"""A task script — hand path, timing, grasps — and its realisation as a ground-truth demonstration.

A :class:`TaskScript` says what the demonstrator does: the via-point hand path over task progress
(:mod:`.paths`), which hand axis the path orients (the rest of the hand orientation follows from
HAL's elbow constraint, :mod:`.arm`), the demonstration's duration and time warp
(:mod:`.timewarp`), and when which object is held. :func:`realise` samples it at the recording
rate, maps it to HAL joint angles by IK and moves held objects rigidly with the hand.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError, DataError
from ..poses import invert_transform, matrix_to_pose
from .arm import ArmGeometry, feasible_hand_rotation, track_hand_poses
from .paths import HandPath
from .timewarp import TimeWarp

__all__ = ["Hold", "TaskScript", "Realisation", "realise", "hand_position_for", "rotation_reached"]


@dataclass(frozen=True)
class Hold:
    """``obj`` is held (rigidly attached to the hand) for task progress in [start, end]."""

    obj: str
    start: float
    end: float


@dataclass(frozen=True)
class TaskScript:
    """Everything one demonstration does (see the module docstring); ``objects`` are the initial
    world_T_obj (4, 4) of the demonstration's objects, ``carried`` hand_T_obj of things held all along
    (the sponge), ``grasp_signal`` whether the demonstration records a gripper signal."""

    task: str
    duration: float
    path: HandPath
    hand_axis: np.ndarray
    warp: TimeWarp
    objects: dict[str, np.ndarray]
    holds: tuple[Hold, ...] = ()
    carried: dict[str, np.ndarray] = field(default_factory=dict)
    grasp_signal: bool = True


@dataclass(frozen=True)
class Realisation:
    """A realised script: times, joints, hand poses (T, 4, 4), object poses (name -> (T, 4, 4)), grasp."""

    t: np.ndarray
    q: np.ndarray
    world_T_hand: np.ndarray
    world_T_objects: dict[str, np.ndarray]
    grasp: np.ndarray
    link_poses: np.ndarray      # (T, L, 4, 4) every frame of chain.link_names
    ik_residual: np.ndarray

    def demonstration(self, name: str, metadata: dict, grasp: bool = True) -> Demonstration:
        """The ground truth as a Demonstration (effector = hand pose, objects with live poses)."""
        p, quat = _poses(self.world_T_hand)
        objects = {}
        for obj, T in self.world_T_objects.items():
            op, oq = _poses(T)
            moving = np.ptp(op, axis=0).max() > 1e-9 or np.ptp(oq, axis=0).max() > 1e-9
            objects[obj] = Trajectory(op, oq) if moving else Trajectory(op[0], oq[0])
        return Demonstration(t=self.t, effector=Trajectory(p, quat), objects=objects, joints=self.q,
                             grasp=self.grasp if grasp else None, name=name, metadata=metadata)


def _poses(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    quat = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    # sign-continuous quaternions (q and -q are the same rotation)
    for k in range(1, len(quat)):
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    return T[:, :3, 3].copy(), quat


MAX_ROTATION_STEP = np.radians(10.0)
"""Largest hand rotation between two recording steps before a path counts as discontinuous."""


def hand_rotations(geometry: ArmGeometry, positions: np.ndarray, directions: np.ndarray,
                   hand_axis: np.ndarray) -> Rotation:
    """Feasible hand orientations along a path: the preferred elbow root at the start, then at every
    step the root closest to the previous orientation; a jump between the two roots is a DataError."""
    rotations = []
    for k, (p, n) in enumerate(zip(positions, directions)):
        R = feasible_hand_rotation(geometry, p, hand_axis, n, reference=rotations[-1] if rotations else None)
        if R is None:
            raise DataError(f"hand path step {k}: no HAL arm pose puts the hand at {np.round(p, 3).tolist()} "
                            f"with its axis {np.round(hand_axis, 3).tolist()} along {np.round(n, 3).tolist()}")
        if rotations and (R * rotations[-1].inv()).magnitude() > MAX_ROTATION_STEP:
            raise DataError(f"hand path step {k}: the arm would flip between its two elbow positions at "
                            f"{np.round(p, 3).tolist()}; move the path away from there")
        rotations.append(R)
    return Rotation.concatenate(rotations)


def hand_position_for(geometry: ArmGeometry, hand_point: np.ndarray, world_point: np.ndarray,
                      hand_axis: np.ndarray, direction: np.ndarray, reference: Rotation | None = None,
                      iterations: int = 30) -> np.ndarray:
    """The hand position p for which the hand-frame point ``hand_point`` lands on ``world_point``
    with the hand oriented as :func:`feasible_hand_rotation` demands there (fixed-point iteration:
    the orientation depends on p only weakly); ``reference`` picks the elbow root as there."""
    world_point = np.asarray(world_point, float)
    p = world_point - np.asarray(hand_point, float)
    for _ in range(iterations):
        R = feasible_hand_rotation(geometry, p, hand_axis, direction, reference=reference)
        if R is None:
            raise ConfigError(f"hand_position_for: {np.round(world_point, 3).tolist()} is out of HAL's reach")
        p_new = world_point - R.apply(hand_point)
        if np.linalg.norm(p_new - p) < 1e-9:
            break
        p = p_new
    return p


def rotation_reached(geometry: ArmGeometry, path: HandPath, progress: float, hand_axis: np.ndarray,
                     samples: int = 2000) -> Rotation:
    """The hand orientation a realisation of ``path`` has at ``progress``: :func:`hand_rotations` followed from
    the path's start. Why: of the two elbow roots at a via point the motion reaches the one continuous with
    where it came from, which need not be the root :func:`hand_position_for` placed the hand for; a script
    that puts a hand-frame point (a bottle's mouth) on a target checks its via points against this."""
    s = np.linspace(0.0, float(progress), int(samples))
    return hand_rotations(geometry, path.position(s), path.direction(s), hand_axis)[-1]


def realise(script: TaskScript, chain, rate: float = 50.0) -> Realisation:
    """Sample the script at ``rate`` Hz: progress s = warp(t / duration), hand poses along the path,
    HAL joints by warm-started DLS IK, held objects moved rigidly with the hand (kinematic grasp)."""
    if not (np.isfinite(rate) and rate > 0):
        raise ConfigError(f"rate: expected a positive recording rate in Hz, got {rate!r}")
    geometry = ArmGeometry.from_chain(chain)
    n_steps = int(round(script.duration * rate)) + 1
    t = np.linspace(0.0, script.duration, n_steps)
    s = script.warp(t / script.duration)
    positions = script.path.position(s)
    rotations = hand_rotations(geometry, positions, script.path.direction(s), script.hand_axis)
    q, residual = track_hand_poses(chain, positions, rotations)
    frames = chain.fk(q, all_links=True)
    world_T_hand = frames[:, -1]
    objects = {name: np.repeat(np.asarray(T, float)[None], n_steps, axis=0) for name, T in script.objects.items()}
    grasp = np.zeros(n_steps)
    for hold in script.holds:
        if hold.obj not in objects:
            raise ConfigError(f"hold: unknown object {hold.obj!r}; the script has {sorted(objects)}")
        inside = np.flatnonzero((s >= hold.start) & (s <= hold.end))
        if inside.size == 0:
            continue
        k0, k1 = inside[0], inside[-1]
        hand_T_obj = invert_transform(world_T_hand[k0]) @ objects[hold.obj][k0]
        objects[hold.obj][k0:k1 + 1] = world_T_hand[k0:k1 + 1] @ hand_T_obj
        objects[hold.obj][k1 + 1:] = objects[hold.obj][k1]
        grasp[k0:k1 + 1] = 1.0
    return Realisation(t=t, q=q, world_T_hand=world_T_hand, world_T_objects=objects, grasp=grasp,
                       link_poses=frames, ik_residual=residual)
