"""Robot profiles: what the tasks need of an arm besides its URDF, read from ``data/<name>.yaml``.

A profile names the URDF (shipped in ``data/`` or in ``pybullet_data``), the link the tool is fixed
to (``flange``) and the tool frame on it (``tool``: z the approach axis, x the direction the fingers
close along, the convention Zora's ``gripper_tcp`` set and the learned skills use, docs/robots.md),
where the robot's root link stands in the world (``mount``, with a pedestal box under it), the
gripper's joints with their open and closed positions, acceleration limits (URDF has none), a bent
seed configuration for the home pose and the collision sphere table fitted from the URDF's collision
meshes (:mod:`dbnimit.robots.meshfit`). Joint limits and velocities are read from the URDF.

A robot with a mount or a tool is loaded from a *mounted URDF*: the original document with a new
root link ``mount`` (the pedestal) fixed to the original root at the mount pose and a link ``tool``
fixed to the flange, mesh paths made absolute. It is written once per content into the user's
temporary folder, so PyBullet and the kinematic chain read the same file and the world frame of the
three thesis tasks' scenes (:mod:`dbnimit.execution.contexts`) is the robot's world frame.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotModelError

__all__ = ["RobotProfile", "load_profile", "profile_names", "shipped_profile_names", "gripper_of", "MOUNT_LINK", "TOOL_LINK"]

DATA = Path(__file__).parent / "data"
PROFILE_FORMAT = 1
MOUNT_LINK = "mount"
"""Root link of a mounted URDF (the pedestal, fixed in the world)."""
TOOL_LINK = "tool"
"""The tool frame's link in a mounted URDF (the chain's default tip)."""
PROFILE_KEYS = {"format_version", "name", "description", "urdf", "flange", "tool", "mount", "gripper",
                "acceleration", "home_seed", "home", "spheres", "sphere_fit", "contacts"}
REQUIRED_KEYS = ("format_version", "name", "urdf", "flange", "home_seed")


@dataclass(frozen=True)
class RobotProfile:
    """One robot as the tasks use it (see the module docstring); ``source`` is the YAML file it came from."""

    name: str
    urdf: Path
    flange: str
    tool_xyz: np.ndarray
    tool_rpy: np.ndarray
    mount_xyz: np.ndarray | None
    mount_rpy: np.ndarray
    pedestal: tuple[float, float] | None
    gripper: dict[str, tuple[float, float]]
    """Gripper joints -> (open, closed) positions; they move together."""
    contacts: tuple[str, ...]
    """The links that must touch an object for a grasp to hold it (default: the gripper joints' child links)."""
    acceleration: tuple[float, ...] | float
    home_seed: dict[str, np.ndarray]
    """Seed configurations of the home IK: ``"default"`` and per task name where one differs."""
    spheres: str | None
    sphere_fit: dict[str, Any] = field(default_factory=dict)
    home: dict[str, np.ndarray] = field(default_factory=dict)
    """Home tool positions (m) per task name that replace the task's (where the task's is out of the arm's
    comfortable reach: a side grasp next to its base)."""
    description: str = ""
    source: str = "<memory>"

    @property
    def mounted(self) -> bool:
        """True when the robot is loaded from a mounted URDF (it has a mount or a non-identity tool)."""
        return self.mount_xyz is not None or bool(np.any(self.tool_xyz) or np.any(self.tool_rpy))

    @property
    def tip(self) -> str:
        """The chain's default tip link: the tool frame."""
        return TOOL_LINK if self.mounted else self.flange

    def urdf_path(self) -> Path:
        """The URDF the chain and the simulator load (the mounted one when :attr:`mounted`)."""
        return mounted_urdf(self) if self.mounted else self.urdf

    def world_T_root(self) -> np.ndarray:
        """Pose (4, 4) of the original URDF's root link in the world."""
        from .urdf import origin_matrix

        if self.mount_xyz is None:
            return np.eye(4)
        return origin_matrix(self.mount_xyz, self.mount_rpy)


# ----------------------------------------------------------------------------- reading
def _fail(source: str, key: str, expected: str, value: Any = None) -> RobotModelError:
    got = "" if value is None else f", got {value!r}"
    return RobotModelError(f"{source}: {key}: expected {expected}{got}")


def _vector(source: str, key: str, value: Any, size: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise _fail(source, key, f"{size} numbers", value) from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise _fail(source, key, f"{size} finite numbers", value)
    return arr


def _pose(source: str, key: str, value: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict) or not set(value) <= allowed:
        raise _fail(source, key, f"a mapping with keys among {sorted(allowed)}", value)
    return value


def _urdf_file(source: str, value: Any) -> Path:
    if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in ("data", "pybullet_data", "file"):
        raise _fail(source, "urdf", "{data: FILE} (shipped in dbnimit/robots/data), {pybullet_data: FILE} or "
                    "{file: PATH} (relative to the profile's folder)", value)
    where, name = next(iter(value.items()))
    if where == "data":
        path = DATA / str(name)
    elif where == "file":
        path = Path(source).parent / str(name)
    else:
        import pybullet_data

        path = Path(pybullet_data.getDataPath()) / str(name)
    if not path.is_file():
        raise _fail(source, f"urdf.{where}", "an existing URDF file", str(name))
    return path


def profile_from_dict(data: Any, source: str = "<dict>") -> RobotProfile:
    """A :class:`RobotProfile` from plain data (a parsed profile YAML); errors name ``source`` and the key."""
    if not isinstance(data, dict):
        raise RobotModelError(f"{source}: expected a mapping of profile keys, got {type(data).__name__}")
    unknown = sorted(set(data) - PROFILE_KEYS)
    if unknown:
        raise _fail(source, unknown[0], f"one of the profile keys {sorted(PROFILE_KEYS)}", unknown[0])
    for key in REQUIRED_KEYS:
        if key not in data:
            raise _fail(source, key, "a value (the key is required)")
    if data["format_version"] != PROFILE_FORMAT:
        raise _fail(source, "format_version", str(PROFILE_FORMAT), data["format_version"])
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise _fail(source, "name", "a robot name", name)
    tool = _pose(source, "tool", data.get("tool") or {}, {"xyz", "rpy"})
    mount = data.get("mount")
    pedestal = None
    if mount is not None:
        mount = _pose(source, "mount", mount, {"xyz", "rpy", "pedestal"})
        if "xyz" not in mount:
            raise _fail(source, "mount.xyz", "the root link's position in the world (3 numbers, m)")
        if mount.get("pedestal") is not None:
            size = _vector(source, "mount.pedestal", mount["pedestal"], 2)
            if np.any(size <= 0):
                raise _fail(source, "mount.pedestal", "the pedestal's footprint (x, y) in m, both > 0", mount["pedestal"])
            pedestal = (float(size[0]), float(size[1]))
    gripper_raw = data.get("gripper") or {}
    if not isinstance(gripper_raw, dict):
        raise _fail(source, "gripper", "a mapping joint name -> [open, closed]", gripper_raw)
    gripper = {str(j): tuple(float(v) for v in _vector(source, f"gripper.{j}", r, 2)) for j, r in gripper_raw.items()}
    contacts = data.get("contacts") or []
    if not isinstance(contacts, list) or not all(isinstance(c, str) for c in contacts):
        raise _fail(source, "contacts", "a list of link names (the gripper links that hold an object)", contacts)
    acceleration = data.get("acceleration", 10.0)
    if isinstance(acceleration, (int, float)) and not isinstance(acceleration, bool):
        acceleration = float(acceleration)
        if not acceleration > 0:
            raise _fail(source, "acceleration", "a positive number (rad/s²) or one per joint", acceleration)
    else:
        values = np.asarray(acceleration, dtype=float).reshape(-1) if isinstance(acceleration, list) else np.zeros(0)
        if values.size == 0 or not np.all(values > 0):
            raise _fail(source, "acceleration", "a positive number (rad/s²) or a list of them, one per joint", acceleration)
        acceleration = tuple(float(v) for v in values)
    seed = data["home_seed"]
    if isinstance(seed, list):
        seed = {"default": seed}
    if not isinstance(seed, dict) or "default" not in seed or not all(isinstance(v, list) for v in seed.values()):
        raise _fail(source, "home_seed", "a list of joint angles (rad), or a mapping default / task name -> list", seed)
    home = data.get("home") or {}
    if not isinstance(home, dict):
        raise _fail(source, "home", "a mapping task name -> tool position [x, y, z] (m)", home)
    spheres = data.get("spheres")
    if spheres is not None and (not isinstance(spheres, str) or not spheres.endswith(".csv")):
        raise _fail(source, "spheres", "the file name of a sphere table (.csv) beside the profile", spheres)
    fit = data.get("sphere_fit") or {}
    if not isinstance(fit, dict):
        raise _fail(source, "sphere_fit", "a mapping of fitting options", fit)
    return RobotProfile(
        name=name, urdf=_urdf_file(source, data["urdf"]), flange=str(data["flange"]),
        tool_xyz=_vector(source, "tool.xyz", tool.get("xyz", [0, 0, 0]), 3),
        tool_rpy=_vector(source, "tool.rpy", tool.get("rpy", [0, 0, 0]), 3),
        mount_xyz=None if mount is None else _vector(source, "mount.xyz", mount["xyz"], 3),
        mount_rpy=np.zeros(3) if mount is None else _vector(source, "mount.rpy", mount.get("rpy", [0, 0, 0]), 3),
        pedestal=pedestal, gripper=gripper, contacts=tuple(contacts), acceleration=acceleration,
        home_seed={str(k): _vector(source, f"home_seed.{k}", v, len(v)) for k, v in seed.items()},
        spheres=None if spheres is None else str(spheres), sphere_fit=dict(fit),
        home={str(k): _vector(source, f"home.{k}", v, 3) for k, v in home.items()},
        description=str(data.get("description", "")), source=source)


def shipped_profile_names() -> list[str]:
    """Robots with a profile in ``data/``."""
    return sorted(p.stem for p in DATA.glob("*.yaml"))


def profile_names() -> list[str]:
    """Robots with a profile: those of ``data/`` and the plug-ins (:mod:`dbnimit.plugins`)."""
    from .. import plugins

    return sorted(set(shipped_profile_names()) | set(plugins.names("robots")))


def _profile_path(name: str) -> Path:
    if name in shipped_profile_names():
        return DATA / f"{name}.yaml"
    from .. import plugins

    return plugins.load("robots", name)


@lru_cache(maxsize=None)
def load_profile(name: str) -> RobotProfile:
    """The profile ``data/<name>.yaml``, or a plug-in's (RobotModelError naming the file and key on a bad one)."""
    from ..errors import ConfigError
    from ..fileio import load_yaml

    if name not in profile_names():
        raise RobotModelError(f"unknown robot profile {name!r}: expected one of {profile_names()}")
    try:
        path = _profile_path(name)
    except ConfigError as exc:
        raise RobotModelError(str(exc)) from None
    try:
        data = load_yaml(path)
    except ConfigError as exc:
        raise RobotModelError(str(exc)) from None
    profile = profile_from_dict(data, str(path))
    if profile.name != name:
        raise _fail(str(path), "name", f"{name!r} (the file's name)", profile.name)
    return profile


def gripper_of(name: str, urdf: str | os.PathLike) -> tuple[dict[str, tuple[float, float]] | None, list[str] | None]:
    """The gripper joints (open, closed) and contact links of the profiled robot ``name`` loaded from ``urdf``;
    (None, None) for a robot without a profile, a profile without a gripper or another URDF (the simulator
    then finds the fingers itself)."""
    if name not in profile_names():
        return None, None
    profile = load_profile(name)
    if not profile.gripper or Path(urdf).resolve() != profile.urdf_path().resolve():
        return None, None
    return dict(profile.gripper), (list(profile.contacts) or None)


# ----------------------------------------------------------------------------- mounted URDF
def _fmt(values) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _absolute_mesh(urdf_dir: Path, filename: str) -> str:
    """A mesh file name as an absolute path: relative to the URDF's folder, ``package://`` stripped."""
    name = filename[len("package://"):] if filename.startswith("package://") else filename
    path = Path(name)
    if path.is_absolute():
        return str(path)
    for base in (urdf_dir, *urdf_dir.parents[:2]):
        if (base / path).is_file():
            return str((base / path).resolve())
    raise RobotModelError(f"{urdf_dir}: mesh {filename!r}: file not found next to the URDF")


def mounted_urdf_text(profile: RobotProfile) -> str:
    """The mounted URDF document of ``profile`` (see the module docstring)."""
    try:
        root = ET.parse(profile.urdf).getroot()
    except ET.ParseError as exc:
        raise RobotModelError(f"{profile.urdf}: not well-formed XML ({exc})") from None
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    roots = [link.get("name") for link in root.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise RobotModelError(f"{profile.urdf}: expected one root link, found {roots}")
    links = {link.get("name") for link in root.findall("link")}
    if profile.flange not in links:
        raise _fail(profile.source, "flange", f"a link of {profile.urdf.name} ({sorted(links)})", profile.flange)
    for taken in (MOUNT_LINK, TOOL_LINK):
        if taken in links:
            raise RobotModelError(f"{profile.urdf}: link {taken!r} exists already; a profile adds it")
    for mesh in root.iter("mesh"):
        mesh.set("filename", _absolute_mesh(profile.urdf.parent, mesh.get("filename", "")))
    root.append(ET.Comment(f" added by dbnimit.robots.profile from {Path(profile.source).name} "))
    mount = ET.SubElement(root, "link", name=MOUNT_LINK)
    inertial = ET.SubElement(mount, "inertial")    # fixed in the world: no mass (PyBullet warns without <inertial>)
    ET.SubElement(inertial, "mass", value="0")
    ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
    xyz = np.zeros(3) if profile.mount_xyz is None else profile.mount_xyz
    if profile.pedestal is not None and xyz[2] > 0:
        for tag in ("visual", "collision"):
            el = ET.SubElement(mount, tag)
            ET.SubElement(el, "origin", xyz=_fmt([xyz[0], xyz[1], xyz[2] / 2]), rpy="0 0 0")
            ET.SubElement(ET.SubElement(el, "geometry"), "box", size=_fmt([*profile.pedestal, xyz[2]]))
            if tag == "visual":
                ET.SubElement(ET.SubElement(el, "material", name="pedestal"), "color", rgba="0.3 0.3 0.35 1")
    joint = ET.SubElement(root, "joint", name="mount_joint", type="fixed")
    ET.SubElement(joint, "parent", link=MOUNT_LINK)
    ET.SubElement(joint, "child", link=roots[0])
    ET.SubElement(joint, "origin", xyz=_fmt(xyz), rpy=_fmt(profile.mount_rpy))
    tool = ET.SubElement(root, "link", name=TOOL_LINK)
    inertial = ET.SubElement(tool, "inertial")     # a link without <inertial> weighs 1 kg in PyBullet
    ET.SubElement(inertial, "mass", value="0.001")
    ET.SubElement(inertial, "inertia", ixx="1e-6", ixy="0", ixz="0", iyy="1e-6", iyz="0", izz="1e-6")
    joint = ET.SubElement(root, "joint", name="tool_joint", type="fixed")
    ET.SubElement(joint, "parent", link=profile.flange)
    ET.SubElement(joint, "child", link=TOOL_LINK)
    ET.SubElement(joint, "origin", xyz=_fmt(profile.tool_xyz), rpy=_fmt(profile.tool_rpy))
    # the mount first: PyBullet takes the first root-less link it meets as the base
    root.remove(mount)
    root.insert(0, mount)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _cache_folder() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"dbnimit-robots-{uid}"


def mounted_urdf(profile: RobotProfile) -> Path:
    """Path of the mounted URDF (written once per content; concurrent writers write the same bytes)."""
    from ..fileio import atomic_write_bytes

    text = mounted_urdf_text(profile).encode()
    digest = hashlib.sha256(text).hexdigest()[:16]
    path = _cache_folder() / f"{profile.name}-{digest}.urdf"
    if not path.is_file() or path.read_bytes() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, text)
    return path
