"""Robot models: serial kinematic chains loaded from URDF, with collision spheres.

``load("zora")`` and ``load("hal")`` give the two robots of the thesis (§3.3.1, §3.3.2, shipped
in ``data/``); ``panda`` and ``xarm6`` come from ``pybullet_data`` through their profiles
(:mod:`.profile`: mounted in the tasks' world, tool frame, gripper, spheres fitted to their meshes),
``iiwa`` as its URDF stands; any other URDF with one serial chain to a tip link loads by path.
See docs/robots.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RobotModelError
from .chain import Chain
from .profile import RobotProfile, load_profile, profile_names
from .spheres import CollisionSpheres, load_spheres_csv
from .urdf import UrdfModel, parse_urdf

__all__ = ["Chain", "CollisionSpheres", "RobotProfile", "load", "load_profile", "robot_names", "profile_names",
           "DEFAULT_ACCELERATION_LIMIT"]

DATA = Path(__file__).parent / "data"

#: Acceleration limit (rad/s² or m/s²) for URDFs without a per-robot table: URDF has no
#: acceleration limits, and 10 rad/s² is the order of magnitude of industrial arms' datasheets.
DEFAULT_ACCELERATION_LIMIT = 10.0


@dataclass(frozen=True)
class _Builtin:
    """A named robot: where its URDF is, its default tip link, acceleration limits, sphere table."""

    urdf: str
    tip: str
    acceleration: tuple[float, ...] | float
    spheres: str | None
    in_pybullet_data: bool = False

    def urdf_path(self) -> Path:
        if not self.in_pybullet_data:
            return DATA / self.urdf
        import pybullet_data

        return Path(pybullet_data.getDataPath()) / self.urdf


_BUILTINS: dict[str, _Builtin] = {
    # Human arm: assumed 20 rad/s² (see docs/robots.md).
    "hal": _Builtin("hal.urdf", "hand_tcp", 20.0, "hal_spheres.csv"),
    "iiwa": _Builtin("kuka_iiwa/model.urdf", "lbr_iiwa_link_7", DEFAULT_ACCELERATION_LIMIT, None, True),
}
"""Robots without a profile (zora, panda and xarm6 have one: data/<name>.yaml)."""


def robot_names() -> list[str]:
    """Names :func:`load` accepts besides a URDF path."""
    return profile_names() + list(_BUILTINS)


def _default_tip(model: UrdfModel) -> str:
    leaves = [leaf for leaf in model.leaves() if leaf != model.root]
    if len(leaves) != 1:
        raise RobotModelError(
            f"{model.path}: the URDF is not a single serial chain: it has the leaf links {leaves}; "
            "pass tip_link=<one of them> to choose the chain"
        )
    return leaves[0]


def _spheres_on_chain(spheres: CollisionSpheres, chain_links: list[str]) -> CollisionSpheres:
    return spheres.subset([i for i, link in enumerate(spheres.links) if link in chain_links])


def _load_profiled(profile: RobotProfile, tip_link: str | None, with_spheres: bool, gripper: str | None) -> Chain:
    path = profile.urdf_path()
    model = parse_urdf(path)
    joints = model.path_to(profile.tip if tip_link is None else tip_link)
    actuated = sum(j.type != "fixed" for j in joints)
    acceleration = profile.acceleration
    if isinstance(acceleration, tuple) and len(acceleration) != actuated:
        acceleration = acceleration[:actuated] if len(acceleration) > actuated else DEFAULT_ACCELERATION_LIMIT
    spheres = CollisionSpheres.empty()
    if profile.spheres and with_spheres:
        folder = Path(profile.source).parent          # data/ for a shipped profile, a plug-in's own folder
        if not (folder / profile.spheres).is_file():
            raise RobotModelError(f"{profile.source}: spheres: {profile.spheres} not found in {folder.name}/; "
                                  f"fit it with python -m dbnimit.robots.meshfit {profile.name}")
        spheres = load_spheres_csv(folder / profile.spheres)
        if gripper is not None:
            spheres = spheres.for_gripper(gripper)
    chain_links = [model.root] + [j.child for j in joints]
    return Chain(profile.name, path, joints, model.root, np.asarray(acceleration, dtype=float),
                 _spheres_on_chain(spheres, chain_links))


def load(name_or_path: str | Path, tip_link: str | None = None, with_spheres: bool = True,
         gripper: str | None = None) -> Chain:
    """The serial chain of a named robot or of a URDF file from its root link to ``tip_link``.

    Named robots default to their tool frame (a profiled robot's chain starts at its ``mount`` link:
    :func:`load_profile`); a URDF path defaults to its single leaf link (a URDF with several leaves
    needs ``tip_link``). ``with_spheres=False`` leaves the sphere table out (the fit that writes it);
    ``gripper`` ``"open"`` / ``"closed"`` keeps that gripper state's spheres (default: all, every opening covered).
    Errors are RobotModelError naming file and element.
    """
    if isinstance(name_or_path, str) and name_or_path in profile_names():
        return _load_profiled(load_profile(name_or_path), tip_link, with_spheres, gripper)
    builtin = _BUILTINS.get(str(name_or_path)) if isinstance(name_or_path, str) else None
    if builtin is not None:
        path = builtin.urdf_path()
        name = str(name_or_path)
    else:
        path = Path(name_or_path)
        if not path.suffix and not path.exists():
            raise RobotModelError(
                f"unknown robot {str(name_or_path)!r}: expected one of {robot_names()} or a path to a .urdf file"
            )
        name = path.stem
    model = parse_urdf(path)
    if tip_link is None:
        tip_link = builtin.tip if builtin is not None else _default_tip(model)
    joints = model.path_to(tip_link)
    if builtin is not None:
        acceleration = builtin.acceleration
        spheres = load_spheres_csv(DATA / builtin.spheres) if builtin.spheres else CollisionSpheres.empty()
        spheres = spheres if gripper is None else spheres.for_gripper(gripper)
    else:
        acceleration = DEFAULT_ACCELERATION_LIMIT
        spheres = CollisionSpheres.empty()
    actuated = sum(j.type != "fixed" for j in joints)
    if isinstance(acceleration, tuple) and len(acceleration) != actuated:
        acceleration = acceleration[:actuated] if len(acceleration) > actuated else DEFAULT_ACCELERATION_LIMIT
    chain_links = [model.root] + [j.child for j in joints]
    return Chain(name, path, joints, model.root, np.asarray(acceleration, dtype=float), _spheres_on_chain(spheres, chain_links))
