"""A small serial arm with the Chain interface and synthetic problems, for tests and examples.

:class:`ToyArm` implements what the inference uses of :class:`dbnimit.robots.Chain` (vectorised
``fk``/``jacobian``/``sphere_centers``/``sphere_jacobians``) for revolute joints given by axis and
link offset, without a URDF; its Jacobians are the textbook geometric ones (z_i × (p − p_i), z_i).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .kinematics import ChainKinematics, PointKinematics
from .problem import Problem, make_problem
from .settings import InferenceSettings

__all__ = ["ToyArm", "straight_skill_problem", "numeric_slice_jacobian", "numeric_pair_jacobians"]


class ToyArm:
    """Revolute chain: frame_i = frame_{i−1} · Rot(axis_i, q_i) · Trans(offset_i); spheres at link midpoints and tip."""

    def __init__(self, axes=((0, 0, 1), (0, 1, 0), (0, 1, 0), (1, 0, 0)),
                 offsets=((0, 0, 0.3), (0.3, 0, 0), (0.25, 0, 0), (0.08, 0, 0)),
                 base=(0.0, 0.0, 0.0), sphere_radius: float = 0.03) -> None:
        self.axes = np.asarray(axes, dtype=float)
        self.offsets = np.asarray(offsets, dtype=float)
        self.base = np.asarray(base, dtype=float)
        self.n = len(self.axes)
        self.name = "toy_arm"
        self.joint_types = ["revolute"] * self.n
        self.joint_names = [f"j{i}" for i in range(self.n)]
        self.lower = np.full(self.n, -np.pi)
        self.upper = np.full(self.n, np.pi)
        self.velocity_limits = np.full(self.n, 2.0)
        self.acceleration_limits = np.full(self.n, 10.0)
        # sphere rows: (link index, fraction of the link offset)
        self._spheres = [(i, f) for i in range(self.n) for f in (0.5, 1.0)]
        self.sphere_radii = np.full(len(self._spheres), float(sphere_radius))

    def _frames(self, Q: np.ndarray):
        """Joint origins (K, n, 3), joint axes in world (K, n, 3), rotations after each joint (K, n, 3, 3)."""
        K = len(Q)
        R = np.broadcast_to(np.eye(3), (K, 3, 3)).copy()
        p = np.broadcast_to(self.base, (K, 3)).copy()
        origins, zs, Rs = [], [], []
        for i in range(self.n):
            origins.append(p.copy())
            zs.append(R @ self.axes[i])
            R = R @ Rotation.from_rotvec(Q[:, i, None] * self.axes[i]).as_matrix()
            Rs.append(R.copy())
            p = p + R @ self.offsets[i]
        return np.stack(origins, 1), np.stack(zs, 1), np.stack(Rs, 1), p

    def fk(self, q: np.ndarray) -> np.ndarray:
        """world_T_tip (4, 4) or (K, 4, 4)."""
        Q = np.atleast_2d(q)
        _, _, Rs, p = self._frames(Q)
        T = np.zeros((len(Q), 4, 4))
        T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = Rs[:, -1], p, 1.0
        return T[0] if np.ndim(q) == 1 else T

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, n) or (K, 6, n): linear rows, then angular."""
        Q = np.atleast_2d(q)
        origins, zs, _, p = self._frames(Q)
        J = np.concatenate([np.cross(zs, p[:, None, :] - origins), zs], axis=2).transpose(0, 2, 1)
        return J[0] if np.ndim(q) == 1 else J

    def sphere_centers(self, q: np.ndarray) -> np.ndarray:
        """Centres (S, 3) or (K, S, 3)."""
        Q = np.atleast_2d(q)
        origins, _, Rs, p = self._frames(Q)
        c = np.stack([origins[:, i] + f * (Rs[:, i] @ self.offsets[i]) for i, f in self._spheres], 1)
        return c[0] if np.ndim(q) == 1 else c

    def sphere_jacobians(self, q: np.ndarray) -> np.ndarray:
        """d centre / d q (S, 3, n) or (K, S, 3, n)."""
        Q = np.atleast_2d(q)
        origins, zs, _, _ = self._frames(Q)
        c = self.sphere_centers(Q)
        links = np.array([link for link, _ in self._spheres])
        moves = (np.arange(self.n)[None, :] <= links[:, None]).astype(float)  # (S, n): joint i moves sphere s
        J = np.cross(zs[:, None, :, :], c[:, :, None, :] - origins[:, None, :, :]) * moves[None, :, :, None]
        J = np.swapaxes(J, 2, 3)
        return J[0] if np.ndim(q) == 1 else J


def straight_skill_problem(kin=None, L: int = 20, obstacles=(), settings: InferenceSettings | None = None,
                           joints: bool = False, pose: bool = False, object_frame: bool = False) -> Problem:
    """A pick-and-place-like problem: reach 'mug' early (σ 1 cm), 'target' late, free in between."""
    kin = kin or ChainKinematics(ToyArm())
    D = kin.dim
    t = np.linspace(0.0, 4.0, L)
    if kin.point:
        mug, target, start = np.r_[0.4, 0.2, 0.3][:D], np.r_[0.4, -0.2, 0.3][:D], np.r_[0.2, 0.0, 0.5][:D]
    else:
        mug, target, start = np.array([0.4, 0.2, 0.3]), np.array([0.4, -0.2, 0.3]), np.array([0.0, 0.3, 0.6, 0.0])
    s = np.linspace(0, 1, L)[:, None]
    var_mug = np.where((s > 0.15) & (s < 0.35), 1e-4, np.where((s > 0.1) & (s < 0.5), 1e-2, np.inf)) * np.ones(D)
    var_tgt = np.where(s > 0.65, 1e-4, np.where(s > 0.5, 1e-2, np.inf)) * np.ones(D)
    offset = np.r_[0.0, 0.0, 0.05][:D]
    rel_mug = dict(object="mug", mean=np.broadcast_to(offset, (L, D)), var=var_mug, obj_p=mug)
    rel_tgt = dict(object="target", mean=np.broadcast_to(offset, (L, D)), var=var_tgt, obj_p=target)
    if object_frame:
        a = 0.4
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])[:D, :D]
        rel_mug.update(frame="object", obj_R=R, mean=np.broadcast_to(np.r_[0.03, -0.02, 0.05][:D], (L, D)))
    if pose:
        rel_tgt.update(dims="pose", mean=np.concatenate([np.broadcast_to(offset, (L, 3)), np.zeros((L, 3))], 1),
                       var=np.concatenate([var_tgt, np.where(s > 0.8, 0.05, np.inf) * np.ones(3)], 1),
                       rot_mean=Rotation.from_euler("y", 1.2).as_quat())
    jm = jv = None
    if joints:
        jm = np.tile(start, (L, 1)) + 0.1
        jv = np.full((L, kin.n), 0.5)
    return make_problem(kin, t, [rel_mug, rel_tgt], jm, jv, obstacles, start, settings)


def numeric_slice_jacobian(problem: Problem, Q: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    """(L, rows, n) central differences of ``problem.slice_residuals`` at ``Q``: what a factor's analytic
    slice Jacobian is checked against (docs/new_factor.md)."""
    Q = np.asarray(Q, dtype=float)
    columns = []
    for i in range(Q.shape[1]):
        dq = np.zeros(Q.shape[1])
        dq[i] = eps
        columns.append((problem.slice_residuals(Q + dq)[0] - problem.slice_residuals(Q - dq)[0]) / (2 * eps))
    return np.stack(columns, axis=-1)


def numeric_pair_jacobians(problem: Problem, Qa: np.ndarray, Qb: np.ndarray,
                           eps: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Central differences (L−1, rows, n) of ``problem.pair_residuals`` with respect to the first and the
    second slice of each pair: the reference for a pair factor's analytic Jacobians."""
    Qa, Qb = np.asarray(Qa, dtype=float), np.asarray(Qb, dtype=float)
    da, db = [], []
    for i in range(Qa.shape[1]):
        dq = np.zeros(Qa.shape[1])
        dq[i] = eps
        da.append((problem.pair_residuals(Qa + dq, Qb)[0] - problem.pair_residuals(Qa - dq, Qb)[0]) / (2 * eps))
        db.append((problem.pair_residuals(Qa, Qb + dq)[0] - problem.pair_residuals(Qa, Qb - dq)[0]) / (2 * eps))
    return np.stack(da, axis=-1), np.stack(db, axis=-1)
