"""A serial kinematic chain: forward kinematics and geometric Jacobians, vectorised over time.

The chain is the path of a URDF from its root link to a tip link, with fixed joints folded into
the constant transforms between actuated joints (thesis §3.5.1, eq. 3.2: the "general approach"
of composing homogeneous link transforms, no Denavit–Hartenberg parameters). All computations
loop over the joints and are numpy-vectorised over a batch of configurations ``(T, n)``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RobotModelError
from .spheres import CollisionSpheres
from .urdf import UrdfJoint

__all__ = ["Chain", "ChainState"]


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]x of a 3-vector."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A run of consecutive indices as a slice (assignment through a slice is a strided copy), else as is."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


@dataclass(frozen=True)
class _LinkAnchor:
    """Where a link frame sits: after ``joints`` actuated joints, at a constant offset."""

    joints: int
    frame_T_link: np.ndarray


def point_velocity_rows(table: np.ndarray, points: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """d point / d q (3, n, P) of points (3, P) moved by every joint: z × p + (o × z) = z × (p − o) per joint column
    of a screw table [z; o × z] (6, n, P) (prismatic joints: z); the tip Jacobian and the sphere Jacobians share it."""
    z0, z1, z2 = table[0], table[1], table[2]
    out = np.empty((3,) + table.shape[1:]) if out is None else out
    np.multiply(z1, points[2], out=out[0])
    out[0] -= z2 * points[1]
    np.multiply(z2, points[0], out=out[1])
    out[1] -= z0 * points[2]
    np.multiply(z0, points[1], out=out[2])
    out[2] -= z1 * points[0]
    out += table[3:]
    return out


class ChainState:
    """Everything one FK pass gives for a batch of T configurations (see :meth:`Chain.state`).

    ``tip`` (T, 4, 4) world_T_tip; ``sphere_centers`` (T, S, 3); ``joint_origins``/``joint_axes``
    (T, n, 3), the world origin and axis of every actuated joint: with them the Jacobian of any
    point moved by the first k joints is a cross product (thesis §3.6), so callers can form sphere
    Jacobians only for the spheres they need (:meth:`screw_table`). ``jacobian`` (T, 6, n), the tip's
    geometric Jacobian, is computed when first read.
    """

    def __init__(self, tip: np.ndarray, sphere_centers: np.ndarray, joint_origins: np.ndarray,
                 joint_axes: np.ndarray, tip_joints: int, prismatic: np.ndarray) -> None:
        self.tip, self.sphere_centers = tip, sphere_centers
        self.joint_origins, self.joint_axes = joint_origins, joint_axes
        self._tip_joints, self._prismatic = tip_joints, prismatic
        self._jacobian: np.ndarray | None = None
        self._table: np.ndarray | None = None

    def screw_table(self) -> np.ndarray:
        """(6, n, T), component-major: rows 0–2 the axis z_j (0 for a prismatic joint), rows 3–5 the constant
        o_j × z_j (z_j for a prismatic joint), so that the velocity of any point x moved by joint j is
        z × x + const (revolute z × (x − o), prismatic z); formed once, on first use. Configurations on the
        last axis: the cross products run over long rows, not over n = 6."""
        if self._table is None:
            z = self.joint_axes.transpose(2, 1, 0)  # (3, n, T)
            o = self.joint_origins.transpose(2, 1, 0)
            tab = np.empty((6,) + z.shape[1:])
            tab[:3] = z
            tab[3] = o[1] * z[2] - o[2] * z[1]
            tab[4] = o[2] * z[0] - o[0] * z[2]
            tab[5] = o[0] * z[1] - o[1] * z[0]
            if self._prismatic.any():
                tab[3:, self._prismatic] = z[:, self._prismatic]
                tab[:3, self._prismatic] = 0.0
            self._table = tab
        return self._table

    @property
    def jacobian(self) -> np.ndarray:
        """(T, 6, n) geometric Jacobian of the tip: revolute [z × (p − o); z], prismatic [z; 0]."""
        if self._jacobian is None:
            self._jacobian = self.jacobian_rows(slice(None))
        return self._jacobian

    def jacobian_rows(self, rows: slice) -> np.ndarray:
        """The tip Jacobian of the configurations ``rows`` only (the inference evaluates interpolated
        configurations for obstacle rows alone: their tip Jacobian is never read)."""
        if self._jacobian is not None:
            return self._jacobian[rows]
        tab = self.screw_table()[:, :, rows]  # (6, n, R)
        n, R = tab.shape[1], tab.shape[2]
        J = np.empty((6, n, R))
        point_velocity_rows(tab, self.tip[rows, :3, 3].T, out=J[:3])
        J[3:] = tab[:3]  # angular: z (0 for prismatic)
        if self._tip_joints < n:
            J[:, self._tip_joints:] = 0.0  # joints after the tip's link do not move it
        return np.ascontiguousarray(J.transpose(2, 0, 1))


class Chain:
    """A serial chain from ``base_link`` to ``tip_link`` with ``n`` actuated joints.

    ``fk`` and ``jacobian`` accept one configuration ``(n,)`` or a batch ``(T, n)``; Jacobians
    are geometric, 6×n, linear-velocity rows first, then angular, in the world frame
    (docs/conventions.md). ``world_T_base`` places the base (identity: base at the world origin).
    """

    def __init__(
        self,
        name: str,
        urdf_path: Path,
        path_joints: list[UrdfJoint],
        base_link: str,
        acceleration_limits: np.ndarray,
        collision_spheres: CollisionSpheres | None = None,
        world_T_base: np.ndarray | None = None,
    ) -> None:
        self.name = name
        self.urdf_path = Path(urdf_path)
        self.base_link = base_link
        self.tip_link = path_joints[-1].child if path_joints else base_link
        actuated = [j for j in path_joints if j.type != "fixed"]
        if not actuated:
            raise RobotModelError(f"{urdf_path}: the path {base_link!r} -> {self.tip_link!r} has no actuated joint")
        self.n = len(actuated)
        self.joint_names = [j.name for j in actuated]
        self.joint_types = ["prismatic" if j.type == "prismatic" else "revolute" for j in actuated]
        self.axes = np.array([j.axis for j in actuated])
        self.lower = np.array([j.lower for j in actuated])
        self.upper = np.array([j.upper for j in actuated])
        self.velocity_limits = np.array([j.velocity for j in actuated])
        self.acceleration_limits = np.broadcast_to(np.asarray(acceleration_limits, dtype=float), (self.n,)).copy()
        self.world_T_base = np.eye(4) if world_T_base is None else np.asarray(world_T_base, dtype=float).copy()

        # Fold fixed joints: frame_{i} (after joint i-1 moved) -> joint i's frame is a constant.
        self._frame_T_joint = np.zeros((self.n, 4, 4))
        self.link_names = [base_link]
        anchors = [_LinkAnchor(0, np.eye(4))]
        pending = np.eye(4)
        count = 0
        for joint in path_joints:
            pending = pending @ joint.parent_T_joint
            if joint.type != "fixed":
                self._frame_T_joint[count] = pending
                pending = np.eye(4)
                count += 1
            self.link_names.append(joint.child)
            anchors.append(_LinkAnchor(count, pending.copy()))
        self._anchors = {name: a for name, a in zip(self.link_names, anchors)}
        self._prismatic = np.array([t == "prismatic" for t in self.joint_types])
        self._K = np.array([np.zeros((3, 3)) if pri else _skew(a) for a, pri in zip(self.axes, self._prismatic)])
        self._translation_axes = np.where(self._prismatic[:, None], self.axes, 0.0)
        self._K2 = self._K @ self._K
        # frame_i -> frame_{i+1} = frame_T_joint_i · motion_i(q), motion_i = Rodrigues rotation about the axis
        # [I + sin q K + (1 − cos q) K², q a_prismatic; 0, 1] ([a]x = 0 for prismatic joints), is linear in
        # (1, sin q, 1 − cos q, q): four constant 4×4 matrices per joint
        basis = np.zeros((self.n, 4, 4, 4))
        basis[:, 0] = self._frame_T_joint
        basis[:, 1, :3, :3] = self._frame_T_joint[:, :3, :3] @ self._K
        basis[:, 2, :3, :3] = self._frame_T_joint[:, :3, :3] @ self._K2
        basis[:, 3, :3, 3] = np.einsum("jab,jb->ja", self._frame_T_joint[:, :3, :3], self._translation_axes)
        # the same step as ONE product per joint over the batch: [3 × 4 frame rows] @ [B_0 | B_1 | B_2 (| B_3)]
        # (4 × 4m), then frame_{i+1} = Y_0 + sin q Y_1 + (1 − cos q) Y_2 (+ q Y_3); a revolute joint has no B_3,
        # a prismatic one only B_0 and B_3 (_affine)
        self._step_terms = [(0, 3) if pri else (0, 1, 2) for pri in self._prismatic]
        self._step_cat = [np.ascontiguousarray(np.concatenate([basis[i, m] for m in terms], axis=1))
                          for i, terms in enumerate(self._step_terms)]
        # a revolute joint about ±e_k turns only the frame columns a = k+1, b = k+2 (mod 3):
        # [x_a, x_b] ← [c x_a + s x_b, c x_b − s x_a] with s = sin(±q) — two columns instead of a 4 × 12 product
        self._principal = [None] * self.n
        for i, (axis, pri) in enumerate(zip(self.axes, self._prismatic)):
            k = int(np.argmax(np.abs(axis)))
            if not pri and abs(abs(axis[k]) - 1.0) < 1e-15 and np.count_nonzero(axis) == 1:
                self._principal[i] = ((k + 1) % 3, (k + 2) % 3, float(np.sign(axis[k])))
        # joint i's origin [p; 1] and axis [R a; 0] in the frame after joint i−1 (Chain.state)
        vectors = np.zeros((self.n, 4, 2))
        vectors[:, :3, 0] = self._frame_T_joint[:, :3, 3]
        vectors[:, 3, 0] = 1.0
        vectors[:, :3, 1] = np.einsum("jab,jb->ja", self._frame_T_joint[:, :3, :3], self.axes)
        self._joint_vectors = vectors
        self.collision_spheres = collision_spheres if collision_spheres is not None else CollisionSpheres.empty()
        self._bind_spheres()

    # ------------------------------------------------------------------ helpers
    def _as_batch(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        batch = q[None] if single else q
        if batch.ndim != 2 or batch.shape[1] != self.n:
            raise RobotModelError(f"chain {self.name!r}: q has shape {q.shape}; expected ({self.n},) or (T, {self.n})")
        return batch, single

    def _affine(self, q: np.ndarray) -> np.ndarray:
        """World frames after each joint as their top 3 × 4 rows, joint-major (n+1, T, 3, 4) (the last row of a
        rigid transform is [0 0 0 1]). Per joint one 2-D product over the whole batch — (T·3, 4) @ frame_T_joint,
        then the two columns a revolute joint about a coordinate axis turns, or (T·3, 4) @ [B_0 | B_1 | B_2 (| B_3)]
        and m − 1 scaled additions for any other axis: no batched 4 × 4 products (numpy loops those per
        configuration)."""
        T = q.shape[0]
        out = np.empty((self.n + 1, T, 3, 4))
        out[0] = self.world_T_base[:3]
        sin, cos = np.sin(q), np.cos(q)
        sin3 = np.repeat(sin.T, 3, axis=1)  # (n, T·3): one value per frame row
        cos3 = np.repeat(cos.T, 3, axis=1)
        coef = (None, sin, 1.0 - cos, q)  # (T, n) each: the factors of B_1, B_2, B_3
        for i, terms in enumerate(self._step_terms):
            rows = out[i].reshape(T * 3, 4)
            principal = self._principal[i]
            if principal is not None:
                a, b, sign = principal
                nxt = out[i + 1].reshape(T * 3, 4)
                np.matmul(rows, self._frame_T_joint[i], out=nxt)
                s, c = sin3[i] * sign, cos3[i]
                xa = nxt[:, a].copy()
                xb = nxt[:, b]
                nxt[:, a] = c * xa + s * xb
                nxt[:, b] = c * xb - s * xa
                continue
            Y = (rows @ self._step_cat[i]).reshape(T, 3, 4 * len(terms))
            nxt = out[i + 1]
            nxt[...] = Y[..., :4]
            for j, m in enumerate(terms[1:], start=1):
                nxt += coef[m][:, i, None, None] * Y[..., 4 * j:4 * j + 4]
        return out

    def _after(self, q: np.ndarray) -> np.ndarray:
        """World frames after each joint in joint-major layout (n+1, T, 4, 4) (:meth:`_affine` plus the
        constant last row)."""
        top = self._affine(q)
        after = np.zeros(top.shape[:2] + (4, 4))
        after[:, :, :3] = top
        after[:, :, 3, 3] = 1.0
        return after

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World frames after each joint (T, n+1, 4, 4) and world_T_joint_i before motion (T, n, 4, 4)."""
        T = q.shape[0]
        after = self._after(q)
        joint = (after[:-1].reshape(self.n, T * 4, 4) @ self._frame_T_joint).reshape(self.n, T, 4, 4)
        return after.transpose(1, 0, 2, 3), joint.transpose(1, 0, 2, 3)

    def _anchor(self, link: str | None) -> _LinkAnchor:
        if link is None:
            link = self.tip_link
        anchor = self._anchors.get(link)
        if anchor is None:
            raise RobotModelError(f"{self.urdf_path}: link {link!r} is not on the chain; expected one of {self.link_names}")
        return anchor

    @staticmethod
    def _point_jacobian(joint: np.ndarray, prismatic: np.ndarray, axes: np.ndarray, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Linear (T, P, 3, n) and angular (T, 3, n) Jacobian of world points moved by the first k joints."""
        T, n = joint.shape[:2]
        z = np.einsum("tjab,jb->tja", joint[:, :, :3, :3], axes)  # (T, n, 3) joint axes in world
        origin = joint[:, :, :3, 3]  # (T, n, 3)
        lin = np.zeros((T, points.shape[1], 3, n))
        ang = np.zeros((T, 3, n))
        if k == 0:
            return lin, ang
        zk, ok = z[:, :k], origin[:, :k]
        lever = points[:, :, None, :] - ok[:, None, :, :]  # (T, P, k, 3)
        zb = zk[:, None]
        rev_lin = np.stack([zb[..., 1] * lever[..., 2] - zb[..., 2] * lever[..., 1],
                            zb[..., 2] * lever[..., 0] - zb[..., 0] * lever[..., 2],
                            zb[..., 0] * lever[..., 1] - zb[..., 1] * lever[..., 0]], axis=-1)  # z × lever
        pri = prismatic[:k]
        lin_k = np.where(pri[None, None, :, None], zk[:, None], rev_lin)
        lin[..., :k] = np.swapaxes(lin_k, -1, -2)
        ang[..., :k] = np.swapaxes(np.where(pri[None, :, None], 0.0, zk), -1, -2)
        return lin, ang

    # ------------------------------------------------------------------ public API
    def fk(self, q: np.ndarray, all_links: bool = False) -> np.ndarray:
        """world_T_tip (4, 4) for q (n,), or (T, 4, 4) for q (T, n); with ``all_links`` every link of
        ``link_names`` ((L, 4, 4) or (T, L, 4, 4)). Composition of link transforms, thesis §3.5.1 eq. 3.2."""
        batch, single = self._as_batch(q)
        after, _ = self._frames(batch)
        if all_links:
            out = np.stack([after[:, a.joints] @ a.frame_T_link for a in (self._anchors[n] for n in self.link_names)], axis=1)
        else:
            a = self._anchor(None)
            out = after[:, a.joints] @ a.frame_T_link
        return out[0] if single else out

    def jacobian(self, q: np.ndarray, link: str | None = None) -> np.ndarray:
        """Geometric Jacobian (6, n) or (T, 6, n) of ``link`` (default: the tip) in the world frame:
        revolute column [z × (p − o); z], prismatic [z; 0] (thesis §3.6, Computation of the
        Jacobian); joints after the link give zero columns."""
        batch, single = self._as_batch(q)
        anchor = self._anchor(link)
        after, joint = self._frames(batch)
        point = (after[:, anchor.joints] @ anchor.frame_T_link)[:, None, :3, 3]
        lin, ang = self._point_jacobian(joint, self._prismatic, self.axes, point, anchor.joints)
        J = np.concatenate([lin[:, 0], ang], axis=1)
        return J[0] if single else J

    # ------------------------------------------------------------------ collision spheres
    def _bind_spheres(self) -> None:
        spheres = self.collision_spheres
        groups: dict[int, list[int]] = {}
        local = np.zeros((len(spheres), 4))
        for s, link in enumerate(spheres.links):
            anchor = self._anchors.get(link)
            if anchor is None:
                raise RobotModelError(
                    f"{spheres.source}: sphere {s} is on link {link!r}, which is not on the chain {self.link_names}"
                )
            local[s] = anchor.frame_T_link @ np.append(spheres.centers[s], 1.0)
            groups.setdefault(anchor.joints, []).append(s)
        self._sphere_groups = {k: np.array(v) for k, v in groups.items()}
        self._sphere_anchor_joint = np.zeros(len(spheres), dtype=int)  # frame index in _frames' `after`
        for k, idx in self._sphere_groups.items():
            self._sphere_anchor_joint[idx] = k
        self._sphere_local = local  # centre in the frame after the anchoring joint (homogeneous)
        self._sphere_products = [(k, _as_slice(idx), np.ascontiguousarray(local[idx].T))
                                 for k, idx in sorted(self._sphere_groups.items())]

    def with_spheres(self, spheres: CollisionSpheres) -> "Chain":
        """A copy of the chain with another sphere table (e.g. the closed gripper at an opening,
        :func:`dbnimit.robots.opening.at_width`); the kinematics are shared."""
        out = copy.copy(self)
        out.collision_spheres = spheres
        out._bind_spheres()
        return out

    @property
    def sphere_radii(self) -> np.ndarray:
        """(S,) radii of the collision spheres (m)."""
        return self.collision_spheres.radii

    def sphere_centers(self, q: np.ndarray) -> np.ndarray:
        """World centres of the collision spheres, (S, 3) for q (n,) or (T, S, 3) for q (T, n)."""
        batch, single = self._as_batch(q)
        out = self._centers(self._affine(batch))
        return out[0] if single else out

    def _centers(self, top: np.ndarray) -> np.ndarray:
        """Sphere centres (T, S, 3) from the joint-major frame rows of :meth:`_affine`: one 2-D product per
        anchoring frame (the collision sweep evaluates thousands of configurations per check)."""
        T = top.shape[1]
        centers = np.empty((T, len(self.collision_spheres), 3))
        for k, idx, local_T in self._sphere_products:
            centers[:, idx] = (top[k].reshape(T * 3, 4) @ local_T).reshape(T, 3, -1).transpose(0, 2, 1)
        return centers

    def sphere_jacobians(self, q: np.ndarray) -> np.ndarray:
        """d centre / d q of every sphere, (S, 3, n) or (T, S, 3, n) (linear rows of the point Jacobian)."""
        batch, single = self._as_batch(q)
        after, joint = self._frames(batch)
        out = np.zeros((batch.shape[0], len(self.collision_spheres), 3, self.n))
        for k, idx in self._sphere_groups.items():
            points = np.einsum("tab,sb->tsa", after[:, k, :3], self._sphere_local[idx])
            lin, _ = self._point_jacobian(joint, self._prismatic, self.axes, points, k)
            out[:, idx] = lin
        return out[0] if single else out

    @property
    def sphere_joint_counts(self) -> np.ndarray:
        """(S,) how many leading joints move each collision sphere (its Jacobian columns beyond are zero)."""
        return self._sphere_anchor_joint.copy()

    def state(self, q: np.ndarray, spheres: bool = True) -> ChainState:
        """Tip pose, tip Jacobian, sphere centres and joint axes/origins of a batch (T, n) from ONE
        frame computation (fk + jacobian + sphere_centers would compute the frames three times);
        ``spheres`` False leaves the sphere centres empty (T, 0, 3) (IK needs the tip only).

        Only the products needed are formed: joint origins and axes as one matrix–vector product per
        joint frame (world_T_frame · [origin; 1] and · [R a; 0], not the full world_T_joint), sphere
        centres one product per anchoring frame."""
        batch, _ = self._as_batch(q)
        T = batch.shape[0]
        top = self._affine(batch)  # (n+1, T, 3, 4)
        anchor = self._anchor(None)
        tip = np.zeros((T, 4, 4))
        tip[:, :3] = (top[anchor.joints].reshape(T * 3, 4) @ anchor.frame_T_link).reshape(T, 3, 4)
        tip[:, 3, 3] = 1.0
        # (n, T·3, 4) @ (n, 4, 2), 2-D products on contiguous frames: column 0 = joint origin, 1 = joint axis
        oa = (top[:-1].reshape(self.n, T * 3, 4) @ self._joint_vectors).reshape(self.n, T, 3, 2)
        origins = oa[..., 0].transpose(1, 0, 2)
        axes = oa[..., 1].transpose(1, 0, 2)
        centers = self._centers(top) if spheres else np.empty((T, 0, 3))
        return ChainState(tip, centers, origins, axes, anchor.joints, self._prismatic)

    def __repr__(self) -> str:
        return f"Chain({self.name!r}, n={self.n}, {self.base_link!r} -> {self.tip_link!r})"
