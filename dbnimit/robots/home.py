"""A robot's home configuration for a task: the IK of the task's home tool pose from the profile's bent seed.

The task says where the tool starts (a position, or a position and an orientation: the contexts of
:mod:`dbnimit.execution.contexts`); the robot's profile says from which configuration to look for it
(``home_seed``: a bent arm on the branch the tasks are reproduced on, per task where they differ) and may
move the position (``home``: a side grasp beside the Panda's base is out of its comfortable reach). The result is cached per robot
and target: every reproduction of a task on a robot starts from the same joint angles.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import RobotModelError

__all__ = ["home_q"]

#: Largest tool position error (m) a home may keep: a home the IK cannot reach is a profile error.
HOME_TOLERANCE = 0.005


@lru_cache(maxsize=None)
def _home(robot: str, position: tuple[float, ...], orientation: tuple[float, ...] | None,
          task: str | None) -> tuple[float, ...]:
    from .. import ik
    from ..poses import pose_to_matrix
    from . import load
    from .profile import load_profile

    chain = load(robot)
    profile = load_profile(robot)
    seed = profile.home_seed.get(task, profile.home_seed["default"])
    if task in profile.home:
        position = tuple(float(v) for v in profile.home[task])
    if seed.shape != (chain.n,):
        raise RobotModelError(f"{load_profile(robot).source}: home_seed: expected {chain.n} joint angles, got {seed.size}")
    if orientation is None:
        res = ik.solve(chain, np.array(position), q0=seed)
    else:
        res = ik.solve(chain, pose_to_matrix(np.array(position), np.array(orientation)), q0=seed,
                       settings=ik.IKSettings.for_pose_targets())
    q = np.clip(res.q, chain.lower, chain.upper)
    error = float(np.linalg.norm(chain.fk(q)[:3, 3] - np.array(position)))
    if error > HOME_TOLERANCE:
        raise RobotModelError(f"{load_profile(robot).source}: home_seed: the home tool position {list(position)} is "
                              f"{error:.3f} m out of reach from it; expected a seed near a configuration that reaches it")
    return tuple(float(v) for v in q)


def home_q(robot: str, position: np.ndarray, orientation: np.ndarray | None = None, task: str | None = None) -> np.ndarray:
    """Joint angles (n,) of ``robot`` (a profile name) holding its tool at ``position`` (and ``orientation``,
    xyzw), found by IK from the profile's ``home_seed`` (of ``task`` where it has one; its ``home`` position of
    ``task`` replaces ``position``) and kept inside the joint limits."""
    key_o = None if orientation is None else tuple(float(v) for v in orientation)
    return np.array(_home(str(robot), tuple(float(v) for v in position), key_o, task))
