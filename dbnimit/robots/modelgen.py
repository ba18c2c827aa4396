"""Generate the shipped robot models (data/zora.urdf, data/hal.urdf) and their sphere tables.

The URDFs are written from the small specifications below so link lengths, masses, inertias
(solid box / cylinder formulas) and collision spheres stay consistent; tests check that the
shipped files equal what this module generates. Run ``python -m dbnimit.robots.modelgen``
after changing a specification. Design choices are explained in docs/robots.md.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_bytes

__all__ = ["Box", "Cylinder", "LinkSpec", "JointSpec", "RobotSpec", "zora_spec", "hal_spec", "urdf_text",
           "cover_spheres", "spheres_text", "write_models"]


@dataclass(frozen=True)
class Box:
    """A solid box of full edge lengths ``size`` centred at ``xyz`` in the link frame."""

    size: tuple[float, float, float]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Cylinder:
    """A solid cylinder of ``radius`` and ``length`` along the link's ``axis`` ("x" | "z"), centred at ``xyz``."""

    radius: float
    length: float
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: str = "z"


@dataclass(frozen=True)
class LinkSpec:
    """A link: mass (kg), its shapes (collision = visual), colour, and whether spheres cover it."""

    name: str
    mass: float
    shapes: tuple[Box | Cylinder, ...] = ()
    rgba: str = "0.7 0.7 0.7 1"
    covered: bool = True


@dataclass(frozen=True)
class JointSpec:
    """A joint from ``parent`` to ``child`` at ``xyz`` (no rotation: all frames parallel at q = 0)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0


@dataclass(frozen=True)
class RobotSpec:
    """A robot: links, joints, and the link that carries the swept volume of the gripper fingers."""

    name: str
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]
    envelopes: dict[str, tuple[Box, ...]] = field(default_factory=dict)


# A link without <inertial> gets 1 kg in PyBullet: pure frames (tool points) get 1 g instead.
FRAME_MASS = 0.001

# ---------------------------------------------------------------------------- Zora (§3.3.2, B)
CUBE = 0.05          # PowerCube housing cross-section (m), table B.1
CUBE_MASS = 1.7      # PowerCube PR 070 mass (kg), table B.1
TUBE_MASS_PER_M = 1.5  # aluminium connector tube between modules (kg/m), assumed
PC_VELOCITY = math.radians(150.0)   # table B.1
PC_EFFORT = 46.0                    # max torque (Nm), table B.1
ZORA_SEGMENTS = (0.10, 0.10, 0.10, 0.25, 0.25, 0.08)  # mount->j1, j1->j2, ..., j5->j6 (m)
ZORA_AXES = ((0, 0, 1), (1, 0, 0), (0, 1, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1))  # z x y x y z
BASE_SIZE = (0.50, 0.50, 0.80)      # fixed box standing in for the B21R body (m)
MOUNT_XY = (0.15, 0.0)              # arm mount on the base top, towards the front (m)
FINGER_TRAVEL = 0.034               # each finger closes by up to 34 mm
TCP_Z = 0.12                        # tool centre point above joint 6 (between the fingertips)


def zora_spec() -> RobotSpec:
    """Zora: a B21R-like box base and six PowerCube revolute joints about z, x, y, x, y, z (§3.3.2)."""
    pi = math.pi
    links = [
        LinkSpec("base_link", 100.0, (Box(BASE_SIZE, (0, 0, BASE_SIZE[2] / 2)),), "0.25 0.25 0.3 1", covered=False),
        LinkSpec("arm_mount", CUBE_MASS, (Box((CUBE, CUBE, ZORA_SEGMENTS[0]), (0, 0, ZORA_SEGMENTS[0] / 2)),),
                 "0.6 0.6 0.65 1", covered=False),
    ]
    joints = [JointSpec("mount_joint", "fixed", "base_link", "arm_mount", (MOUNT_XY[0], MOUNT_XY[1], BASE_SIZE[2]))]
    parent = "arm_mount"
    for i in range(6):
        name = f"link{i + 1}"
        length = ZORA_SEGMENTS[i + 1] if i < 5 else 0.05
        mass = CUBE_MASS + TUBE_MASS_PER_M * length
        colour = "0.15 0.3 0.75 1" if i % 2 == 0 else "0.85 0.85 0.85 1"
        links.append(LinkSpec(name, mass, (Box((CUBE, CUBE, length), (0, 0, length / 2)),), colour))
        joints.append(JointSpec(f"joint{i + 1}", "revolute", parent, name, (0, 0, ZORA_SEGMENTS[i]), ZORA_AXES[i],
                                -pi, pi, PC_VELOCITY, PC_EFFORT))
        parent = name
    # Gripper on link6: palm plus two fingers closing along x; tip frame between the fingertips.
    palm = Box((0.10, 0.05, 0.03), (0, 0, 0.065))
    links[-1] = LinkSpec("link6", CUBE_MASS + 0.4, (Box((CUBE, CUBE, 0.05), (0, 0, 0.025)), palm), "0.15 0.3 0.75 1")
    finger = Box((0.01, 0.03, 0.06), (0, 0, 0.03))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        links.append(LinkSpec(f"finger_{side}", 0.05, (finger,), "0.2 0.2 0.2 1", covered=False))
        joints.append(JointSpec(f"finger_{side}_joint", "prismatic", "link6", f"finger_{side}", (sign * 0.04, 0, 0.08),
                                (-sign, 0.0, 0.0), 0.0, FINGER_TRAVEL, 0.05, 20.0))
    links.append(LinkSpec("gripper_tcp", FRAME_MASS, (), covered=False))
    joints.append(JointSpec("tcp_joint", "fixed", "link6", "gripper_tcp", (0, 0, TCP_Z)))
    # The fingers are not on the chain: spheres on link6 cover their whole travel.
    envelope = (Box((0.09, 0.03, 0.06), (0, 0, 0.11)),)
    return RobotSpec("zora", tuple(links), tuple(joints), {"link6": envelope})


# ---------------------------------------------------------------------------- HAL (§3.3.1)
UPPER_ARM = 0.30      # shoulder -> elbow (m)
FOREARM_HAND = 0.35   # elbow -> effector (palm centre) (m)
SHOULDER_HEIGHT = 1.05  # seated adult (m)
HAL_VELOCITY = 5.0    # rad/s, assumed (fast human reaching)
HAL_EFFORT = 60.0


def hal_spec() -> RobotSpec:
    """HAL: 3-DoF shoulder and 3-DoF elbow ball joints, each z-y-x cardan revolutes (§3.3.1)."""
    pi = math.pi
    links = [LinkSpec("torso", 30.0, (Box((0.24, 0.36, 0.65), (0.0, 0.24, SHOULDER_HEIGHT - 0.275)),), "0.8 0.6 0.5 1",
                      covered=False),
             LinkSpec("shoulder", FRAME_MASS, (), covered=False)]
    joints = [JointSpec("shoulder_mount", "fixed", "torso", "shoulder", (0.0, 0.0, SHOULDER_HEIGHT))]
    limits = {"z": (-pi, pi), "y": (-pi / 2, pi / 2), "x": (-pi, pi)}
    axes = {"z": (0, 0, 1), "y": (0, 1, 0), "x": (1, 0, 0)}
    upper_arm = Cylinder(0.05, UPPER_ARM, (UPPER_ARM / 2, 0, 0), "x")
    forearm = Cylinder(0.04, 0.25, (0.125, 0, 0), "x")
    hand = Box((0.18, 0.09, 0.03), (0.34, 0, 0))
    segments = {"shoulder": ("shoulder", (0.0, 0.0, 0.0), "upper_arm", LinkSpec("upper_arm", 2.0, (upper_arm,), "0.8 0.6 0.5 1")),
                "elbow": ("upper_arm", (UPPER_ARM, 0.0, 0.0), "forearm",
                          LinkSpec("forearm", 1.6, (forearm, hand), "0.8 0.6 0.5 1"))}
    for ball, (parent, xyz, _, final_link) in segments.items():
        for k, axis in enumerate("zyx"):
            child = final_link.name if axis == "x" else f"{ball}_{axis}_link"
            if axis != "x":
                links.append(LinkSpec(child, 0.05, (), covered=False))
            else:
                links.append(final_link)
            lower, upper = limits[axis]
            joints.append(JointSpec(f"{ball}_{axis}", "revolute", parent, child, xyz if k == 0 else (0.0, 0.0, 0.0),
                                    axes[axis], lower, upper, HAL_VELOCITY, HAL_EFFORT))
            parent = child
    links.append(LinkSpec("hand_tcp", FRAME_MASS, (), covered=False))
    joints.append(JointSpec("tcp_joint", "fixed", "forearm", "hand_tcp", (FOREARM_HAND, 0.0, 0.0)))
    return RobotSpec("hal", tuple(links), tuple(joints))


# ---------------------------------------------------------------------------- URDF writing
def _fmt(values) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _inertia(mass: float, shapes: tuple[Box | Cylinder, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and inertia tensor about it, the mass split over the shapes by volume."""
    if not shapes:
        return np.zeros(3), np.eye(3) * 1e-6
    volumes = [np.prod(s.size) if isinstance(s, Box) else math.pi * s.radius ** 2 * s.length for s in shapes]
    total = float(sum(volumes))
    com = sum(np.array(s.xyz) * v for s, v in zip(shapes, volumes)) / total
    inertia = np.zeros((3, 3))
    for s, v in zip(shapes, volumes):
        m = mass * v / total
        if isinstance(s, Box):
            a, b, c = s.size
            own = m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        else:
            radial = m * (3 * s.radius ** 2 + s.length ** 2) / 12.0
            axial = m * s.radius ** 2 / 2.0
            own = np.diag([axial, radial, radial] if s.axis == "x" else [radial, radial, axial])
        d = np.array(s.xyz) - com
        inertia += own + m * (d @ d * np.eye(3) - np.outer(d, d))  # parallel-axis theorem
    return com, inertia + np.eye(3) * 1e-6


def _shape_element(parent: ET.Element, tag: str, shape: Box | Cylinder, rgba: str | None, material: str | None) -> None:
    el = ET.SubElement(parent, tag)
    rpy = (0.0, math.pi / 2, 0.0) if isinstance(shape, Cylinder) and shape.axis == "x" else (0.0, 0.0, 0.0)
    ET.SubElement(el, "origin", xyz=_fmt(shape.xyz), rpy=_fmt(rpy))
    geometry = ET.SubElement(el, "geometry")
    if isinstance(shape, Box):
        ET.SubElement(geometry, "box", size=_fmt(shape.size))
    else:
        ET.SubElement(geometry, "cylinder", radius=_fmt([shape.radius]), length=_fmt([shape.length]))
    if material is not None:
        mat = ET.SubElement(el, "material", name=material)
        ET.SubElement(mat, "color", rgba=rgba)


def urdf_text(spec: RobotSpec) -> str:
    """The URDF document of a robot specification (visual = collision geometry, box/cylinder inertias)."""
    robot = ET.Element("robot", name=spec.name)
    robot.append(ET.Comment(" generated by dbnimit.robots.modelgen; see docs/robots.md "))
    for link in spec.links:
        el = ET.SubElement(robot, "link", name=link.name)
        if link.mass > 0:
            com, I = _inertia(link.mass, link.shapes)
            inertial = ET.SubElement(el, "inertial")
            ET.SubElement(inertial, "origin", xyz=_fmt(com), rpy="0 0 0")
            ET.SubElement(inertial, "mass", value=_fmt([link.mass]))
            ET.SubElement(inertial, "inertia", ixx=_fmt([I[0, 0]]), ixy=_fmt([I[0, 1]]), ixz=_fmt([I[0, 2]]),
                          iyy=_fmt([I[1, 1]]), iyz=_fmt([I[1, 2]]), izz=_fmt([I[2, 2]]))
        for k, shape in enumerate(link.shapes):
            _shape_element(el, "visual", shape, link.rgba, f"{link.name}_color{k}")
            _shape_element(el, "collision", shape, None, None)
    for joint in spec.joints:
        el = ET.SubElement(robot, "joint", name=joint.name, type=joint.type)
        ET.SubElement(el, "parent", link=joint.parent)
        ET.SubElement(el, "child", link=joint.child)
        ET.SubElement(el, "origin", xyz=_fmt(joint.xyz), rpy="0 0 0")
        if joint.type != "fixed":
            ET.SubElement(el, "axis", xyz=_fmt(joint.axis))
            ET.SubElement(el, "limit", lower=_fmt([joint.lower]), upper=_fmt([joint.upper]),
                          velocity=_fmt([joint.velocity]), effort=_fmt([joint.effort]))
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


# ---------------------------------------------------------------------------- collision spheres
def _cell_grid(size: np.ndarray, xyz: np.ndarray) -> tuple[np.ndarray, float]:
    """Centres of a grid of near-cubic cells over a box and the radius of the cells' circumsphere."""
    edge = float(np.min(size))
    counts = np.maximum(1, np.ceil(size / edge - 1e-9)).astype(int)
    cell = size / counts
    axes = [(np.arange(c) + 0.5) * s - d / 2 for c, s, d in zip(counts, cell, size)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + xyz
    return grid, float(np.linalg.norm(cell) / 2)


def _cover_shape(shape: Box | Cylinder) -> tuple[np.ndarray, np.ndarray]:
    """Spheres whose union contains the shape: box cells' circumspheres; a cylinder as slices."""
    if isinstance(shape, Box):
        centres, r = _cell_grid(np.array(shape.size, dtype=float), np.array(shape.xyz, dtype=float))
        return centres, np.full(len(centres), r)
    count = max(1, math.ceil(shape.length / shape.radius - 1e-9))
    step = shape.length / count
    offsets = (np.arange(count) + 0.5) * step - shape.length / 2
    axis = np.array([1.0, 0.0, 0.0]) if shape.axis == "x" else np.array([0.0, 0.0, 1.0])
    centres = np.array(shape.xyz, dtype=float) + offsets[:, None] * axis
    r = math.hypot(shape.radius, step / 2)
    return centres, np.full(count, r)


def _point_box_distance(points: np.ndarray, box: Box) -> np.ndarray:
    """Unsigned distance from points (P, 3) to a solid box (0 inside)."""
    d = np.abs(points - np.array(box.xyz)) - np.array(box.size) / 2
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1)


def _point_cylinder_distance(points: np.ndarray, cyl: Cylinder) -> np.ndarray:
    """Unsigned distance from points (P, 3) to a solid cylinder (0 inside)."""
    local = points - np.array(cyl.xyz)
    k = 0 if cyl.axis == "x" else 2
    along = np.abs(local[:, k]) - cyl.length / 2
    radial = np.linalg.norm(np.delete(local, k, axis=1), axis=1) - cyl.radius
    return np.hypot(np.maximum(along, 0.0), np.maximum(radial, 0.0))


def _fibonacci_sphere(count: int) -> np.ndarray:
    """Nearly uniform unit vectors (count, 3)."""
    i = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * i / count)
    azimuth = math.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)


def _geometry_distance(points: np.ndarray, shapes: list[Box | Cylinder]) -> np.ndarray:
    dists = [_point_box_distance(points, s) if isinstance(s, Box) else _point_cylinder_distance(points, s) for s in shapes]
    return np.min(dists, axis=0)


def _finger_shapes(spec: RobotSpec, link: str, closing: float) -> list[Box]:
    """The finger boxes in ``link``'s frame with both fingers closed by ``closing`` metres."""
    shapes = []
    by_name = {l.name: l for l in spec.links}
    for joint in spec.joints:
        if joint.type == "prismatic" and joint.parent == link:
            for box in by_name[joint.child].shapes:
                offset = np.array(joint.xyz) + closing * np.array(joint.axis)
                shapes.append(Box(box.size, tuple(np.array(box.xyz) + offset)))
    return shapes


def cover_spheres(spec: RobotSpec, samples: int = 4000) -> list[tuple[str, np.ndarray, float, float]]:
    """Spheres ``(link, centre, radius, padding)`` covering every covered link's shapes (and the
    finger envelope); padding = largest distance from a sphere surface point to the geometry,
    measured on ``samples`` surface points per sphere (+0.5 mm) over the finger travel."""
    directions = _fibonacci_sphere(samples)
    rows = []
    for link in spec.links:
        if not link.covered:
            continue
        covered = list(link.shapes) + list(spec.envelopes.get(link.name, ()))
        travel = max((j.upper for j in spec.joints if j.type == "prismatic" and j.parent == link.name), default=0.0)
        openings = np.linspace(0.0, travel, 5) if travel > 0 else [0.0]
        for shape in covered:
            centres, radii = _cover_shape(shape)
            for c, r in zip(centres, radii):
                points = c + r * directions
                pad = max(float(np.max(_geometry_distance(points, list(link.shapes) + _finger_shapes(spec, link.name, o))))
                          for o in openings)
                rows.append((link.name, c, float(r), pad + 5e-4))
    return rows


def spheres_text(spec: RobotSpec) -> str:
    """The CSV sphere table of a robot (header link,x,y,z,r,pad; ``# padding:`` = the largest pad)."""
    rows = cover_spheres(spec)
    lines = [f"# collision spheres of {spec.name}, generated by dbnimit.robots.modelgen (see docs/robots.md)",
             "# centre (x, y, z) in the link frame, radius r and padding pad in metres",
             f"# padding: {max(r[3] for r in rows) + 2e-4:.4f}",
             "link,x,y,z,r,pad"]
    # Rounding to 0.1 mm: radii round up (+0.1 mm) so the rounded centres still cover the geometry.
    lines += [f"{link},{c[0]:.4f},{c[1]:.4f},{c[2]:.4f},{math.ceil((r + 1e-4) * 1e4) / 1e4:.4f},{pad + 2e-4:.4f}"
              for link, c, r, pad in rows]
    return "\n".join(lines) + "\n"


def write_models(folder: str | Path) -> list[Path]:
    """Write zora.urdf, hal.urdf and HAL's sphere table into ``folder`` (Zora's table is fitted to its URDF's
    geometry with its gripper states by :mod:`dbnimit.robots.meshfit`, as every profiled robot's)."""
    folder = Path(folder)
    written = []
    for spec in (zora_spec(), hal_spec()):
        written.append(atomic_write_bytes(folder / f"{spec.name}.urdf", urdf_text(spec).encode()))
    written.append(atomic_write_bytes(folder / "hal_spheres.csv", spheres_text(hal_spec()).encode()))
    return written


if __name__ == "__main__":
    for path in write_models(Path(__file__).parent / "data"):
        print(path)
