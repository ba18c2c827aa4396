"""A PyBullet scene with one fixed-base robot, a table, objects and static obstacles.

Each :class:`World` owns its own PyBullet client (``pybullet_utils.bullet_client``), so several
worlds coexist in one process and closing one leaves the others untouched. The robot is loaded
from the same names/paths as :func:`dbnimit.robots.load`; the chain's joints are found in the
URDF by name, and every other movable joint is treated as a gripper finger. Motions are sampled
from limit-respecting profiles (:mod:`dbnimit.sim.profiles`) and sent to PyBullet's position
controller at every physics step.

World is assembled from one mixin per role: :class:`~dbnimit.sim.robot_handle.RobotHandle` (the robot,
its joints and motions), :class:`~dbnimit.sim.gripper.Gripper` (fingers, grasp, release),
:class:`~dbnimit.sim.bodies.Bodies` (named bodies, builders, poses) and
:class:`~dbnimit.sim.contacts.Contacts` (distances, collisions); this module keeps the client's
lifecycle, stepping and rendering.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DbnimitError
from .bodies import Bodies, _Body
from .camera import Camera
from .contacts import Contacts
from .gripper import Gripper
from .robot_handle import RobotHandle, load_chain
from .video import Recorder

__all__ = ["World"]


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


class World(RobotHandle, Gripper, Bodies, Contacts):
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
        self.chain = load_chain(robot, tip_link) if robot is not None else None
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

    def step(self, steps: int = 1) -> None:
        """Advance the physics by ``steps`` time steps (recording frames if a recorder is active)."""
        p = self.client
        for _ in range(int(steps)):
            p.stepSimulation()
            for recorder in list(self._recorders):
                recorder.on_step()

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

