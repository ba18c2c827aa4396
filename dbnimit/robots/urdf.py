"""Parse a URDF file into plain link/joint records and extract the serial path to a tip link.

Only what kinematics and collision modelling need is read: joint type, parent, child, origin,
axis and limits; link collision geometry (box, cylinder, sphere, mesh). Every malformed element
raises a :class:`~dbnimit.errors.RobotModelError` naming the file and the element.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import RobotModelError

__all__ = ["Geometry", "UrdfJoint", "UrdfLink", "UrdfModel", "parse_urdf", "origin_matrix"]

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class Geometry:
    """One collision primitive of a link: ``kind`` is box | cylinder | sphere | mesh.

    ``size`` holds the full box edge lengths (3,), ``(radius, length)`` of a cylinder (axis z),
    ``(radius,)`` of a sphere, or the mesh scale (3,); ``link_T_geom`` is the element's origin.
    """

    kind: str
    size: np.ndarray
    link_T_geom: np.ndarray
    filename: str | None = None


@dataclass(frozen=True)
class UrdfLink:
    """A link: its name and collision geometry."""

    name: str
    collisions: list[Geometry] = field(default_factory=list)


@dataclass(frozen=True)
class UrdfJoint:
    """A joint as written in the URDF (``parent_T_joint`` = the origin element)."""

    name: str
    type: str
    parent: str
    child: str
    parent_T_joint: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class UrdfModel:
    """The parsed URDF: robot name, links by name, joints by child link name."""

    path: Path
    name: str
    links: dict[str, UrdfLink]
    joint_by_child: dict[str, UrdfJoint]

    @property
    def root(self) -> str:
        """The one link that is no joint's child."""
        roots = [name for name in self.links if name not in self.joint_by_child]
        if len(roots) != 1:
            raise RobotModelError(f"{self.path}: expected exactly one root link (a link no joint has as child), found {roots}")
        return roots[0]

    def leaves(self) -> list[str]:
        """Links that are no joint's parent, in file order."""
        parents = {j.parent for j in self.joint_by_child.values()}
        return [name for name in self.links if name not in parents]

    def path_to(self, tip: str) -> list[UrdfJoint]:
        """Joints from the root to ``tip`` (root side first)."""
        if tip not in self.links:
            raise RobotModelError(f"{self.path}: tip link {tip!r} is not a link of the URDF; links are {sorted(self.links)}")
        joints: list[UrdfJoint] = []
        link = tip
        while link in self.joint_by_child:
            joint = self.joint_by_child[link]
            joints.append(joint)
            link = joint.parent
            if len(joints) > len(self.links):
                raise RobotModelError(f"{self.path}: the joints form a cycle through link {link!r}; expected a tree")
        return joints[::-1]


def _floats(path: Path, element: str, text: str | None, count: int, default: tuple[float, ...]) -> np.ndarray:
    """Parse a whitespace-separated list of ``count`` floats, or return ``default`` when absent."""
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        values = np.array([])
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise RobotModelError(f"{path}: {element}: expected {count} finite numbers, got {text!r}")
    return values


def origin_matrix(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """Homogeneous transform of a URDF origin; rpy is fixed-axis roll-pitch-yaw (extrinsic x, y, z)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    return T


def _origin(path: Path, element: str, node: ET.Element) -> np.ndarray:
    origin = node.find("origin")
    if origin is None:
        return np.eye(4)
    xyz = _floats(path, f"{element} <origin xyz>", origin.get("xyz"), 3, (0.0, 0.0, 0.0))
    rpy = _floats(path, f"{element} <origin rpy>", origin.get("rpy"), 3, (0.0, 0.0, 0.0))
    return origin_matrix(xyz, rpy)


def _float_attr(path: Path, element: str, node: ET.Element, name: str, default: float) -> float:
    text = node.get(name)
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise RobotModelError(f"{path}: {element} {name}={text!r}: expected a number") from None


def _geometry(path: Path, element: str, collision: ET.Element) -> Geometry | None:
    geometry = collision.find("geometry")
    if geometry is None or len(geometry) == 0:
        raise RobotModelError(f"{path}: {element}: expected a <geometry> child with a shape")
    shape = geometry[0]
    link_T_geom = _origin(path, element, collision)
    where = f"{element} <{shape.tag}>"
    if shape.tag == "box":
        return Geometry("box", _floats(path, f"{where} size", shape.get("size"), 3, ()), link_T_geom)
    if shape.tag == "cylinder" or shape.tag == "capsule":
        radius = _float_attr(path, where, shape, "radius", float("nan"))
        length = _float_attr(path, where, shape, "length", float("nan"))
        if not (radius > 0 and length >= 0):
            raise RobotModelError(f"{path}: {where}: expected radius > 0 and length >= 0")
        return Geometry(shape.tag, np.array([radius, length]), link_T_geom)
    if shape.tag == "sphere":
        radius = _float_attr(path, where, shape, "radius", float("nan"))
        if not radius > 0:
            raise RobotModelError(f"{path}: {where}: expected radius > 0")
        return Geometry("sphere", np.array([radius]), link_T_geom)
    if shape.tag == "mesh":
        scale = _floats(path, f"{where} scale", shape.get("scale"), 3, (1.0, 1.0, 1.0))
        return Geometry("mesh", scale, link_T_geom, filename=shape.get("filename"))
    raise RobotModelError(f"{path}: {where}: unknown geometry; expected box, cylinder, capsule, sphere or mesh")


def _joint(path: Path, node: ET.Element, links: dict[str, UrdfLink]) -> UrdfJoint:
    name = node.get("name")
    element = f"joint {name!r}"
    if not name:
        raise RobotModelError(f"{path}: <joint> without a name attribute")
    jtype = node.get("type")
    if jtype not in JOINT_TYPES:
        raise RobotModelError(f"{path}: {element} type={jtype!r}: expected one of {', '.join(JOINT_TYPES)}")
    ends = {}
    for tag in ("parent", "child"):
        ref = node.find(tag)
        link = ref.get("link") if ref is not None else None
        if not link:
            raise RobotModelError(f"{path}: {element}: missing <{tag} link=\"...\"/>")
        if link not in links:
            raise RobotModelError(f"{path}: {element} <{tag} link={link!r}>: no such <link> in the file")
        ends[tag] = link
    axis_node = node.find("axis")
    axis = _floats(path, f"{element} <axis xyz>", axis_node.get("xyz") if axis_node is not None else None, 3, (1.0, 0.0, 0.0))
    lower, upper, velocity = 0.0, 0.0, float("inf")
    if jtype in ("revolute", "prismatic"):
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            raise RobotModelError(f"{path}: {element} <axis xyz>: expected a non-zero vector")
        axis = axis / norm
        limit = node.find("limit")
        if limit is None:
            raise RobotModelError(f"{path}: {element}: a {jtype} joint needs <limit lower= upper= velocity=>")
        lower = _float_attr(path, f"{element} <limit>", limit, "lower", 0.0)
        upper = _float_attr(path, f"{element} <limit>", limit, "upper", 0.0)
        velocity = _float_attr(path, f"{element} <limit>", limit, "velocity", float("inf"))
        if upper < lower:
            raise RobotModelError(f"{path}: {element} <limit>: upper={upper} is below lower={lower}")
        if velocity <= 0:
            velocity = float("inf")
    elif jtype == "continuous":
        norm = float(np.linalg.norm(axis))
        if norm < 1e-12:
            raise RobotModelError(f"{path}: {element} <axis xyz>: expected a non-zero vector")
        axis = axis / norm
        lower, upper = -float("inf"), float("inf")
        limit = node.find("limit")
        if limit is not None:
            velocity = _float_attr(path, f"{element} <limit>", limit, "velocity", float("inf"))
            if velocity <= 0:
                velocity = float("inf")
    return UrdfJoint(name, jtype, ends["parent"], ends["child"], _origin(path, element, node), axis, lower, upper, velocity)


def parse_urdf(path: str | Path) -> UrdfModel:
    """Read a URDF file (links, collision geometry, joints) with clear errors on malformed input."""
    path = Path(path)
    if not path.is_file():
        raise RobotModelError(f"{path}: URDF file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotModelError(f"{path}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise RobotModelError(f"{path}: root element <{root.tag}>: expected <robot>")
    links: dict[str, UrdfLink] = {}
    for node in root.findall("link"):
        name = node.get("name")
        if not name:
            raise RobotModelError(f"{path}: <link> without a name attribute")
        if name in links:
            raise RobotModelError(f"{path}: link {name!r} is defined twice")
        collisions = [_geometry(path, f"link {name!r} <collision>", c) for c in node.findall("collision")]
        links[name] = UrdfLink(name, [g for g in collisions if g is not None])
    if not links:
        raise RobotModelError(f"{path}: no <link> elements; expected a robot description")
    joint_by_child: dict[str, UrdfJoint] = {}
    names: set[str] = set()
    for node in root.findall("joint"):
        joint = _joint(path, node, links)
        if joint.name in names:
            raise RobotModelError(f"{path}: joint {joint.name!r} is defined twice")
        if joint.child in joint_by_child:
            raise RobotModelError(f"{path}: link {joint.child!r} is the child of two joints; expected a tree")
        names.add(joint.name)
        joint_by_child[joint.child] = joint
    return UrdfModel(path, root.get("name") or path.stem, links, joint_by_child)
