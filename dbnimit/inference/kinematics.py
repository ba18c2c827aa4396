"""What the inference needs of a robot, for all slices at once: effector pose, Jacobians, spheres.

Two implementations share one interface: :class:`ChainKinematics` wraps a
:class:`dbnimit.robots.Chain` (vectorised ``fk``/``jacobian``/``sphere_*``), and
:class:`PointKinematics` is point mode (``robot: point``): the variable *is* the effector
position, FK is the identity (thesis §5.1.2 with x_E = q).
"""

from __future__ import annotations

import copy
from typing import Callable

import numpy as np

from ..robots.chain import point_velocity_rows

__all__ = ["KinState", "ChainKinematics", "PointKinematics", "make_kinematics"]


class KinState:
    """Kinematic quantities of K configurations (one per evaluated slice).

    The tip Jacobian (``Jp``, ``Jw``) is formed when first read, and sphere Jacobians only for the
    (configuration, sphere) pairs asked for (:meth:`sphere_jacobians`): configurations evaluated
    for obstacle rows only (interpolated ones) need neither, and obstacle factors need sphere
    Jacobians only for spheres near an obstacle.
    """

    def __init__(self, p: np.ndarray, R: np.ndarray | None, Jp: np.ndarray | None = None, Jw: np.ndarray | None = None,
                 centers: np.ndarray | None = None, jacobian_of: Callable | None = None,
                 tip_jacobian: Callable[[], np.ndarray] | None = None) -> None:
        self.p = p  # (K, D) effector position
        self.R = R  # (K, 3, 3) effector rotation (None in point mode)
        self._Jp, self._Jw = Jp, Jw
        self.centers = centers  # (K, S, D) collision-sphere centres
        self._jacobian_of = jacobian_of
        self._tip_jacobian = tip_jacobian
        self._tip_rows: Callable[[slice], np.ndarray] | None = None  # tip Jacobian of a row range (ChainState)
        self._offset = 0  # first row of this state in the evaluated batch

    def _jacobian(self) -> None:
        if self._Jp is None and self._tip_jacobian is not None:
            J = self._tip_jacobian()
            self._Jp, self._Jw = J[:, :3, :], J[:, 3:, :]

    @property
    def Jp(self) -> np.ndarray:
        """(K, D, n) d p / d q."""
        self._jacobian()
        return self._Jp

    @property
    def Jw(self) -> np.ndarray | None:
        """(K, 3, n) angular Jacobian (world frame); None in point mode."""
        self._jacobian()
        return self._Jw

    def sphere_jacobians(self, rows: np.ndarray, spheres: np.ndarray) -> np.ndarray:
        """d centre / d q (P, D, n) of sphere ``spheres[i]`` at configuration ``rows[i]``."""
        if self._jacobian_of is None:
            raise ValueError("KinState.sphere_jacobians: the state was evaluated without spheres")
        return self._jacobian_of(np.asarray(rows, dtype=int), np.asarray(spheres, dtype=int))

    def take(self, start: int, stop: int) -> "KinState":
        """The state of configurations start … stop−1 (views; Jacobians still formed on demand)."""
        sl = slice(start, stop)
        of = self._jacobian_of

        def cut(a):
            return None if a is None else a[sl]

        tip, tip_rows = None, None
        if self._Jp is None and self._tip_rows is not None:
            # the parent forms the tip Jacobian of these rows only (a slice of a slice: offsets add)
            parent_rows, offset = self._tip_rows, self._offset
            tip_rows = parent_rows
            tip = lambda: parent_rows(slice(offset + start, offset + stop))  # noqa: E731
        elif self._Jp is None and self._tip_jacobian is not None:
            parent = self._tip_jacobian
            tip = lambda: parent()[sl]  # noqa: E731
        state = KinState(
            p=self.p[sl], R=cut(self.R), Jp=cut(self._Jp), Jw=cut(self._Jw), centers=cut(self.centers),
            jacobian_of=None if of is None else (lambda rows, spheres: of(np.asarray(rows) + start, spheres)),
            tip_jacobian=tip,
        )
        if tip_rows is not None:
            state._tip_rows, state._offset = tip_rows, self._offset + start
        return state


class _SphereJacobians:
    """Point Jacobians (P, 3, n) of chosen (configuration, sphere) pairs of one evaluated batch (thesis §3.6):
    column j = z_j × (c − o_j) = z_j × c + o_j × z_j (revolute) or z_j (prismatic) for the joints j that
    move the sphere (j < counts[s]), zero beyond.

    Component-major throughout, the pairs on the last axis (numpy's inner loops are then P long, not n):
    a call gathers its P columns of the state's table [z; o × z] (:meth:`ChainState.screw_table`) with
    ``take`` and forms z × c + (o × z) row by row."""

    def __init__(self, table: Callable[[], np.ndarray], centers: np.ndarray, counts: np.ndarray, n: int) -> None:
        self.table, self.centers = table, centers  # the table is formed on the first call only
        self.mask = (np.arange(n)[:, None] < np.asarray(counts)[None, :]).astype(float)  # (n, S)

    def __call__(self, rows: np.ndarray, spheres: np.ndarray) -> np.ndarray:
        """d centre / d q (P, 3, n) of sphere ``spheres[i]`` at configuration ``rows[i]`` (a transposed view)."""
        rows, spheres = np.asarray(rows, dtype=np.intp), np.asarray(spheres, dtype=np.intp)
        S = self.centers.shape[1]
        g = self.table().take(rows, axis=2)  # (6, n, P)
        c = np.ascontiguousarray(self.centers.reshape(-1, 3).take(rows * S + spheres, axis=0).T)  # (3, P)
        out = point_velocity_rows(g, c)
        out *= self.mask.take(spheres, axis=1)
        return out.transpose(2, 0, 1)


class ChainKinematics:
    """Forward kinematics of a serial chain evaluated for a batch of configurations."""

    point = False

    def __init__(self, chain) -> None:
        self.chain = chain
        self.n = int(chain.n)
        self.dim = 3
        self.name = getattr(chain, "name", "chain")
        types = list(getattr(chain, "joint_types", ["revolute"] * self.n))
        self.wrap = np.array([t == "revolute" for t in types], dtype=bool)
        self.prismatic = np.array([t == "prismatic" for t in types], dtype=bool)
        self.lower = np.asarray(getattr(chain, "lower", np.full(self.n, -np.inf)), dtype=float)
        self.upper = np.asarray(getattr(chain, "upper", np.full(self.n, np.inf)), dtype=float)
        self.velocity_limits = np.asarray(getattr(chain, "velocity_limits", np.full(self.n, np.inf)), dtype=float)
        self.acceleration_limits = np.asarray(
            getattr(chain, "acceleration_limits", np.full(self.n, np.inf)), dtype=float
        )
        self.robot_spheres = len(np.asarray(chain.sphere_radii).reshape(-1))
        self.sphere_radii = np.asarray(chain.sphere_radii, dtype=float).reshape(-1)
        # one FK pass for pose, Jacobian and spheres when the chain offers it (dbnimit.robots.Chain.state)
        self._one_pass = callable(getattr(chain, "state", None)) and hasattr(chain, "sphere_joint_counts")
        self._counts = np.asarray(chain.sphere_joint_counts) if self._one_pass else None
        self.tool_local = np.zeros((0, 3))  # spheres riding on the tool frame (a carried object): centres in it

    def with_tool_spheres(self, local: np.ndarray, radii: np.ndarray) -> "ChainKinematics":
        """A copy whose sphere model also has spheres fixed in the tool frame (centres ``local`` (P, 3), ``radii``
        (P,)): the carried object's spheres (:mod:`.carried`), after the robot's S spheres."""
        out = copy.copy(self)
        out.tool_local = np.asarray(local, dtype=float).reshape(-1, 3)
        radii = np.asarray(radii, dtype=float).reshape(-1)
        out.sphere_radii = np.concatenate([self.sphere_radii[:self.robot_spheres], radii])
        if self._counts is not None:
            out._counts = np.concatenate([self._counts[:self.robot_spheres], np.full(len(radii), self.n)])
        return out

    @property
    def sphere_joint_counts(self) -> np.ndarray | None:
        """(S,) how many leading joints move each sphere (a tool sphere: all of them); None when the chain does
        not say."""
        counts = getattr(self.chain, "sphere_joint_counts", None)
        if counts is None:
            return None
        return np.concatenate([np.asarray(counts), np.full(len(self.tool_local), self.n)])

    def _tool_centers(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(K, P, 3) world centres of the tool spheres at tool poses (p, R)."""
        # one batched matrix product (the equivalent einsum took ~30× as long on 3000 configurations)
        return p[:, None, :] + (R @ self.tool_local.T).transpose(0, 2, 1)

    def _with_tool(self, centers: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        if not len(self.tool_local):
            return centers
        return np.concatenate([centers, self._tool_centers(p, R)], axis=1)

    def evaluate(self, Q: np.ndarray, spheres: bool = False) -> KinState:
        """Effector pose and geometric Jacobian of every row of ``Q`` (K, n); with ``spheres`` also
        the collision-sphere centres and on-demand sphere Jacobians."""
        Q = np.asarray(Q, dtype=float)
        if self._one_pass:
            st = self.chain.state(Q, spheres=spheres)
            T = st.tip
            state = KinState(p=T[:, :3, 3], R=T[:, :3, :3], tip_jacobian=lambda: st.jacobian)
            state._tip_rows = st.jacobian_rows
            if spheres:
                centers = self._with_tool(st.sphere_centers, state.p, state.R)
                state.centers = centers
                state._jacobian_of = _SphereJacobians(st.screw_table, centers, self._counts, self.n)
            return state
        T = np.asarray(self.chain.fk(Q), dtype=float)
        J = np.asarray(self.chain.jacobian(Q), dtype=float)
        state = KinState(p=T[:, :3, 3], R=T[:, :3, :3], Jp=J[:, :3, :], Jw=J[:, 3:, :])
        if spheres:
            centers, dense = self.spheres(Q)
            state.centers = centers
            state._jacobian_of = lambda rows, s: dense[rows, s]
        return state

    def centers(self, Q: np.ndarray) -> np.ndarray:
        """Collision-sphere centres (K, S, 3) only (the tool spheres last)."""
        Q = np.asarray(Q, dtype=float)
        centers = np.asarray(self.chain.sphere_centers(Q), dtype=float).reshape(len(Q), -1, 3)
        if not len(self.tool_local):
            return centers
        T = np.asarray(self.chain.fk(Q), dtype=float).reshape(len(Q), 4, 4)
        return self._with_tool(centers, T[:, :3, 3], T[:, :3, :3])

    def spheres(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Collision-sphere centres (K, S, 3) and their Jacobians (K, S, 3, n), dense (the tool spheres last)."""
        Q = np.asarray(Q, dtype=float)
        centers = np.asarray(self.chain.sphere_centers(Q), dtype=float).reshape(len(Q), -1, 3)
        dense = np.asarray(self.chain.sphere_jacobians(Q), dtype=float).reshape(len(Q), -1, 3, self.n)
        if not len(self.tool_local):
            return centers, dense
        T = np.asarray(self.chain.fk(Q), dtype=float).reshape(len(Q), 4, 4)
        J = np.asarray(self.chain.jacobian(Q), dtype=float).reshape(len(Q), 6, self.n)
        tool = self._tool_centers(T[:, :3, 3], T[:, :3, :3])
        arm = tool - T[:, None, :3, 3]  # (K, P, 3): the lever from the tool frame
        # v = Jp q̇ + ω × arm  →  d c / d q = Jp − [arm]× Jw
        Jw = J[:, None, 3:, :]
        cross = np.stack([arm[..., 1, None] * Jw[:, :, 2] - arm[..., 2, None] * Jw[:, :, 1],
                          arm[..., 2, None] * Jw[:, :, 0] - arm[..., 0, None] * Jw[:, :, 2],
                          arm[..., 0, None] * Jw[:, :, 1] - arm[..., 1, None] * Jw[:, :, 0]], axis=2)
        tool_J = J[:, None, :3, :] - cross
        return np.concatenate([centers, tool], axis=1), np.concatenate([dense, tool_J], axis=1)


class PointKinematics:
    """Point mode: q is the effector position (2-D or 3-D); one collision sphere of ``radius`` at it."""

    point = True

    def __init__(self, dim: int, radius: float = 0.0, velocity_limit: float = np.inf,
                 acceleration_limit: float = np.inf) -> None:
        self.n = self.dim = int(dim)
        self.name = "point"
        self.wrap = np.zeros(self.n, dtype=bool)
        self.lower = np.full(self.n, -np.inf)
        self.upper = np.full(self.n, np.inf)
        self.velocity_limits = np.full(self.n, float(velocity_limit))
        self.acceleration_limits = np.full(self.n, float(acceleration_limit))
        self.sphere_radii = np.array([float(radius)])

    def evaluate(self, Q: np.ndarray, spheres: bool = False) -> KinState:
        """The identity map: p = q, dp/dq = I (and one sphere centred at the point)."""
        Q = np.asarray(Q, dtype=float)
        eye = np.eye(self.n)
        state = KinState(p=Q.copy(), R=None, Jp=np.broadcast_to(eye, (len(Q), self.n, self.n)), Jw=None)
        if spheres:
            state.centers = Q[:, None, :].copy()
            state._jacobian_of = lambda rows, s: np.broadcast_to(eye, (len(rows), self.n, self.n))
        return state

    def centers(self, Q: np.ndarray) -> np.ndarray:
        """One sphere centre per configuration, (K, 1, D)."""
        return np.asarray(Q, dtype=float)[:, None, :].copy()

    def spheres(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sphere centred at the point."""
        Q = np.asarray(Q, dtype=float)
        return Q[:, None, :].copy(), np.broadcast_to(np.eye(self.n), (len(Q), 1, self.n, self.n))


def make_kinematics(robot, dim: int = 3, point_radius: float = 0.0):
    """Kinematics for ``robot``: ``"point"`` (or None with a point-mode skill), a robot name, or a Chain."""
    if robot == "point":
        return PointKinematics(dim, point_radius)
    if isinstance(robot, (ChainKinematics, PointKinematics)):
        return robot
    if isinstance(robot, str):
        from .. import robots

        robot = robots.load(robot)
    return ChainKinematics(robot)
