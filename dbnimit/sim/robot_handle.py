"""The robot of a :class:`~dbnimit.sim.World`: loading its URDF with a fixed base, its joints, and
limit-respecting motion through PyBullet's position controller (mixed into World)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, RobotModelError, SceneError
from ..poses import pose_to_matrix
from .profiles import JointProfile, retime_path, trapezoidal_profile
from .values import as_pose, as_vector

__all__ = ["RobotHandle", "DEFAULT_FORCE", "load_chain"]

DEFAULT_FORCE = 500.0  # N or N·m, used when a URDF joint declares no effort limit


def load_chain(robot: Any, tip_link: str | None):
    """The kinematic chain for ``robot``: a name or URDF path via :func:`dbnimit.robots.load`, or a Chain."""
    if isinstance(robot, (str, os.PathLike)):
        from .. import robots

        if tip_link is None:
            return robots.load(robot)
        return robots.load(robot, tip_link=tip_link)
    required = ("urdf_path", "joint_names", "tip_link", "velocity_limits", "acceleration_limits", "lower", "upper")
    missing = [a for a in required if not hasattr(robot, a)]
    if missing:
        raise RobotModelError(f"robot: expected a robot name, a URDF path or a Chain; {robot!r} lacks {missing}")
    return robot


class RobotHandle:
    """The robot part of a World: ``chain``, ``robot_id``, the chain's joint indices and limits, the
    link names and indices; joint state, commands and motions. Needs the World's ``client``,
    ``_require_open``, ``step`` and the gripper's ``_setup_gripper``."""

    # ----------------------------------------------------------------- robot
    def _load_robot(self, base_pose: Any, gripper: dict[str, tuple[float, float]] | None) -> None:
        p = self.client
        chain = self.chain
        position, quat = as_pose("base_pose", base_pose)
        urdf = Path(chain.urdf_path)
        if not urdf.is_file():
            raise RobotModelError(f"{urdf}: URDF file not found")
        try:
            self.robot_id = p.loadURDF(str(urdf), position.tolist(), quat.tolist(), useFixedBase=True)
        except self._pb.error as exc:
            raise RobotModelError(f"{urdf}: PyBullet could not load the URDF ({exc})") from None
        self.world_T_base = pose_to_matrix(position, quat)
        joints: dict[str, tuple[int, int, float, float, float]] = {}
        root = p.getBodyInfo(self.robot_id)[0].decode()
        self._link_index: dict[str, int] = {root: -1}
        for j in range(p.getNumJoints(self.robot_id)):
            info = p.getJointInfo(self.robot_id, j)
            joints[info[1].decode()] = (j, info[2], info[8], info[9], info[10])
            self._link_index[info[12].decode()] = j
        missing = [name for name in chain.joint_names if name not in joints]
        if missing:
            raise RobotModelError(f"{urdf}: chain joints {missing} not found in the URDF (PyBullet's joint list)")
        if chain.tip_link not in self._link_index:
            raise RobotModelError(f"{urdf}: tip_link {chain.tip_link!r} is not a link of the URDF")
        self._link_name = {index: name for name, index in self._link_index.items()}
        self.joint_indices = [joints[name][0] for name in chain.joint_names]
        self._forces = [joints[name][4] if joints[name][4] > 0 else DEFAULT_FORCE for name in chain.joint_names]
        self.tip_index = self._link_index[chain.tip_link]
        self.velocity_limits = np.asarray(chain.velocity_limits, dtype=float)
        self.acceleration_limits = np.asarray(chain.acceleration_limits, dtype=float)
        self._setup_gripper(joints, gripper, urdf)
        self.set_joint_positions(np.clip(np.zeros(len(self.joint_indices)), chain.lower, chain.upper))
    def _require_robot(self) -> None:
        if self.chain is None:
            raise SceneError("World: no robot loaded (create the World with robot=<name or URDF path>)")
        self._require_open()

    def _check_q(self, field: str, q: Any) -> np.ndarray:
        self._require_robot()
        q = as_vector(field, q, len(self.joint_indices))
        lower, upper = np.asarray(self.chain.lower, float), np.asarray(self.chain.upper, float)
        bad = np.flatnonzero((q < lower - 1e-9) | (q > upper + 1e-9))
        if bad.size:
            k = int(bad[0])
            raise ConfigError(
                f"{field}: joint {self.chain.joint_names[k]!r} = {q[k]:.4f} is outside its limits "
                f"[{lower[k]:.4f}, {upper[k]:.4f}]"
            )
        return q

    @property
    def link_names(self) -> list[str]:
        """Every link of the robot URDF (PyBullet's order, root first)."""
        self._require_robot()
        return [self._link_name[i] for i in sorted(self._link_name)]

    def joint_positions(self) -> np.ndarray:
        """Current positions (n,) of the chain's joints, in ``chain.joint_names`` order."""
        self._require_robot()
        return np.array([s[0] for s in self.client.getJointStates(self.robot_id, self.joint_indices)])

    def joint_velocities(self) -> np.ndarray:
        """Current velocities (n,) of the chain's joints."""
        self._require_robot()
        return np.array([s[1] for s in self.client.getJointStates(self.robot_id, self.joint_indices)])

    def set_joint_positions(self, q: Any) -> None:
        """Reset the chain's joints to ``q`` (n,) at rest (no dynamics) and hold them there."""
        q = self._check_q("q", q)
        for index, value in zip(self.joint_indices, q):
            self.client.resetJointState(self.robot_id, index, float(value), 0.0)
        self._command(q, np.zeros_like(q))
    def command(self, q: Any, qd: Any = None) -> None:
        """Set the position controller's targets (and feed-forward velocities ``qd``) without stepping;
        no limit checks on the motion — :meth:`move_to` and :meth:`follow` are the limit-respecting way."""
        q = self._check_q("q", q)
        qd = np.zeros_like(q) if qd is None else as_vector("qd", qd, q.size)
        self._command(q, qd)

    def _command(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.client.setJointMotorControlArray(
            self.robot_id,
            self.joint_indices,
            self._pb.POSITION_CONTROL,
            targetPositions=q.tolist(),
            targetVelocities=qd.tolist(),
            forces=self._forces,
        )
    def execute(self, profile: JointProfile, settle_steps: int = 240, tolerance: float = 1e-3) -> np.ndarray:
        """Send every sample of ``profile`` to the position controller, one physics step each, then keep
        commanding the last sample for up to ``settle_steps`` steps until every joint is within
        ``tolerance`` (rad or m) of it. Returns the reached joint positions."""
        self._require_robot()
        for k in range(1, len(profile.t)):
            self._command(profile.q[k], profile.qd[k])
            self.step()
        goal = profile.q[-1]
        self._command(goal, np.zeros_like(goal))
        for _ in range(int(settle_steps)):
            if np.max(np.abs(self.joint_positions() - goal)) <= tolerance:
                break
            self.step()
        return self.joint_positions()

    def move_to(self, q_target: Any, duration: float | None = None, settle_steps: int = 240) -> JointProfile:
        """Move the chain to ``q_target`` along a synchronised trapezoidal profile within the chain's
        velocity and acceleration limits (not faster than ``duration`` s if given). Returns the
        commanded profile."""
        q_target = self._check_q("q_target", q_target)
        profile = trapezoidal_profile(
            self.joint_positions(), q_target, self.velocity_limits, self.acceleration_limits, self.timestep, duration
        )
        self.execute(profile, settle_steps=settle_steps)
        return profile

    def follow(self, q_traj: Any, dt: float, settle_steps: int = 240) -> JointProfile:
        """Follow the joint trajectory ``q_traj`` (T, n), one row every ``dt`` s, slowed down uniformly
        where needed to respect the limits (see :func:`retime_path`); the robot first moves to
        ``q_traj[0]`` if it is not there. Returns the commanded profile of the trajectory part."""
        self._require_robot()
        q_traj = np.asarray(q_traj, dtype=float)
        n = len(self.joint_indices)
        if q_traj.ndim != 2 or q_traj.shape[1] != n or q_traj.shape[0] < 2:
            raise ConfigError(f"q_traj: expected a (T, {n}) array with T >= 2, got shape {q_traj.shape}")
        for k, row in enumerate(q_traj):
            self._check_q(f"q_traj[{k}]", row)
        if np.max(np.abs(self.joint_positions() - q_traj[0])) > 1e-3:
            self.move_to(q_traj[0], settle_steps=settle_steps)
        profile = retime_path(q_traj, dt, self.velocity_limits, self.acceleration_limits, self.timestep)
        self.execute(profile, settle_steps=settle_steps)
        return profile

    def link_pose(self, link: str | None = None) -> np.ndarray:
        """world_T_link (4, 4) of a robot link frame (URDF link frame, not its centre of mass);
        the chain's tip link by default."""
        self._require_robot()
        index = self.tip_index if link is None else self._robot_link(link)
        if index == -1:
            return self._base_frame_pose(self.robot_id)
        state = self.client.getLinkState(self.robot_id, index, computeForwardKinematics=True)
        return pose_to_matrix(np.array(state[4]), np.array(state[5]))

    def tip_pose(self) -> np.ndarray:
        """world_T_tip (4, 4) of the chain's tip link."""
        return self.link_pose(None)

    def _robot_link(self, link: str) -> int:
        if link not in self._link_index:
            raise SceneError(f"link: unknown robot link {link!r}; expected one of {self.link_names}")
        return self._link_index[link]

