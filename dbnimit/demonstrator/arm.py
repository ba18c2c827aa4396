"""HAL's arm geometry and the mapping of task-space hand paths to joint angles (thesis §3.3.1, §3.6).

HAL's hand is rigid with its forearm (no wrist): the hand pose has six numbers but the chain only
reaches a 5-D set of them, because the elbow must lie on the sphere of radius L1 (upper arm)
around the shoulder. A demonstration therefore asks for what a human keeps fixed — the hand
position and the world direction of one hand axis (the palm facing down, the bottle's axis, the
sponge facing the board) — and the roll about that axis is chosen so that the elbow constraint
holds exactly. The resulting pose targets are reachable, so the damped least-squares IK
(``dbnimit.ik.solve``, method ``dls``), warm-started from the previous step, tracks them exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, DataError
from ..ik import IKSettings, solve

__all__ = ["ELBOW_PREFERENCE", "ArmGeometry", "aligned_rotation", "closed_form_joints", "feasible_hand_rotation", "track_hand_poses"]

ELBOW_PREFERENCE = np.array([0.0, -0.5, -1.0]) / np.sqrt(1.25)
"""Of the two elbow positions a hand pose allows, the one farther along this direction is taken."""


@dataclass(frozen=True)
class ArmGeometry:
    """Shoulder centre (world), upper-arm length L1 and elbow-to-hand length L2 of a HAL-like chain."""

    shoulder: np.ndarray
    upper_arm: float
    forearm: float

    @classmethod
    def from_chain(cls, chain) -> "ArmGeometry":
        """Read the lengths off the chain's zero pose (links 'upper_arm', 'forearm' and the tip)."""
        names = list(chain.link_names)
        try:
            frames = chain.fk(np.zeros(chain.n), all_links=True)
            s = frames[names.index("upper_arm"), :3, 3]
            e = frames[names.index("forearm"), :3, 3]
        except ValueError:
            raise ConfigError(f"{chain.name}: expected a HAL-like chain with links 'upper_arm' and 'forearm'") from None
        tip = frames[-1, :3, 3]
        forearm_x = frames[names.index("forearm"), :3, 0]
        if np.linalg.norm(np.cross(tip - e, forearm_x)) > 1e-9:
            raise ConfigError(f"{chain.name}: expected the tip on the forearm's x axis (HAL convention)")
        return cls(shoulder=s.copy(), upper_arm=float(np.linalg.norm(e - s)), forearm=float(np.linalg.norm(tip - e)))


def aligned_rotation(hand_axis: np.ndarray, world_axis: np.ndarray) -> Rotation:
    """The smallest rotation taking the unit vector ``hand_axis`` onto ``world_axis``."""
    a = np.asarray(hand_axis, float) / np.linalg.norm(hand_axis)
    b = np.asarray(world_axis, float) / np.linalg.norm(world_axis)
    rot, _ = Rotation.align_vectors(b[None], a[None])
    return rot


def feasible_hand_rotation(geometry: ArmGeometry, position: np.ndarray, hand_axis: np.ndarray,
                           world_axis: np.ndarray, reference: Rotation | None = None) -> Rotation | None:
    """A hand orientation with ``hand_axis`` along ``world_axis`` whose forearm puts the elbow on the
    shoulder sphere, or None if no roll about ``world_axis`` achieves that at ``position``.

    The forearm direction x(ψ) = Rot(n, ψ) R0 e_x must satisfy d·x(ψ) = (|d|² + L2² − L1²)/(2 L2) with
    d = position − shoulder (law of cosines in the shoulder-elbow-hand triangle): A cos ψ + B sin ψ = c.
    Of the two roots the one closer to ``reference`` is returned, else the one whose elbow lies
    farther along ELBOW_PREFERENCE (down and out to the side, as a seated person's right arm).
    """
    n = np.asarray(world_axis, float) / np.linalg.norm(world_axis)
    R0 = aligned_rotation(hand_axis, n)
    d = np.asarray(position, float) - geometry.shoulder
    L1, L2 = geometry.upper_arm, geometry.forearm
    v = R0.apply([1.0, 0.0, 0.0])
    v_par = (n @ v) * n
    v_perp = v - v_par
    A = d @ v_perp
    B = d @ np.cross(n, v_perp)
    c = (d @ d + L2**2 - L1**2) / (2.0 * L2) - d @ v_par
    r = float(np.hypot(A, B))
    if r < 1e-12 or abs(c) > r:
        return None
    base, half = np.arctan2(B, A), np.arccos(np.clip(c / r, -1.0, 1.0))
    options = [Rotation.from_rotvec(n * (base + s * half)) * R0 for s in (1.0, -1.0)]
    if reference is not None:
        return min(options, key=lambda R: (R * reference.inv()).magnitude())
    elbows = [np.asarray(position) - L2 * R.apply([1.0, 0.0, 0.0]) for R in options]
    return options[int(np.argmax([e @ ELBOW_PREFERENCE for e in elbows]))]


def closed_form_joints(geometry: ArmGeometry, position: np.ndarray, rotation: Rotation,
                       previous: np.ndarray | None = None) -> np.ndarray:
    """HAL joint angles (6,) for a reachable hand pose, resolving the chain's one redundant direction
    (upper-arm roll against the elbow) the human way: the elbow bends about the upper arm's own z
    axis, so elbow_y stays near 0, away from the z-y-x cardan singularity at ±90° (thesis §3.3.1).
    Of the two rolls that do this, the one nearer ``previous`` (else the smaller) is taken."""
    f = rotation.apply([1.0, 0.0, 0.0])                      # forearm direction (the hand is rigid with it)
    elbow = np.asarray(position, float) - geometry.forearm * f
    a = elbow - geometry.shoulder
    a = a / np.linalg.norm(a)
    qz, qy = np.arctan2(a[1], a[0]), -np.arcsin(np.clip(a[2], -1.0, 1.0))
    g = Rotation.from_euler("ZY", [qz, qy]).inv().apply(f)   # forearm in the un-rolled upper-arm frame
    roll = np.arctan2(g[2], g[1])
    options = [roll, roll - np.pi if roll > 0 else roll + np.pi]
    if previous is None:
        qx = min(options, key=abs)
    else:
        qx = min(options, key=lambda r: abs(_wrap(r - previous[2])))
    world_R_upper = Rotation.from_euler("ZYX", [qz, qy, qx])
    q = np.concatenate([[qz, qy, qx], (world_R_upper.inv() * rotation).as_euler("ZYX")])
    if previous is not None:   # the same angles, as close to the previous step as 2π allows
        q = previous + _wrap(q - previous)
    return q


def _wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a, float) + np.pi) % (2.0 * np.pi) - np.pi


def track_hand_poses(chain, positions: np.ndarray, rotations: Rotation,
                     settings: IKSettings | None = None, tol: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (T, n) for the hand poses (T) and the pose residual per step (T,).

    Each step starts from the closed-form, human-like joints (:func:`closed_form_joints`, continuous
    with the previous step) and is polished by DLS IK (``dbnimit.ik.solve``); a step whose residual
    stays above ``100 * tol`` is a DataError. (DLS warm-started from the previous step alone drifts
    along HAL's self-motion into the ±90° limit of elbow_y: docs/demonstrator.md.)
    """
    settings = IKSettings.for_pose_targets() if settings is None else settings
    geometry = ArmGeometry.from_chain(chain)
    T = len(positions)
    targets = np.tile(np.eye(4), (T, 1, 1))
    targets[:, :3, :3] = rotations.as_matrix()
    targets[:, :3, 3] = positions
    q = np.zeros((T, chain.n))
    residual = np.zeros(T)
    previous = None
    lower, upper = np.asarray(chain.lower, float), np.asarray(chain.upper, float)
    for k in range(T):
        guess = closed_form_joints(geometry, positions[k], rotations[k], previous)
        if np.any(guess < lower) or np.any(guess > upper):
            raise DataError(f"hand path step {k}: the arm pose for {positions[k].round(3).tolist()} leaves HAL's "
                            f"joint limits ({np.degrees(guess).round(1).tolist()} deg)")
        result = solve(chain, targets[k], q0=guess, method="dls", tol=tol, max_iter=100, settings=settings)
        if result.residual > 100 * tol:
            raise DataError(f"hand path step {k}: IK residual {result.residual:.2e} at {positions[k].round(3).tolist()}; "
                            "the hand pose is out of HAL's reach")
        q[k], residual[k] = result.q, result.residual
        previous = result.q
    return q, residual
