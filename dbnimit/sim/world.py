"""A PyBullet scene with one fixed-base robot, a table, objects and static obstacles.

Each :class:`World` owns its own PyBullet client (``pybullet_utils.bullet_client``), so several
worlds coexist in one process and closing one leaves the others untouched. The robot is loaded
from the same names/paths as :func:`dbnimit.robots.load`; the chain's joints are found in the
URDF by name, and every other movable joint is treated as a gripper finger. Motions are sampled
from limit-respecting profiles (:mod:`dbnimit.sim.profiles`) and sent to PyBullet's position
controller at every physics step.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DbnimitError, RobotModelError, SceneError
from ..fileio import atomic_write_bytes
from ..poses import invert_transform, matrix_to_pose, pose_to_matrix
from .assets import textured_box_obj, write_texture_png
from .camera import Camera
from .profiles import JointProfile, retime_path, trapezoidal_profile
from .video import Recorder

__all__ = ["World"]

DEFAULT_FORCE = 500.0  # N or N·m, used when a URDF joint declares no effort limit
OBJECT_RGBA = (0.85, 0.45, 0.1, 1.0)
OBSTACLE_RGBA = (0.55, 0.55, 0.6, 1.0)


@contextmanager
def _native_stdout_silenced():
    """Point file descriptor 1 at /dev/null for the duration (output printed by C code, which sys.stdout cannot catch)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:      # no descriptor 1 (e.g. a detached process): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)

@dataclass
class _Body:
    """A named body of the scene: its PyBullet id and its role (object, obstacle or table)."""

    name: str
    body_id: int
    kind: str  # "object" | "obstacle" | "table" | "floor"


def _as_vector(field: str, value: Any, size: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{field}: expected {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{field}: expected {size} finite numbers, got {np.asarray(value).tolist()}")
    return arr


def _as_pose(field: str, pose: Any) -> tuple[np.ndarray, np.ndarray]:
    """Position and xyzw quaternion of a pose given as None, (3,) position, (4, 4) matrix,
    ``(position, quaternion)`` pair or ``{"position": ..., "orientation": ...}``."""
    if pose is None:
        return np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    if isinstance(pose, dict):
        unknown = set(pose) - {"position", "orientation"}
        if unknown or "position" not in pose:
            raise ConfigError(f"{field}: expected keys 'position' and optional 'orientation', got {sorted(pose)}")
        pose = (pose["position"], pose.get("orientation"))
    if isinstance(pose, (tuple, list)) and len(pose) == 2 and np.size(pose[0]) == 3:
        position = _as_vector(f"{field} position", pose[0], 3)
        if pose[1] is None:
            return position, np.array([0.0, 0.0, 0.0, 1.0])
        quat = _as_vector(f"{field} orientation", pose[1], 4)
        norm = np.linalg.norm(quat)
        if norm < 1e-9:
            raise ConfigError(f"{field} orientation: expected a unit xyzw quaternion, got {quat.tolist()}")
        return position, quat / norm
    try:
        arr = np.asarray(pose, dtype=float) if not isinstance(pose, (str, bytes)) else np.zeros(0)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape == (3,):
        return _as_vector(field, arr, 3), np.array([0.0, 0.0, 0.0, 1.0])
    if arr.shape == (4, 4):
        R = arr[:3, :3]
        if not np.all(np.isfinite(arr)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise ConfigError(f"{field}: the (4, 4) matrix is not a rigid transform")
        return matrix_to_pose(arr)
    raise ConfigError(
        f"{field}: expected a (3,) position, a (4, 4) transform, a (position, xyzw quaternion) pair "
        f"or {{'position', 'orientation'}}, got {pose!r}"
    )


def _load_chain(robot: Any, tip_link: str | None):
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


class World:
    """A PyBullet simulation (DIRECT by default, ``gui=True`` for a window) owning its own client.

    ``robot`` is a name or URDF path (as for :func:`dbnimit.robots.load`), a loaded Chain, or None
    for a scene without a robot; it is loaded with a fixed base at ``base_pose``. ``floor`` adds
    pybullet_data's ground plane at z = 0 (named "floor"). Use as a context manager or call
    :meth:`close` (idempotent).
    """

    def __init__(
        self,
        robot: Any = "zora",
        gui: bool = False,
        base_pose: Any = None,
        tip_link: str | None = None,
        gravity: float = 9.81,
        timestep: float = 1.0 / 240.0,
        gripper: dict[str, tuple[float, float]] | None = None,
        floor: bool = True,
    ) -> None:
        import pybullet
        import pybullet_data
        from pybullet_utils import bullet_client

        if not (np.isfinite(timestep) and timestep > 0):
            raise ConfigError(f"timestep: expected a positive number of seconds, got {timestep}")
        self._pb = pybullet
        self.timestep = float(timestep)
        self.chain = _load_chain(robot, tip_link) if robot is not None else None
        with _native_stdout_silenced():   # the C client prints "argv[0]=" on connect
            self._p = bullet_client.BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        self._closed = False
        self._bodies: dict[str, _Body] = {}
        self._recorders: list[Recorder] = []
        self._cache: tempfile.TemporaryDirectory | None = None
        self._held: tuple[str, int] | None = None  # (object name, constraint id)
        self._textures = 0
        self.robot_id: int | None = None
        try:
            self._p.setAdditionalSearchPath(pybullet_data.getDataPath())
            self._p.setGravity(0.0, 0.0, -float(gravity))
            self._p.setTimeStep(self.timestep)
            if floor:
                self._register("floor", self._p.loadURDF("plane.urdf", useFixedBase=True), "floor")
            if self.chain is not None:
                self._load_robot(base_pose, gripper)
        except BaseException:
            self.close()
            raise

    # ----------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Disconnect this world's PyBullet client and delete its cache folder; safe to call twice."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        try:
            self._p.disconnect()
        except self._pb.error:
            pass
        if self._cache is not None:
            self._cache.cleanup()
            self._cache = None

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    @property
    def client(self):
        """This world's ``BulletClient`` (every PyBullet call goes through it)."""
        self._require_open()
        return self._p

    def _require_open(self) -> None:
        if self._closed:
            raise DbnimitError("World: this world has been closed; create a new World")

    def _cache_dir(self) -> Path:
        if self._cache is None:
            self._cache = tempfile.TemporaryDirectory(prefix="dbnimit_sim_")
        return Path(self._cache.name)

    # ----------------------------------------------------------------- robot
    def _load_robot(self, base_pose: Any, gripper: dict[str, tuple[float, float]] | None) -> None:
        p = self.client
        chain = self.chain
        position, quat = _as_pose("base_pose", base_pose)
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

    def _require_robot(self) -> None:
        if self.chain is None:
            raise SceneError("World: no robot loaded (create the World with robot=<name or URDF path>)")
        self._require_open()

    def _check_q(self, field: str, q: Any) -> np.ndarray:
        self._require_robot()
        q = _as_vector(field, q, len(self.joint_indices))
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

    def gripper_positions(self) -> np.ndarray:
        """Current positions of the finger joints (``finger_joint_names`` order)."""
        self._require_robot()
        return np.array([s[0] for s in self.client.getJointStates(self.robot_id, self._finger_indices)])

    def command(self, q: Any, qd: Any = None) -> None:
        """Set the position controller's targets (and feed-forward velocities ``qd``) without stepping;
        no limit checks on the motion — :meth:`move_to` and :meth:`follow` are the limit-respecting way."""
        q = self._check_q("q", q)
        qd = np.zeros_like(q) if qd is None else _as_vector("qd", qd, q.size)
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

    def _command_fingers(self, q: np.ndarray) -> None:
        if self._finger_indices:
            self.client.setJointMotorControlArray(
                self.robot_id,
                self._finger_indices,
                self._pb.POSITION_CONTROL,
                targetPositions=np.asarray(q, float).tolist(),
                forces=self._finger_forces,
            )

    def step(self, steps: int = 1) -> None:
        """Advance the physics by ``steps`` time steps (recording frames if a recorder is active)."""
        p = self.client
        for _ in range(int(steps)):
            p.stepSimulation()
            for recorder in list(self._recorders):
                recorder.on_step()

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

    # ----------------------------------------------------------------- poses
    def _com_pose(self, body_id: int, link: int) -> np.ndarray:
        p = self.client
        if link == -1:
            pos, orn = p.getBasePositionAndOrientation(body_id)
        else:
            pos, orn = p.getLinkState(body_id, link, computeForwardKinematics=True)[:2]
        return pose_to_matrix(np.array(pos), np.array(orn))

    def _base_frame_pose(self, body_id: int) -> np.ndarray:
        """world_T_base of a body's base *link frame* (PyBullet reports its centre-of-mass frame)."""
        info = self.client.getDynamicsInfo(body_id, -1)
        base_T_com = pose_to_matrix(np.array(info[3]), np.array(info[4]))
        return self._com_pose(body_id, -1) @ invert_transform(base_T_com)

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

    def _body(self, name: str) -> _Body:
        self._require_open()
        if name not in self._bodies:
            raise SceneError(f"unknown object {name!r}; the world has {sorted(self._bodies) or 'no objects'}")
        return self._bodies[name]

    @property
    def body_names(self) -> dict[str, str]:
        """Every named body of the scene and its kind ("object", "obstacle", "table" or "floor")."""
        return {name: body.kind for name, body in self._bodies.items()}

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and xyzw quaternion (4,) of a named body's base link frame in the world."""
        return matrix_to_pose(self._base_frame_pose(self._body(name).body_id))

    def set_object_pose(self, name: str, pose: Any) -> None:
        """Teleport a named body to ``pose`` (its base link frame) at rest."""
        body = self._body(name)
        position, quat = _as_pose(f"{name} pose", pose)
        info = self.client.getDynamicsInfo(body.body_id, -1)
        world_T_com = pose_to_matrix(position, quat) @ pose_to_matrix(np.array(info[3]), np.array(info[4]))
        com_p, com_q = matrix_to_pose(world_T_com)
        self.client.resetBasePositionAndOrientation(body.body_id, com_p.tolist(), com_q.tolist())
        self.client.resetBaseVelocity(body.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    # ----------------------------------------------------------------- scene building
    def _register(self, name: str, body_id: int, kind: str) -> int:
        self._bodies[name] = _Body(name, body_id, kind)
        return body_id

    def _check_name(self, name: str) -> str:
        self._require_open()
        if not isinstance(name, str) or not name:
            raise ConfigError(f"name: expected a non-empty string, got {name!r}")
        if name in self._bodies:
            raise SceneError(f"name: {name!r} is already used by a {self._bodies[name].kind} of this world")
        return name

    def _primitive(
        self,
        shape: int,
        pose: Any,
        field: str,
        mass: float,
        rgba: Any,
        *,
        visual_shape: int | None = None,
        **geometry,
    ) -> int:
        p = self.client
        position, quat = _as_pose(f"{field} pose", pose)
        if not (np.isfinite(mass) and mass >= 0):
            raise ConfigError(f"{field} mass: expected a non-negative mass in kg (0 = static), got {mass}")
        collision = p.createCollisionShape(shape, **geometry)
        if visual_shape is None:
            visual_shape = p.createVisualShape(shape, rgbaColor=_as_vector(f"{field} rgba", rgba, 4).tolist(), **geometry)
        return p.createMultiBody(
            baseMass=float(mass),
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual_shape,
            basePosition=position.tolist(),
            baseOrientation=quat.tolist(),
        )

    def _half_extents(self, field: str, half_extents: Any) -> np.ndarray:
        half = _as_vector(field, half_extents, 3)
        if np.any(half <= 0):
            raise ConfigError(f"{field}: expected three positive half extents in metres, got {half.tolist()}")
        return half

    def _radius(self, field: str, radius: float) -> float:
        if not (np.isfinite(radius) and radius > 0):
            raise ConfigError(f"{field}: expected a positive radius in metres, got {radius}")
        return float(radius)

    def add_box(self, name: str, half_extents: Any, pose: Any, mass: float = 0.1, rgba: Any = OBJECT_RGBA) -> int:
        """Add a named box object (``mass`` 0 makes it static); returns its PyBullet body id."""
        self._check_name(name)
        half = self._half_extents(f"{name} half_extents", half_extents)
        body = self._primitive(self._pb.GEOM_BOX, pose, name, mass, rgba, halfExtents=half.tolist())
        return self._register(name, body, "object")

    def add_sphere(self, name: str, radius: float, position: Any, mass: float = 0.1, rgba: Any = OBJECT_RGBA) -> int:
        """Add a named sphere object at ``position`` (3,); returns its PyBullet body id."""
        self._check_name(name)
        radius = self._radius(f"{name} radius", radius)
        body = self._primitive(self._pb.GEOM_SPHERE, _as_vector(f"{name} position", position, 3), name, mass, rgba, radius=radius)
        return self._register(name, body, "object")

    def add_cylinder(self, name: str, radius: float, height: float, pose: Any, mass: float = 0.1,
                     rgba: Any = OBJECT_RGBA) -> int:
        """Add a named upright cylinder (axis along its frame's z) centred at ``pose``; returns its body id."""
        self._check_name(name)
        radius = self._radius(f"{name} radius", radius)
        height = self._radius(f"{name} height", height)
        p = self.client
        position, quat = _as_pose(f"{name} pose", pose)
        collision = p.createCollisionShape(self._pb.GEOM_CYLINDER, radius=radius, height=height)
        visual = p.createVisualShape(self._pb.GEOM_CYLINDER, radius=radius, length=height,
                                     rgbaColor=_as_vector(f"{name} rgba", rgba, 4).tolist())
        if not (np.isfinite(mass) and mass >= 0):
            raise ConfigError(f"{name} mass: expected a non-negative mass in kg (0 = static), got {mass}")
        body = p.createMultiBody(baseMass=float(mass), baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                                 basePosition=position.tolist(), baseOrientation=quat.tolist())
        return self._register(name, body, "object")

    def add_mesh(self, name: str, path: str | os.PathLike, size: Any, pose: Any, mass: float = 0.1,
                 rgba: Any = OBJECT_RGBA) -> int:
        """Add a named body from a Wavefront OBJ mesh scaled so its bounding box has ``size`` (3,) m and is
        centred at ``pose``; the collision shape is PyBullet's convex hull of the mesh (concave parts filled)."""
        self._check_name(name)
        size = self._half_extents(f"{name} size", size)
        vertices = []
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                for line in f:
                    if line.startswith("v "):
                        vertices.append([float(v) for v in line.split()[1:4]])
        except (OSError, ValueError) as exc:
            raise SceneError(f"{path}: mesh for object {name!r} could not be read ({exc})") from None
        if len(vertices) < 4:
            raise SceneError(f"{path}: mesh for object {name!r}: expected at least 4 vertices ('v x y z' lines)")
        v = np.asarray(vertices)
        lo, hi = v.min(axis=0), v.max(axis=0)
        extent = np.where(hi - lo > 1e-12, hi - lo, 1.0)
        scale = (size / extent).tolist()
        shift = (-(lo + hi) / 2 * size / extent).tolist()     # the bounding box centred on the body frame
        p = self.client
        position, quat = _as_pose(f"{name} pose", pose)
        collision = p.createCollisionShape(self._pb.GEOM_MESH, fileName=str(path), meshScale=scale,
                                           collisionFramePosition=shift)
        visual = p.createVisualShape(self._pb.GEOM_MESH, fileName=str(path), meshScale=scale, visualFramePosition=shift,
                                     rgbaColor=_as_vector(f"{name} rgba", rgba, 4).tolist())
        if collision < 0:
            raise SceneError(f"{path}: PyBullet could not make a collision shape of the mesh for object {name!r}")
        body = p.createMultiBody(baseMass=float(mass), baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                                 basePosition=position.tolist(), baseOrientation=quat.tolist())
        return self._register(name, body, "object")

    def add_urdf(self, name: str, path: str | os.PathLike, pose: Any = None, fixed: bool = False, scale: float = 1.0) -> int:
        """Add a named object from a URDF (absolute path, or relative to pybullet_data, e.g. ``objects/mug.urdf``)."""
        self._check_name(name)
        position, quat = _as_pose(f"{name} pose", pose)
        try:
            body = self.client.loadURDF(str(path), position.tolist(), quat.tolist(), useFixedBase=bool(fixed), globalScaling=float(scale))
        except self._pb.error as exc:
            raise SceneError(f"{path}: PyBullet could not load the URDF for object {name!r} ({exc})") from None
        return self._register(name, body, "object")

    def add_mug(self, name: str, pose: Any = None) -> int:
        """Add pybullet_data's mug (``objects/mug.urdf``) as a named object."""
        return self.add_urdf(name, "objects/mug.urdf", pose)

    def add_table(self, position: Any = (0.0, 0.0, 0.0), name: str = "table", half_extents: Any = None) -> float:
        """Add a static table: pybullet_data's ``table/table.urdf`` at ``position`` (its feet), or a box of
        ``half_extents`` standing on the floor there. Returns the height of the table top (m)."""
        self._check_name(name)
        position = _as_vector("table position", position, 3)
        if half_extents is None:
            body = self.client.loadURDF("table/table.urdf", position.tolist(), useFixedBase=True)
        else:
            half = self._half_extents("table half_extents", half_extents)
            centre = position + np.array([0.0, 0.0, half[2]])
            body = self._primitive(self._pb.GEOM_BOX, centre, "table", 0.0, (0.6, 0.45, 0.3, 1.0), halfExtents=half.tolist())
        self._register(name, body, "table")
        return float(self.client.getAABB(body, -1)[1][2])

    def add_sphere_obstacle(self, center: Any, radius: float, name: str | None = None) -> int:
        """Add a static spherical obstacle (matches ``dbnimit.Sphere(center, radius)``)."""
        name = self._check_name(name or self._auto_name("obstacle"))
        radius = self._radius(f"{name} radius", radius)
        body = self._primitive(self._pb.GEOM_SPHERE, _as_vector(f"{name} center", center, 3), name, 0.0, OBSTACLE_RGBA, radius=radius)
        return self._register(name, body, "obstacle")

    def add_box_obstacle(self, center: Any, half_extents: Any, orientation: Any = None, name: str | None = None) -> int:
        """Add a static box obstacle (matches ``dbnimit.Box(center, half_extents, orientation)``, xyzw)."""
        name = self._check_name(name or self._auto_name("obstacle"))
        half = self._half_extents(f"{name} half_extents", half_extents)
        pose = (_as_vector(f"{name} center", center, 3), orientation)
        body = self._primitive(self._pb.GEOM_BOX, pose, name, 0.0, OBSTACLE_RGBA, halfExtents=half.tolist())
        return self._register(name, body, "obstacle")

    def add_obstacles(self, obstacles: Any) -> list[str]:
        """Add every obstacle of a list of Sphere-like (``center``, ``radius``) and Box-like
        (``center``, ``half_extents``, optional ``orientation``) objects; returns their names."""
        names = []
        for k, obstacle in enumerate(obstacles):
            name = self._auto_name("obstacle")
            if getattr(obstacle, "kind", None) in ("cylinder", "capsule", "convex"):
                from .shapes import add_shape_obstacle
                add_shape_obstacle(self, obstacle, name)
            elif hasattr(obstacle, "radius") and hasattr(obstacle, "center"):
                self.add_sphere_obstacle(obstacle.center, obstacle.radius, name=name)
            elif hasattr(obstacle, "half_extents") and hasattr(obstacle, "center"):
                self.add_box_obstacle(obstacle.center, obstacle.half_extents, getattr(obstacle, "orientation", None), name=name)
            else:
                raise SceneError(f"obstacles[{k}]: expected a Sphere(center, radius) or Box(center, half_extents), got {obstacle!r}")
            names.append(name)
        return names

    def _auto_name(self, prefix: str) -> str:
        k = 0
        while f"{prefix}_{k}" in self._bodies:
            k += 1
        return f"{prefix}_{k}"

    def add_textured_box(
        self, name: str, half_extents: Any, pose: Any, texture_rgb_image: np.ndarray, mass: float = 0.0
    ) -> int:
        """Add a named box whose every face shows the whole ``texture_rgb_image`` ((H, W, 3) uint8), upright
        as described in :mod:`dbnimit.sim.assets` (static by default); used for ArUco markers."""
        self._check_name(name)
        half = self._half_extents(f"{name} half_extents", half_extents)
        cache = self._cache_dir()
        mesh = cache / "textured_box.obj"
        if not mesh.exists():
            atomic_write_bytes(mesh, textured_box_obj().encode())
        self._textures += 1
        png = write_texture_png(cache / f"texture_{self._textures}.png", texture_rgb_image)
        p = self.client
        visual = p.createVisualShape(self._pb.GEOM_MESH, fileName=str(mesh), meshScale=(2.0 * half).tolist())
        body = self._primitive(self._pb.GEOM_BOX, pose, name, mass, None, visual_shape=visual, halfExtents=half.tolist())
        texture = p.loadTexture(str(png))
        p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1.0, 1.0, 1.0, 1.0])
        return self._register(name, body, "object")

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

    # ----------------------------------------------------------------- distance queries
    def _links_arg(self, link: str | None) -> list[int]:
        if link is None:
            return [-1] + sorted(i for i in self._link_name if i >= 0)
        return [self._robot_link(link)]

    def link_distances(self, body_name: str, max_distance: float = 1.0) -> dict[str, float]:
        """Signed closest distance (m, negative = penetration) of every robot link to a named body;
        links farther than ``max_distance`` (or without collision geometry) are left out."""
        self._require_robot()
        body = self._body(body_name)
        out: dict[str, float] = {}
        for point in self.client.getClosestPoints(self.robot_id, body.body_id, float(max_distance)):
            link = self._link_name[point[3]]
            out[link] = min(out.get(link, np.inf), float(point[8]))
        return out

    def closest_distance(self, body_name: str, link: str | None = None, max_distance: float = 1.0) -> float:
        """Signed closest distance (m) between the robot (or one ``link``) and a named body; ``inf``
        when nothing is within ``max_distance``."""
        self._require_robot()
        body = self._body(body_name)
        best = np.inf
        if link is None:
            points = self.client.getClosestPoints(self.robot_id, body.body_id, float(max_distance))
        else:
            points = self.client.getClosestPoints(
                self.robot_id, body.body_id, float(max_distance), linkIndexA=self._robot_link(link)
            )
        for point in points:
            best = min(best, float(point[8]))
        return best

    def collisions(self, margin: float = 0.0, include_objects: bool = False) -> list[tuple[str, str]]:
        """(robot link, body) pairs closer than ``margin`` (m): the robot against obstacles, tables and
        the floor (and objects if ``include_objects``). The fixed base link and the held object are never counted."""
        self._require_robot()
        kinds = {"obstacle", "table", "floor"} | ({"object"} if include_objects else set())
        pairs = set()
        for name, body in self._bodies.items():
            if body.kind not in kinds or name == self.held_object:
                continue
            for point in self.client.getClosestPoints(self.robot_id, body.body_id, float(margin)):
                if point[3] != -1 and point[8] < margin:
                    pairs.add((self._link_name[point[3]], name))
        return sorted(pairs)

    def in_collision(self, margin: float = 0.0, include_objects: bool = False) -> bool:
        """True when any robot link (except the fixed base) is within ``margin`` of an obstacle or table
        (see :meth:`collisions`)."""
        return bool(self.collisions(margin, include_objects))

    # ----------------------------------------------------------------- rendering
    def render(self, camera: Camera, depth: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Render ``camera``'s image headless with TinyRenderer: (H, W, 3) uint8 RGB, and with
        ``depth=True`` also the metric depth (H, W) in metres along the optical axis."""
        if not isinstance(camera, Camera):
            raise ConfigError(f"camera: expected a dbnimit.sim.Camera, got {type(camera).__name__}")
        _, _, rgba, depth_buffer, _ = self.client.getCameraImage(
            camera.width,
            camera.height,
            viewMatrix=camera.view_matrix.T.ravel().tolist(),
            projectionMatrix=camera.projection_matrix.T.ravel().tolist(),
            renderer=self._pb.ER_TINY_RENDERER,
            flags=self._pb.ER_NO_SEGMENTATION_MASK,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[:, :, :3].copy()
        if not depth:
            return rgb
        buffer = np.asarray(depth_buffer, dtype=float).reshape(camera.height, camera.width)
        return rgb, camera.depth_from_buffer(buffer)

    def record(self, camera: Camera, every: int = 8) -> Recorder:
        """Start capturing a frame of ``camera`` every ``every`` physics steps; returns the Recorder
        (a context manager; ``recorder.frames`` holds the images, :func:`save_video` writes them)."""
        self._require_open()
        recorder = Recorder(self, camera, every)
        self._recorders.append(recorder)
        return recorder

    def _stop_recording(self, recorder: Recorder) -> None:
        if recorder in self._recorders:
            self._recorders.remove(recorder)
