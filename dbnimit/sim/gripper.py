"""The gripper of a :class:`~dbnimit.sim.World`'s robot: finger joints, their open and closed
positions, and grasping an object with a fixed constraint to the tip link (mixed into World)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import RobotModelError, SceneError
from ..poses import invert_transform, matrix_to_pose

__all__ = ["Gripper"]


class Gripper:
    """The finger joints (every movable joint outside the chain unless a profile or ``gripper=`` says
    otherwise), their commands, and :meth:`grasp` / :meth:`release`. Needs the robot handle's
    ``robot_id``, ``tip_index``, ``_robot_link`` and ``_require_robot``, and the bodies' ``_body`` and ``_com_pose``."""

    def _setup_gripper(self, joints: dict, gripper: dict | None, urdf: Path) -> None:
        """Finger joints = movable joints outside the chain. Unless ``gripper={joint: (open, closed)}``
        says otherwise, the end of the joint range that spreads the finger links farther apart is
        "open" (URDFs differ: the Panda opens at its upper limits, Zora at its lower ones)."""
        movable = {self._pb.JOINT_REVOLUTE, self._pb.JOINT_PRISMATIC}
        chain_joints = set(self.chain.joint_names)
        from ..robots.profile import gripper_of

        contacts: list[str] | None = None
        if gripper is None:     # a robot profile's gripper (docs/robots.md): its joints and the links that hold
            gripper, contacts = gripper_of(self.chain.name, self.chain.urdf_path)
        if gripper is None:
            fingers = {
                name: (lower, upper)
                for name, (_, jtype, lower, upper, _) in joints.items()
                if jtype in movable and name not in chain_joints and lower < upper
            }
            gripper = self._orient_finger_ranges(joints, fingers)
        unknown = [name for name in gripper if name not in joints]
        if unknown:
            raise RobotModelError(f"{urdf}: gripper joints {unknown} not found in the URDF")
        self.finger_joint_names = list(gripper)
        self._finger_indices = [joints[name][0] for name in gripper]
        # the links that must touch an object to hold it (a joint's child link has the joint's index)
        self._contact_indices = [self._robot_link(name) for name in contacts] if contacts else self._finger_indices
        self._finger_open = np.array([gripper[name][0] for name in gripper], dtype=float)
        self._finger_closed = np.array([gripper[name][1] for name in gripper], dtype=float)
        self._finger_forces = [joints[name][4] if joints[name][4] > 0 else 20.0 for name in gripper]
        self._reset_fingers(self._finger_open)
        self._command_fingers(self._finger_open)

    def _reset_fingers(self, values: np.ndarray) -> None:
        for index, value in zip(self._finger_indices, values):
            self.client.resetJointState(self.robot_id, index, float(value), 0.0)

    def _finger_spread(self, indices: list[int], values: np.ndarray) -> float:
        """Sum of pairwise distances between the finger link frames (and the tip) at finger positions ``values``."""
        for index, value in zip(indices, values):
            self.client.resetJointState(self.robot_id, index, float(value), 0.0)
        links = list(indices) + [self.tip_index]
        pts = np.array([self.client.getLinkState(self.robot_id, i, computeForwardKinematics=True)[4] for i in links])
        return float(np.sum(np.linalg.norm(pts[:, None] - pts[None], axis=-1)))

    def _orient_finger_ranges(self, joints: dict, ranges: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        if not ranges:
            return {}
        indices = [joints[name][0] for name in ranges]
        lower = np.array([r[0] for r in ranges.values()])
        upper = np.array([r[1] for r in ranges.values()])
        upper_opens = self._finger_spread(indices, upper) >= self._finger_spread(indices, lower)
        return {name: ((hi, lo) if upper_opens else (lo, hi)) for name, (lo, hi) in ranges.items()}
    def gripper_positions(self) -> np.ndarray:
        """Current positions of the finger joints (``finger_joint_names`` order)."""
        self._require_robot()
        return np.array([s[0] for s in self.client.getJointStates(self.robot_id, self._finger_indices)])

    def _command_fingers(self, q: np.ndarray) -> None:
        if self._finger_indices:
            self.client.setJointMotorControlArray(
                self.robot_id,
                self._finger_indices,
                self._pb.POSITION_CONTROL,
                targetPositions=np.asarray(q, float).tolist(),
                forces=self._finger_forces,
            )

    # ----------------------------------------------------------------- grasping
    @property
    def held_object(self) -> str | None:
        """Name of the object attached to the gripper, or None."""
        return self._held[0] if self._held else None

    def _move_fingers(self, target: np.ndarray, max_steps: int) -> None:
        """Command the fingers to ``target`` and step until they stop moving (or ``max_steps`` steps)."""
        self._command_fingers(target)
        previous = self.gripper_positions()
        for k in range(0, int(max_steps), 10):
            self.step(min(10, int(max_steps) - k))
            current = self.gripper_positions()
            if np.max(np.abs(current - previous)) < 1e-5:
                break
            previous = current

    def open_gripper(self, steps: int = 480) -> None:
        """Open the fingers, stepping until they stop (at most ``steps`` physics steps)."""
        self._require_robot()
        self._move_fingers(self._finger_open, steps)

    def grasp(self, object_name: str, tolerance: float = 0.005, steps: int = 480) -> bool:
        """Close the fingers on ``object_name``; if every finger is then within ``tolerance`` (m) of it,
        attach it to the tip link with a fixed constraint keeping the current relative pose and return
        True. Otherwise reopen the fingers and return False (nothing attached)."""
        self._require_robot()
        body = self._body(object_name)
        if body.kind != "object":
            raise SceneError(f"grasp: {object_name!r} is a {body.kind}, not a graspable object")
        if self._held is not None:
            raise SceneError(f"grasp: already holding {self._held[0]!r}; call release() first")
        if not self._finger_indices:
            raise SceneError(f"grasp: robot {self.chain.name!r} has no finger joints outside its chain")
        self._move_fingers(self._finger_closed, steps)
        p = self.client
        finger_links = self._contact_indices
        touching = [
            bool(p.getClosestPoints(self.robot_id, body.body_id, float(tolerance), linkIndexA=link))
            for link in finger_links
        ]
        if not all(touching):
            self.open_gripper(steps)
            return False
        self._command_fingers(self.gripper_positions())  # hold the fingers where they stopped
        tip_com = self._com_pose(self.robot_id, self.tip_index)
        obj_com = self._com_pose(body.body_id, -1)
        tip_T_obj = invert_transform(tip_com) @ obj_com
        rel_p, rel_q = matrix_to_pose(tip_T_obj)
        constraint = p.createConstraint(
            self.robot_id,
            self.tip_index,
            body.body_id,
            -1,
            self._pb.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            rel_p.tolist(),
            [0.0, 0.0, 0.0],
            parentFrameOrientation=rel_q.tolist(),
            childFrameOrientation=[0.0, 0.0, 0.0, 1.0],
        )
        self._held = (object_name, constraint)
        return True

    def release(self, steps: int = 480) -> str | None:
        """Detach the held object (if any) and open the fingers; returns the released object's name."""
        self._require_robot()
        name = None
        if self._held is not None:
            name, constraint = self._held
            self.client.removeConstraint(constraint)
            self._held = None
        self.open_gripper(steps)
        return name

