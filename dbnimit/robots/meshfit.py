"""Collision spheres fitted to a URDF's collision meshes, for robots whose geometry is not boxes.

For every moving link on the chain the collision vertices are read from PyBullet (``getMeshData``:
the shapes PyBullet itself collides with) in the link's frame, together with the vertices of the
gripper links hanging off it (fingers and knuckles, which are not on the chain) at several openings
between open and closed, so the spheres cover the fingers wherever they are. The convex hull of those
points is split into ``k`` cells (k-means centres of points drawn inside the hull, each cell the hull
cut by the bisector planes to the other centres, ``scipy.spatial.HalfspaceIntersection``); each
cell's sphere is the smallest sphere found around the cell's vertices. The cells tile the hull, so the
spheres cover it: the sphere distance never exceeds PyBullet's (no inward overshoot), and the gap
(sphere surface to geometry) is measured per sphere with PyBullet point probes on the sphere's surface
(the ``pad`` column). ``k`` grows per link until the spheres' volume is at most ``volume_ratio`` times
the hull's and no radius exceeds ``max_radius`` (or ``max_per_link``; where no k meets both, the k with
the smallest volume ratio + largest radius / ``max_radius`` is kept). Run ``python -m dbnimit.robots.meshfit NAME`` to rewrite
``data/NAME_spheres.csv`` of a profile (docs/robots.md, "Mesh-fitted spheres").
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, HalfspaceIntersection

from ..errors import RobotModelError

__all__ = ["FitSettings", "LinkCloud", "link_clouds", "cover_hull", "fit_spheres", "spheres_csv_text", "write_table"]


RADIUS_SLACK = 1e-3
"""Added to every radius (m): PyBullet keeps a collision margin around mesh hulls (measured: up to 0.3 mm
outside the vertices getMeshData reports)."""


@dataclass(frozen=True)
class FitSettings:
    """Options of the fit (a profile's ``sphere_fit`` overrides them)."""

    volume_ratio: float = 2.2
    """Stop adding spheres to a link once their summed volume is at most this multiple of the hull's ..."""
    max_radius: float = 0.07
    """... and no radius exceeds this (m)."""
    max_per_link: int = 8
    samples: int = 6000
    """Points drawn inside each hull for the k-means cells."""
    openings: int = 5
    """Gripper positions from open to closed whose finger vertices join the flange link's cloud."""
    probe_points: int = 1500
    """Surface points per sphere at which the gap to the geometry is measured."""
    seed: int = 0


@dataclass(frozen=True)
class LinkCloud:
    """Collision vertices (P, 3) of one chain link (and the gripper links carried by it) in its frame."""

    link: str
    points: np.ndarray
    bodies: tuple[int, ...]
    """PyBullet link indices whose geometry the cloud holds (for the gap probes)."""


def _matrix(position, quat) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat).as_matrix()
    T[:3, 3] = position
    return T


def _apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


class _Robot:
    """The chain's URDF loaded in a private PyBullet client, with link frames and collision vertices."""

    def __init__(self, chain, gripper: dict[str, tuple[float, float]]) -> None:
        import pybullet
        from pybullet_utils import bullet_client

        self.pb = pybullet
        self.p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.body = self.p.loadURDF(str(chain.urdf_path), useFixedBase=True)
        infos = [self.p.getJointInfo(self.body, j) for j in range(self.p.getNumJoints(self.body))]
        self.link_index = {i[12].decode(): i[0] for i in infos}
        self.joint_index = {i[1].decode(): i[0] for i in infos}
        self.parent = {i[0]: i[16] for i in infos}
        self.chain = chain
        missing = [j for j in gripper if j not in self.joint_index]
        if missing:
            raise RobotModelError(f"{chain.urdf_path}: gripper joints {missing} are not in the URDF")
        self.gripper = gripper

    def close(self) -> None:
        self.p.disconnect()

    def set_gripper(self, s: float) -> None:
        """Gripper at fraction ``s`` of the way from open (0) to closed (1)."""
        for name, (opened, closed) in self.gripper.items():
            self.p.resetJointState(self.body, self.joint_index[name], opened + s * (closed - opened))

    def link_frame(self, index: int) -> np.ndarray:
        if index < 0:
            return np.eye(4)
        s = self.p.getLinkState(self.body, index, computeForwardKinematics=True)
        return _matrix(s[0], s[1]) @ np.linalg.inv(_matrix(s[2], s[3]))   # world_T_com · com_T_link

    def vertices(self, index: int) -> np.ndarray:
        """World collision vertices of link ``index`` (getMeshData gives them in the link's inertial frame)."""
        count, verts = self.p.getMeshData(self.body, index)
        if count == 0:
            return np.zeros((0, 3))
        if index < 0:
            com = _matrix(*self.p.getBasePositionAndOrientation(self.body))
        else:
            s = self.p.getLinkState(self.body, index, computeForwardKinematics=True)
            com = _matrix(s[0], s[1])
        return _apply(com, np.asarray(verts, float))

    def carried(self, index: int, chain_indices: set[int]) -> list[int]:
        """Links below ``index`` that are not on the chain (the gripper's), recursively."""
        out, frontier = [], [index]
        while frontier:
            parent = frontier.pop()
            for child, p in self.parent.items():
                if p == parent and child not in chain_indices:
                    out.append(child)
                    frontier.append(child)
        return out


def link_clouds(chain, gripper: dict[str, tuple[float, float]], settings: FitSettings = FitSettings()) -> list[LinkCloud]:
    """The collision vertices of every moving chain link with geometry, in the link's frame (see the module docstring)."""
    robot = _Robot(chain, gripper)
    try:
        on_chain = {robot.link_index[name] for name in chain.link_names if name in robot.link_index}
        clouds = []
        for name in chain.link_names:
            if name not in robot.link_index or chain._anchors[name].joints == 0:
                continue                               # the fixed base and the mount are not covered
            index = robot.link_index[name]
            extra = robot.carried(index, on_chain)
            openings = np.linspace(0.0, 1.0, settings.openings) if extra and gripper else [0.0]
            parts = []
            for s in openings:
                robot.set_gripper(float(s))
                link_T_world = np.linalg.inv(robot.link_frame(index))
                parts += [_apply(link_T_world, robot.vertices(i)) for i in [index, *extra]]
            points = np.vstack(parts)
            if len(points) >= 4:
                clouds.append(LinkCloud(name, points, (index, *extra)))
        return clouds
    finally:
        robot.close()


def _inside(hull: ConvexHull, points: np.ndarray) -> np.ndarray:
    return np.all(points @ hull.equations[:, :3].T + hull.equations[:, 3] <= 1e-12, axis=1)


def _enclosing_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A small sphere containing ``points``: the centre minimising the largest distance (Nelder–Mead from
    the bounding box's centre), radius that largest distance (+0.1 mm for rounding)."""
    start = 0.5 * (points.min(axis=0) + points.max(axis=0))
    res = minimize(lambda c: np.max(np.linalg.norm(points - c, axis=1)), start, method="Nelder-Mead",
                   options={"xatol": 1e-6, "fatol": 1e-7, "maxiter": 2000})
    centre = res.x if res.fun <= np.max(np.linalg.norm(points - start, axis=1)) else start
    return centre, float(np.max(np.linalg.norm(points - centre, axis=1))) + RADIUS_SLACK


def _cells(hull: ConvexHull, centres: np.ndarray) -> list[np.ndarray]:
    """Vertices of the hull cut into the Voronoi cells of ``centres`` (empty cells left out)."""
    out = []
    for i, c in enumerate(centres):
        planes = [hull.equations]
        for j, o in enumerate(centres):
            if j != i:          # keep the side nearer c: (o − c)·x − (|o|² − |c|²)/2 <= 0
                planes.append(np.r_[o - c, -0.5 * (o @ o - c @ c)][None])
        halfspaces = np.vstack(planes)
        norms = np.linalg.norm(halfspaces[:, :3], axis=1)
        interior = _interior_point(halfspaces / norms[:, None])
        if interior is None:
            continue
        out.append(HalfspaceIntersection(halfspaces, interior).intersections)
    return out


def _interior_point(halfspaces: np.ndarray) -> np.ndarray | None:
    """The centre of the largest ball inside {x : A x + b <= 0} (a small LP), or None when it is thinner than 0.1 mm."""
    from scipy.optimize import linprog

    A, b = halfspaces[:, :3], halfspaces[:, 3]
    res = linprog([0, 0, 0, -1], A_ub=np.c_[A, np.ones(len(A))], b_ub=-b, bounds=[(None, None)] * 3 + [(0, None)])
    if not res.success or res.x[3] < 1e-4:
        return None
    return res.x[:3]


def cover_hull(points: np.ndarray, settings: FitSettings = FitSettings()) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres (k, 3), radii (k,)) whose union contains the convex hull of ``points``."""
    hull = ConvexHull(points)
    rng = np.random.default_rng(settings.seed)
    lo, hi = points.min(axis=0), points.max(axis=0)
    inside = np.zeros((0, 3))
    while len(inside) < settings.samples:
        draw = rng.uniform(lo, hi, (4 * settings.samples, 3))
        inside = np.vstack([inside, draw[_inside(hull, draw)]])
    inside = inside[:settings.samples]
    best = None
    for k in range(1, settings.max_per_link + 1):
        if k == 1:
            centres = inside.mean(axis=0, keepdims=True)
        else:
            centres, _ = kmeans2(inside, k, minit="++", seed=settings.seed, iter=30)
        spheres = [_enclosing_sphere(cell) for cell in _cells(hull, centres)]
        c = np.array([s[0] for s in spheres])
        r = np.array([s[1] for s in spheres])
        volume = float(np.sum(4.0 / 3.0 * math.pi * r ** 3))
        score = volume / hull.volume + r.max() / settings.max_radius
        if best is None or score < best[2]:
            best = (c, r, score)
        if volume <= settings.volume_ratio * hull.volume and r.max() <= settings.max_radius:
            break
    return best[0], best[1]


def _fibonacci(count: int) -> np.ndarray:
    i = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * i / count)
    azimuth = math.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)


def _gaps(chain, gripper, cloud: LinkCloud, centres: np.ndarray, radii: np.ndarray, settings: FitSettings) -> np.ndarray:
    """Largest distance (m) from each sphere's surface to the link's geometry (PyBullet's closest points of
    a point-sized probe), the worst over ``settings.openings`` gripper positions from open to closed."""
    robot = _Robot(chain, gripper)
    try:
        p = robot.p
        probe = p.createMultiBody(0, p.createCollisionShape(robot.pb.GEOM_SPHERE, radius=1e-5))
        directions = _fibonacci(settings.probe_points)
        gaps = np.zeros(len(radii))
        per_opening = []
        for s in (np.linspace(0.0, 1.0, settings.openings) if len(cloud.bodies) > 1 and gripper else [0.0]):
            robot.set_gripper(s)
            world_T_link = robot.link_frame(cloud.bodies[0])
            d = np.zeros((len(radii), len(directions)))
            for k, (c, r) in enumerate(zip(centres, radii)):
                for m, point in enumerate(_apply(world_T_link, c + r * directions)):
                    p.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1])
                    best = 1.0
                    for body in cloud.bodies:
                        for hit in p.getClosestPoints(probe, robot.body, 1.0, linkIndexB=body):
                            best = min(best, hit[8])
                    d[k, m] = max(best, 0.0)
            per_opening.append(d)
        gaps = np.max(per_opening, axis=0).max(axis=1)
        return gaps
    finally:
        robot.close()


def fit_spheres(chain, gripper: dict[str, tuple[float, float]], settings: FitSettings = FitSettings(),
                gaps: bool = True) -> list[tuple[str, np.ndarray, float, float]]:
    """Rows ``(link, centre, radius, gap)`` covering every moving link of ``chain`` (see the module docstring)."""
    rows = []
    for cloud in link_clouds(chain, gripper, settings):
        centres, radii = cover_hull(cloud.points, settings)
        pads = _gaps(chain, gripper, cloud, centres, radii, settings) if gaps else np.zeros(len(radii))
        rows += [(cloud.link, c, float(r), float(g)) for c, r, g in zip(centres, radii, pads)]
    return rows


def spheres_csv_text(name: str, rows: list[tuple[str, np.ndarray, float, float]]) -> str:
    """The sphere table (header link,x,y,z,r,pad; radii rounded up so rounded centres still cover; pads
    +0.5 mm for the probes' spacing and +0.2 mm for rounding, as modelgen's tables)."""
    rows = [(link, c, r, pad + 5e-4) for link, c, r, pad in rows]
    lines = [f"# collision spheres of {name}, fitted to its URDF's collision meshes by dbnimit.robots.meshfit",
             "# (docs/robots.md); centre (x, y, z) in the link frame, radius r, gap pad to the geometry, metres",
             f"# padding: {max(r[3] for r in rows) + 2e-4:.4f}",
             "link,x,y,z,r,pad"]
    lines += [f"{link},{c[0]:.4f},{c[1]:.4f},{c[2]:.4f},{math.ceil((r + 1e-4) * 1e4) / 1e4:.4f},{pad + 2e-4:.4f}"
              for link, c, r, pad in rows]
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
    rows = fit_spheres(chain, profile.gripper, settings)
    return atomic_write_bytes(DATA / f"{name}_spheres.csv", spheres_csv_text(name, rows).encode())


if __name__ == "__main__":
    for robot_name in sys.argv[1:] or ["panda", "xarm6"]:
        print(write_table(robot_name))
