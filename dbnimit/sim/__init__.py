"""dbnimit.sim: PyBullet simulation of a robot, a table, objects and obstacles (see docs/simulation.md).

    with dbnimit.sim.World(robot="zora") as world:
        world.add_table()
        world.move_to(q_goal)
        rgb = world.render(dbnimit.sim.Camera.look_at(eye=[1.5, 0, 1.5], target=[0, 0, 0.7]))
"""

from __future__ import annotations

from .camera import Camera
from .profiles import JointProfile, retime_path, trapezoidal_profile
from .video import Recorder, save_video
from .world import World

__all__ = ["World", "Camera", "JointProfile", "Recorder", "save_video", "trapezoidal_profile", "retime_path"]
