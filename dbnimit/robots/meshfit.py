"""Collision spheres fitted to a URDF's collision geometry: covering (never under-reaching) and tight, per gripper state.

**Geometry.** For every moving link on the chain, the convex parts PyBullet collides with, in the link's frame:
boxes as their corners (``getCollisionShapeData``), meshes as their vertices (``getMeshData``), a mesh file
holding several objects (a V-HACD decomposition) split into its objects, as PyBullet splits it into convex
hulls. The gripper links hanging off the link (fingers, knuckles: not on the chain, moved by the profile's
gripper joints) are taken twice: at the open position (state ``open``: the space between the open fingers,
the grasped object's place, stays free) and swept over their travel (state ``closed``: each part's hull over
``openings`` positions from open to closed, the fingers wherever they close on an object). The link's own
parts are in every state (state ``any``). An open part remembers its gripper link (``finger``), so that
:mod:`dbnimit.robots.opening` can move its spheres to any opening, and :func:`opening_widths` records the width
between the fingers from open to closed (the table's ``# widths:`` line).

**Cover.** Each part's convex hull is covered on its own by a greedy set cover: target points on the hull's
surface (area-uniform on its facets, with its vertices) and inside it; candidate centres inside the hull,
each with the largest radius that stays inside the hull pushed out by ``gap`` (radius = the centre's depth
below the nearest facet + ``gap``, so no sphere stands out of a facet by more than ``gap``); the candidate
covering most uncovered targets is taken until every target is covered. Targets deeper than
``INSIDE_MARGIN`` inside another part of the same rigid body (the link's, or the same gripper link's; an xArm
link's overlapping V-HACD pieces, a box overlapping its neighbour) are not on the robot's surface: an obstacle
reaches them only through that part, whose own spheres cover it, so they are left out. Each radius is then shrunk to the
farthest target it is the best cover of, a denser check sample grows a radius wherever a point is left out,
and a slack is added (``RADIUS_SLACK`` for meshes, ``PRIMITIVE_SLACK`` for boxes and other primitives). The spheres cover each part's hull, so the sphere distance never exceeds
PyBullet's (no inward overshoot), and they stand out by about ``gap`` at most: deep centres cover large
patches of a flat or convex face, sharp edges and thin parts take more, smaller spheres. When a robot's fit
has more than ``max_spheres`` spheres (the budget: an obstacle factor's cost is linear in them) the gap grows
by ``gap_step`` and the fit is redone.

**Pads.** The gap of each sphere (surface to geometry) is measured with PyBullet point probes on the
sphere's surface, the worst over ``openings`` gripper positions (the ``pad`` column); an open sphere's also
against its own gripper link alone, which bounds it at every opening it is moved to.

Run ``python -m dbnimit.robots.meshfit NAME`` to rewrite ``data/NAME_spheres.csv`` of a profile (docs/robots.md,
"Mesh-fitted spheres").
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from ..errors import RobotModelError
from .spheres import GRIPPER_STATES

__all__ = ["FitSettings", "Part", "link_parts", "cover_hull", "fit", "fit_spheres", "opening_widths", "spheres_csv_text",
           "write_table", "finger_links"]


RADIUS_SLACK = 1e-3
"""Added to the radii of a mesh's spheres (m): PyBullet keeps a collision margin around mesh hulls (measured: up
to 0.3 mm outside the vertices getMeshData reports), and the check sample is finite."""
WIDTH_SAMPLES = 21
"""Gripper positions from open to closed at which the table records the width between the fingers."""
INSIDE_MARGIN = 1e-3
"""m: a part's points at least this deep inside another part of the same body are not on the robot's surface (an
obstacle reaches them only through that part) and are left out of its cover (:func:`cover_hull`)."""
PRIMITIVE_SLACK = 3e-4
"""Added to the radii of a primitive's (box, sphere, cylinder) spheres: exact corners, only the check sample's spacing."""


@dataclass(frozen=True)
class FitSettings:
    """Options of the fit (a profile's ``sphere_fit`` overrides them)."""

    gap: float = 0.006
    """How far (m) a sphere may stand out of the facets of the part it covers."""
    max_spheres: int = 120
    """The budget: the gap grows by ``gap_step`` until the robot's fit has at most this many spheres."""
    gap_step: float = 0.002
    samples: int = 4000
    """Target points on (and inside) each part's hull."""
    candidates: int = 2500
    """Candidate centres drawn inside each part's hull (the surface targets are candidates too)."""
    openings: int = 9
    """Gripper positions from open to closed: the closed state's sweep and the pads' measurement."""
    probe_points: int = 1500
    """Surface points per sphere at which the gap to the geometry is measured."""
    seed: int = 0


@dataclass(frozen=True)
class Part:
    """One convex part's points (P, 3) in the frame of chain link ``link``, in gripper state ``state``."""

    link: str
    points: np.ndarray
    state: str
    bodies: tuple[int, ...]
    """PyBullet link indices of the link and the gripper links it carries (for the gap probes)."""
    slack: float = RADIUS_SLACK
    """Added to the radii (:data:`RADIUS_SLACK` for meshes, :data:`PRIMITIVE_SLACK` for primitives)."""
    finger: str = ""
    """For an ``open`` part: the gripper link it belongs to (its spheres move with that link to any opening,
    :mod:`dbnimit.robots.opening`); empty otherwise."""


def _matrix(position, quat) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = position
    return T


def _apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


class _Robot:
    """The chain's URDF loaded in a private PyBullet client: link frames, convex collision parts, gripper links."""

    def __init__(self, chain, gripper: dict[str, tuple[float, float]]) -> None:
        import pybullet
        from pybullet_utils import bullet_client

        self.pb = pybullet
        self.p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.body = self.p.loadURDF(str(chain.urdf_path), useFixedBase=True)
        infos = [self.p.getJointInfo(self.body, j) for j in range(self.p.getNumJoints(self.body))]
        self.link_index = {i[12].decode(): i[0] for i in infos}
        self.link_name = {index: name for name, index in self.link_index.items()}
        self.joint_index = {i[1].decode(): i[0] for i in infos}
        self.parent = {i[0]: i[16] for i in infos}
        self.chain = chain
        missing = [j for j in gripper if j not in self.joint_index]
        if missing:
            raise RobotModelError(f"{chain.urdf_path}: gripper joints {missing} are not in the URDF")
        self.gripper = gripper
        self.gripper_joints = {self.joint_index[j] for j in gripper}   # a joint's index is its child link's

    def close(self) -> None:
        self.p.disconnect()

    def set_gripper(self, s: float) -> None:
        """Gripper at fraction ``s`` of the way from open (0) to closed (1)."""
        for name, (opened, closed) in self.gripper.items():
            self.p.resetJointState(self.body, self.joint_index[name], opened + s * (closed - opened))

    def _com(self, index: int) -> np.ndarray:
        if index < 0:
            return _matrix(*self.p.getBasePositionAndOrientation(self.body))
        s = self.p.getLinkState(self.body, index, computeForwardKinematics=True)
        return _matrix(s[0], s[1])

    def link_frame(self, index: int) -> np.ndarray:
        if index < 0:
            return np.eye(4)
        s = self.p.getLinkState(self.body, index, computeForwardKinematics=True)
        return _matrix(s[0], s[1]) @ np.linalg.inv(_matrix(s[2], s[3]))   # world_T_com · com_T_link

    def parts(self, index: int) -> list[tuple[np.ndarray, float]]:
        """World points of every convex part link ``index`` collides with (see the module docstring), each with the
        slack its radii need."""
        com = self._com(index)
        out = []
        for k, shape in enumerate(self.p.getCollisionShapeData(self.body, index)):
            geometry, size, filename, position, orientation = shape[2], np.asarray(shape[3]), shape[4], shape[5], shape[6]
            local = _matrix(position, orientation)
            if geometry == self.pb.GEOM_BOX:
                corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * (0.5 * size)
                out.append((_apply(com @ local, corners), PRIMITIVE_SLACK))
            elif geometry == self.pb.GEOM_SPHERE:
                out.append((_apply(com @ local, size[0] * _fibonacci(200)), RADIUS_SLACK))
            elif geometry in (self.pb.GEOM_CYLINDER, self.pb.GEOM_CAPSULE):
                height, radius = size[0], size[1]
                ring = np.stack([np.cos(np.linspace(0, 2 * math.pi, 64, endpoint=False)),
                                 np.sin(np.linspace(0, 2 * math.pi, 64, endpoint=False))], axis=1) * radius / math.cos(math.pi / 64)
                ends = [-0.5 * height, 0.5 * height]
                points = np.vstack([np.c_[ring, np.full(64, z)] for z in ends])
                if geometry == self.pb.GEOM_CAPSULE:
                    cap = radius * _fibonacci(200) / math.cos(math.pi / 16)
                    points = np.vstack([points, cap + [0, 0, ends[0]], cap + [0, 0, ends[1]]])
                out.append((_apply(com @ local, points), RADIUS_SLACK))
            elif geometry == self.pb.GEOM_MESH:
                # all the link's vertices (collisionShapeIndex picks only the first object of a multi-object file)
                count, vertices = self.p.getMeshData(self.body, index)
                vertices = np.asarray(vertices, float).reshape(-1, 3)
                counts = _obj_object_sizes(filename.decode() if isinstance(filename, bytes) else str(filename))
                pieces = np.split(vertices, np.cumsum(counts)[:-1]) if counts and sum(counts) == len(vertices) else [vertices]
                out += [(_apply(com, piece), RADIUS_SLACK) for piece in pieces if len(piece) >= 4]
            else:
                raise RobotModelError(f"{self.chain.urdf_path}: link {index}: collision geometry type {geometry} "
                                      "cannot be fitted (expected a box, sphere, cylinder, capsule or mesh)")
        return out

    def carried(self, index: int, chain_indices: set[int]) -> list[tuple[int, bool]]:
        """Links below ``index`` that are not on the chain, recursively, each with whether a gripper joint moves it."""
        out, frontier = [], [(index, False)]
        while frontier:
            parent, moved = frontier.pop()
            for child, p in self.parent.items():
                if p == parent and child not in chain_indices:
                    entry = (child, moved or child in self.gripper_joints)
                    out.append(entry)
                    frontier.append(entry)
        return out


def _obj_object_sizes(filename: str) -> list[int]:
    """Vertex counts of the objects (``o`` lines) of an OBJ file in file order; [] for other files or one object."""
    if not filename.lower().endswith(".obj") or not Path(filename).is_file():
        return []
    counts: list[int] = []
    for line in Path(filename).read_text(errors="replace").splitlines():
        if line.startswith("o "):
            counts.append(0)
        elif line.startswith("v ") and counts:
            counts[-1] += 1
    return counts if len(counts) > 1 else []


def link_parts(chain, gripper: dict[str, tuple[float, float]], settings: FitSettings = FitSettings()) -> list[Part]:
    """The convex parts of every moving chain link, in the link's frame, per gripper state (the module docstring)."""
    robot = _Robot(chain, gripper)
    try:
        on_chain = {robot.link_index[name] for name in chain.link_names if name in robot.link_index}
        out = []
        for name in chain.link_names:
            if name not in robot.link_index or chain._anchors[name].joints == 0:
                continue                               # the fixed base and the mount are not covered
            index = robot.link_index[name]
            carried = robot.carried(index, on_chain)
            bodies = (index, *[c for c, _ in carried])
            fixed = [index, *[c for c, moved in carried if not moved]]
            moving = [c for c, moved in carried if moved]

            def local_parts(indices: list[int], s: float) -> list[tuple[np.ndarray, float, int]]:
                robot.set_gripper(s)
                link_T_world = np.linalg.inv(robot.link_frame(index))
                return [(_apply(link_T_world, part), slack, i) for i in indices for part, slack in robot.parts(i)]

            out += [Part(name, pts, "any", bodies, slack) for pts, slack, _ in local_parts(fixed, 0.0)]
            if moving:
                out += [Part(name, pts, "open", bodies, slack, robot.link_name[i]) for pts, slack, i in local_parts(moving, 0.0)]
                sweep = [local_parts(moving, float(s)) for s in np.linspace(0.0, 1.0, settings.openings)]
                out += [Part(name, np.vstack([pts for pts, _, _ in positions]), "closed", bodies, positions[0][1])
                        for positions in zip(*sweep)]
        return out
    finally:
        robot.close()


def _surface_samples(hull: ConvexHull, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points uniform by area on the hull's facets, plus its vertices."""
    tri = hull.points[hull.simplices]                       # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    facet = rng.choice(len(tri), size=count, p=area / area.sum())
    u, v = rng.uniform(size=(2, count))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[facet]
    points = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return np.vstack([points, hull.points[hull.vertices]])


def _interior_samples(hull: ConvexHull, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points uniform inside the hull (rejection from its bounding box)."""
    lo, hi = hull.points.min(axis=0), hull.points.max(axis=0)
    inside = np.zeros((0, 3))
    for _ in range(200):
        draw = rng.uniform(lo, hi, (4 * count, 3))
        inside = np.vstack([inside, draw[_depth(hull, draw) >= 0]])
        if len(inside) >= count:
            break
    return inside[:count]


def _depth(hull: ConvexHull, points: np.ndarray) -> np.ndarray:
    """Distance of each point below the nearest facet plane (negative outside; scipy's facet normals are unit)."""
    return -np.max(points @ hull.equations[:, :3].T + hull.equations[:, 3], axis=1)


def _deepen(hull: ConvexHull, points: np.ndarray, steps: int = 40) -> np.ndarray:
    """``points`` moved up the depth (a concave function: the minimum over the facets) by subgradient steps away from
    the nearest facet with shrinking steps: they end near the hull's medial ridge (a box's axis), where a sphere
    reaches farthest for its gap."""
    A, b = hull.equations[:, :3], hull.equations[:, 3]
    x = points.copy()
    step = 0.05 * float(np.max(np.ptp(hull.points, axis=0)))
    for i in range(steps):
        nearest = np.argmax(x @ A.T + b, axis=1)
        moved = x - (step * 0.9 ** i) * A[nearest]
        better = _depth(hull, moved) > _depth(hull, x)
        x[better] = moved[better]
    return x


def _covering(centres: np.ndarray, radii: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(K, P) bool: point p lies in sphere k (in chunks of 400 spheres: the differences of all pairs would take GBs)."""
    out = np.empty((len(centres), len(points)), bool)
    for start in range(0, len(centres), 400):
        block = slice(start, start + 400)
        out[block] = np.sum((centres[block, None] - points[None]) ** 2, axis=-1) <= radii[block, None] ** 2
    return out


def cover_hull(points: np.ndarray, settings: FitSettings = FitSettings(), gap: float | None = None,
               slack: float = RADIUS_SLACK, inside: tuple[np.ndarray, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres (k, 3), radii (k,)) whose union contains the convex hull of ``points``, none standing out
    of a facet by more than ``gap`` (default ``settings.gap``) + ``slack`` (see the module docstring); the hull's
    points deeper than :data:`INSIDE_MARGIN` in one of the hulls ``inside`` (facet equations, scipy's
    ``ConvexHull.equations``: parts of the same rigid body, covered on their own) are left to those."""
    gap = settings.gap if gap is None else float(gap)
    try:
        hull = ConvexHull(points)
    except Exception:                                       # flat or degenerate: thicken it by the slack
        jitter = np.random.default_rng(settings.seed).normal(scale=1e-4, size=points.shape)
        hull = ConvexHull(np.vstack([points, points + jitter]))
    rng = np.random.default_rng(settings.seed)
    surface = _surface_samples(hull, settings.samples, rng)
    targets = _outside(np.vstack([surface, _interior_samples(hull, settings.samples // 8, rng)]), inside)
    interior = _interior_samples(hull, settings.candidates, rng)
    half = len(interior) // 2
    candidates = np.vstack([interior[:half], _deepen(hull, interior[half:]), surface])
    reach = np.maximum(_depth(hull, candidates), 0.0) + gap
    covers = _covering(candidates, reach, targets)
    weights = covers.astype(np.float32)
    uncovered = np.ones(len(targets), np.float32)
    if not len(targets):
        return np.zeros((0, 3)), np.zeros(0)
    chosen: list[int] = []
    while uncovered.any():
        best = int(np.argmax(weights @ uncovered))
        chosen.append(best)
        uncovered[covers[best]] = 0.0
    centres, reach = candidates[chosen], reach[chosen]
    # shrink each radius to the farthest target it covers with the most room to spare
    distance = np.linalg.norm(centres[:, None] - targets[None], axis=-1)
    owner = np.argmax(np.where(distance <= reach[:, None], reach[:, None] - distance, -np.inf), axis=0)
    radii = np.array([distance[k, owner == k].max(initial=0.0) for k in range(len(centres))])
    keep = np.flatnonzero(np.bincount(owner, minlength=len(centres)) > 0)
    centres, radii = centres[keep], radii[keep]
    # a denser check: a point left out grows the radius of the sphere it is nearest to leaving
    check = _outside(_surface_samples(hull, 4 * settings.samples, np.random.default_rng(settings.seed + 1)), inside)
    distance = np.linalg.norm(centres[:, None] - check[None], axis=-1)
    short = distance - radii[:, None]
    out = short.min(axis=0) > 0
    if out.any():
        nearest = np.argmin(short[:, out], axis=0)
        for k, need in zip(nearest, distance[:, out][nearest, np.arange(out.sum())]):
            radii[k] = max(radii[k], need)
    return centres, radii + slack


def _outside(points: np.ndarray, inside: tuple[np.ndarray, ...]) -> np.ndarray:
    """``points`` less those deeper than :data:`INSIDE_MARGIN` in one of the hulls ``inside`` (facet equations)."""
    keep = np.ones(len(points), bool)
    for equations in inside:
        keep &= np.max(points @ equations[:, :3].T + equations[:, 3], axis=1) > -INSIDE_MARGIN
    return points[keep]


def _fibonacci(count: int) -> np.ndarray:
    i = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * i / count)
    azimuth = math.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)


def _gaps(robot: _Robot, link: str, bodies: tuple[int, ...], centres: np.ndarray, radii: np.ndarray,
          settings: FitSettings) -> np.ndarray:
    """Largest distance (m) from each sphere's surface to the geometry of ``bodies`` (PyBullet's closest points of
    a point-sized probe), the worst over ``settings.openings`` gripper positions from open to closed."""
    p = robot.p
    probe = p.createMultiBody(0, p.createCollisionShape(robot.pb.GEOM_SPHERE, radius=1e-5))
    directions = _fibonacci(settings.probe_points)
    # one body (a link alone, or an open part's own gripper link, rigid with its spheres): one opening suffices
    openings = np.linspace(0.0, 1.0, settings.openings) if len(bodies) > 1 and robot.gripper else [0.0]
    gaps = np.zeros(len(radii))
    try:
        for s in openings:
            robot.set_gripper(float(s))
            world_T_link = robot.link_frame(robot.link_index[link])
            for k, (c, r) in enumerate(zip(centres, radii)):
                for point in _apply(world_T_link, c + r * directions):
                    p.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1])
                    hits = [hit[8] for body in bodies for hit in p.getClosestPoints(probe, robot.body, 0.2, linkIndexB=body)]
                    gaps[k] = max(gaps[k], max(min(hits, default=0.2), 0.0))
    finally:
        p.removeBody(probe)
    return gaps


def _hull(points: np.ndarray) -> ConvexHull:
    try:
        return ConvexHull(points)
    except Exception:                                       # flat or degenerate: as cover_hull thickens it
        jitter = np.random.default_rng(0).normal(scale=1e-4, size=points.shape)
        return ConvexHull(np.vstack([points, points + jitter]))


def _shares_body(part: Part, other: Part) -> bool:
    """Whether ``other`` is solid wherever ``part`` is (so ``part``'s points deep inside it are not on the robot's
    surface): a rigid part (``any``) for the other rigid parts, an open part for the others of the same gripper
    link (they move together to every opening, :mod:`dbnimit.robots.opening`); never for the closed sweep (the
    swept hulls are not the geometry at any one opening)."""
    if part.state == "any":
        return other.state == "any"
    return part.state == other.state == "open" and part.finger == other.finger


def _cover_parts(parts: list[Part], settings: FitSettings) -> tuple[float, list[tuple[Part, np.ndarray, np.ndarray]]]:
    """Every part covered at the smallest gap (from ``settings.gap`` up by ``gap_step``) within the budget."""
    gap = settings.gap
    hulls = [_hull(part.points) for part in parts]
    inside = [tuple(hulls[j].equations for j, other in enumerate(parts)
                    if j != i and other.link == part.link and _shares_body(part, other)) for i, part in enumerate(parts)]
    while True:
        covered = [(part, *cover_hull(part.points, settings, gap, part.slack, others))
                   for part, others in zip(parts, inside)]
        total = sum(len(r) for _, _, r in covered)
        if total <= settings.max_spheres or gap >= 0.05:
            return gap, covered
        gap += settings.gap_step


Row = tuple[str, np.ndarray, float, float, str, str]
"""One fitted sphere: ``(link, centre, radius, pad, state, finger)`` (``finger``: :attr:`Part.finger`)."""


def fit(chain, gripper: dict[str, tuple[float, float]], settings: FitSettings = FitSettings(),
        gaps: bool = True) -> tuple[float, list[Row]]:
    """The gap the budget allowed and rows ``(link, centre, radius, pad, state, finger)`` covering every moving link
    of ``chain`` (the module docstring); ``gaps`` False leaves the pads 0 (no probes)."""
    gap, covered = _cover_parts(link_parts(chain, gripper, settings), settings)
    robot = _Robot(chain, gripper) if gaps else None
    rows = []
    try:
        for part, centres, radii in covered:
            pads = _gaps(robot, part.link, part.bodies, centres, radii, settings) if gaps else np.zeros(len(radii))
            if gaps and part.finger:
                # also against its own gripper link alone: a bound wherever the link moves the spheres
                # (every opening, :mod:`dbnimit.robots.opening`)
                own = (robot.link_index[part.finger],)
                pads = np.maximum(pads, _gaps(robot, part.link, own, centres, radii, settings))
            rows += [(part.link, c, float(r), float(g), part.state, part.finger) for c, r, g in zip(centres, radii, pads)]
    finally:
        if robot is not None:
            robot.close()
    order = {state: i for i, state in enumerate(GRIPPER_STATES)}
    return gap, sorted(rows, key=lambda row: (chain.link_names.index(row[0]), order[row[4]]))


def fit_spheres(chain, gripper: dict[str, tuple[float, float]], settings: FitSettings = FitSettings(),
                gaps: bool = True) -> list[Row]:
    """The rows of :func:`fit`."""
    return fit(chain, gripper, settings, gaps)[1]


def opening_widths(chain, gripper: dict[str, tuple[float, float]], contacts: list[str], count: int = WIDTH_SAMPLES
                   ) -> np.ndarray:
    """(count,) the distance (m) between the two ``contacts`` links (the finger pads; PyBullet's closest points of
    their collision geometry) at ``count`` gripper positions from open (0) to closed (1): the width of an object
    the fingers rest on at each position."""
    if len(contacts) != 2:
        raise RobotModelError(f"{chain.urdf_path}: the gripper's width needs two finger links, got {contacts}")
    robot = _Robot(chain, gripper)
    try:
        missing = [c for c in contacts if c not in robot.link_index]
        if missing:
            raise RobotModelError(f"{chain.urdf_path}: finger links {missing} are not in the URDF")
        a, b = (robot.link_index[c] for c in contacts)
        widths = []
        for s in np.linspace(0.0, 1.0, count):
            robot.set_gripper(float(s))
            hits = robot.p.getClosestPoints(robot.body, robot.body, 1.0, linkIndexA=a, linkIndexB=b)
            widths.append(max(min((h[8] for h in hits), default=1.0), 0.0))
        return np.array(widths)
    finally:
        robot.close()


def spheres_csv_text(name: str, rows: list[Row], gap: float | None = None, widths: np.ndarray | None = None) -> str:
    """The sphere table (header link,x,y,z,r,pad,state,finger; radii rounded up so rounded centres still cover; pads
    +0.5 mm for the probes' spacing and +0.2 mm for rounding, as modelgen's tables; ``# widths:`` the gripper's
    width at evenly spaced positions from open to closed, :func:`opening_widths`)."""
    rows = [(link, c, r, pad + 5e-4, state, finger) for link, c, r, pad, state, finger in rows]
    counts = {s: sum(r[4] == s for r in rows) for s in GRIPPER_STATES}
    lines = [f"# collision spheres of {name}, fitted to its URDF's collision geometry by dbnimit.robots.meshfit",
             "# (docs/robots.md); centre (x, y, z) in the link frame, radius r, gap pad to the geometry, metres;",
             "# state: any, or the gripper state (open / closed) in which the sphere is part of the model;",
             "# finger: the gripper link an open sphere covers (it moves with it to any opening, dbnimit.robots.opening)",
             f"# spheres: {len(rows)} ({', '.join(f'{s} {n}' for s, n in counts.items())})"
             + ("" if gap is None else f", fitted with gap {gap:.3f} m"),
             f"# padding: {max(r[3] for r in rows) + 2e-4:.4f}"]
    if widths is not None:
        lines.append("# widths: " + " ".join(f"{w:.4f}" for w in widths))
    lines.append("link,x,y,z,r,pad,state,finger")
    lines += [f"{link},{c[0]:.4f},{c[1]:.4f},{c[2]:.4f},{math.ceil((r + 1e-4) * 1e4) / 1e4:.4f},{pad + 2e-4:.4f},{state},"
              f"{finger}" for link, c, r, pad, state, finger in rows]
    return "\n".join(lines) + "\n"


def write_table(name: str) -> Path:
    """Fit and write ``data/<name>_spheres.csv`` of the profile ``name``."""
    from dataclasses import fields

    from ..fileio import atomic_write_bytes
    from . import load
    from .profile import DATA, load_profile

    profile = load_profile(name)
    known = {f.name for f in fields(FitSettings)}
    unknown = sorted(set(profile.sphere_fit) - known)
    if unknown:
        raise RobotModelError(f"{profile.source}: sphere_fit.{unknown[0]}: expected one of {sorted(known)}")
    settings = FitSettings(**profile.sphere_fit)
    chain = load(name, with_spheres=False)
    gap, rows = fit(chain, profile.gripper, settings)
    widths = opening_widths(chain, profile.gripper, finger_links(chain, profile)) if profile.gripper else None
    return atomic_write_bytes(DATA / f"{name}_spheres.csv", spheres_csv_text(name, rows, gap, widths).encode())


def finger_links(chain, profile) -> list[str]:
    """The links that hold an object: the profile's ``contacts``, else the gripper joints' child links."""
    if profile.contacts:
        return list(profile.contacts)
    from .urdf import parse_urdf

    joints = {j.name: j for j in parse_urdf(chain.urdf_path).joint_by_child.values()}
    return [joints[name].child for name in profile.gripper if name in joints][:2]


if __name__ == "__main__":
    for robot_name in sys.argv[1:] or ["zora", "panda", "xarm6"]:
        print(write_table(robot_name))
