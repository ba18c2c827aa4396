"""Random spheres near a free plan's path, drawn where the task can still be done (``bench inference --tasks``,
``bench robots``: the one-sphere and two-spheres variants).

Each sphere: a slice k uniform among the *free* slices of the middle 60 % of the horizon (0.2 (L − 1) … 0.8 (L − 1));
a direction uniform on the circle perpendicular to the effector path's tangent there (central difference), flipped
to point upwards when it points down (sideways or up); centre = the plan's effector at k + an offset of 1–4 cm
along it; radius 3–5 cm (both uniform), so the free path runs through or within a centimetre of the sphere. When
MAX_DRAWS draws at 1–4 cm are all rejected, the offset is drawn at 4–7 cm, then 7–10 cm (SPHERE_RINGS): pouring's
way from the grasp to the pour is short, and the hand at both covers it. When no ring of the middle of the horizon
has room, the same rings are tried over every free slice of the horizon (SPHERE_WINDOWS: the way from the start to
the first grasp and back home are paths too). When a later sphere of a set finds no room (the earlier ones took
it), the set is drawn again from its first sphere (SET_RESTARTS times).

A draw is rejected and drawn again (at most MAX_DRAWS times per ring, then a SceneError) when the sphere would

- come within OBJECT_CLEARANCE (2 cm) of the room the task needs (:func:`keep_out`: the scene check's
  :func:`dbnimit.checks.task_rooms`, so a drawn scene is never refused: pick-and-place: the object's box where it
  stands and where it is to be put on the target, pouring: the bottle's, each grown by 2 cm on its sides and 10 cm
  over its top) or of a fixed body (the glass; the whiteboard's four corners, its targets);
- come within the task's obstacle margin of the robot's collision spheres at its start configuration (closer than
  that the start prior fights the hinge; inside, ``reproduce`` refuses the start);
- come within the task's obstacle margin (at least OBJECT_CLEARANCE) of the robot's collision spheres (and the
  carried object's) at every grasp and release switch and at every slice the free plan pours (a task whose success
  asks the carried object to tilt over a body, ``tilted_over``: tilted past the angle it asks): the task sets the
  hand's pose there, and a 6-DoF arm has no other shape for it (pouring beside a sphere in Zora's forearm failed);
  or of the tool point and the carried object's box at any *work slice* of the free plan
  (:func:`work_slices`): the approach to every grasp and release switch of the learned grasp and the way out of it
  (the contiguous slices around the switch with the tool within APPROACH_REACH = 10 cm of where it is at the switch:
  the demonstrators come down and leave over 10 cm), and every slice the free plan tilts the carried object past
  half that angle (tilting in, pouring, tilting back). The carried object rides on the tool from the grasp switch
  with the transform the free plan grasps it with.

- for a task whose success asks a surface wiped (``covers``: the whiteboard), leave the free plan less than the
  fraction it asks wiped at the slices where its arm keeps the obstacle margin from the spheres drawn so far
  (:func:`coverage_kept`).

So the free plan needs no change to grasp, to release or to pour, and keeps the wiping it needs: the obstacle
factor is idle there, and every scene has a clear grasp and a clear place; what the sphere asks of the plan is a
detour between them. Work
slices are not drawn from. Spheres may cut into the table or the whiteboard (the sponge cannot wipe under them:
the coverage rule above counts that) and may overlap each other.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

__all__ = ["SPHERE_RADIUS", "SPHERE_OFFSET", "SPHERE_WINDOW", "OBJECT_CLEARANCE", "APPROACH_REACH", "MAX_DRAWS",
           "SPHERE_RINGS", "SPHERE_WINDOWS", "SET_RESTARTS", "coverage_kept", "tilted_slices",
           "keep_out", "work_slices", "carried_boxes", "draw_spheres", "path_spheres"]

SPHERE_RADIUS = (0.03, 0.05)
SPHERE_OFFSET = (0.01, 0.04)
SPHERE_RINGS = (SPHERE_OFFSET, (0.04, 0.07), (0.07, 0.10))
"""m: the offset bands of a sphere's centre from the path, tried in order: the next one only when MAX_DRAWS draws in
one were all rejected (pouring: the hand at the grasp and at the pour covers the short way between them)."""
SPHERE_WINDOW = (0.2, 0.8)
SPHERE_WINDOWS = (SPHERE_WINDOW, (0.0, 1.0))
"""Fractions of the horizon a sphere's slice is drawn from, tried in order (each with every ring): the whole horizon
only when the middle has no room (pouring: its grasp and pour fill the middle; the way from the start is free)."""
OBJECT_CLEARANCE = 0.02
APPROACH_REACH = 0.10
"""m: how far from its position at a grasp or release switch the tool's approach and retreat count as work."""
MAX_DRAWS = 500
SET_RESTARTS = 5
"""How often a set of spheres is drawn again from its first when a later one finds no room (the earlier ones took it)."""


def keep_out(context) -> list:
    """The bodies a drawn sphere must keep ``OBJECT_CLEARANCE`` from (Box / Sphere obstacles of the geometry code):
    the room the task needs (:func:`dbnimit.checks.task_rooms`: pick-and-place: the object where it stands and where
    it is to be put on the target; pouring: the bottle; each with 2 cm beside and 10 cm over it), the glass's box;
    the whiteboard's corners."""
    from scipy.spatial.transform import Rotation

    from dbnimit.checks import task_rooms
    from dbnimit.bench._shipped import CORNERS, GLASS_HALF
    from dbnimit.scene import Box, Sphere

    if context.task == "whiteboard":
        objects = context.scene_objects()
        return [Sphere(center=objects[c]["position"], radius=1e-3) for c in CORNERS]
    rooms = [Box(center=centre, half_extents=half, orientation=Rotation.from_matrix(R).as_quat())
             for _, centre, R, half, _, _ in task_rooms(context)]
    if context.task == "pouring":
        rooms.append(Box(center=context.position("glass"), half_extents=GLASS_HALF))
    return rooms


def _switches(grasp: np.ndarray | None) -> list[tuple[int, bool]]:
    from dbnimit.execution.execute import grasp_switches

    return grasp_switches(grasp)


def _success_predicates(context, name: str) -> list[dict]:
    from dbnimit.predicates import named

    spec = context.spec
    return named(spec.success.tree, name) if spec is not None and spec.success is not None else []


def carried_boxes(context, tool_p: np.ndarray, tool_R: np.ndarray, grasp: np.ndarray | None) -> list:
    """Per slice (L,) the carried object's box (a Box) while the learned grasp holds it, else None: the graspable
    body nearest the tool at each closing switch, riding on the tool with the transform it is grasped with there."""
    from scipy.spatial.transform import Rotation

    from dbnimit.execution.contexts import body_pose
    from dbnimit.scene import Box

    L = len(tool_p)
    out: list = [None] * L
    bodies = [n for n, b in (context.spec.bodies.items() if context.spec is not None else ()) if b.graspable]
    switches = _switches(grasp)
    for i, (g, closes) in enumerate(switches):
        if not closes or not bodies:
            continue
        end = next((s for s, c in switches[i + 1:] if not c), L)
        poses = {n: body_pose(context, n) for n in bodies}
        name = min(bodies, key=lambda n: float(np.linalg.norm(poses[n][0] - tool_p[g])))
        centre, quat = poses[name]
        R_obj = Rotation.from_quat(quat).as_matrix()
        local_c, local_R = tool_R[g].T @ (centre - tool_p[g]), tool_R[g].T @ R_obj
        half = context.size(name) / 2
        for j in range(g, end):
            R = tool_R[j] @ local_R
            out[j] = Box(center=tool_p[j] + tool_R[j] @ local_c, half_extents=half,
                         orientation=Rotation.from_matrix(R).as_quat())
    return out


def work_slices(context, tool_p: np.ndarray, tool_R: np.ndarray, grasp: np.ndarray | None) -> np.ndarray:
    """(L,) bool: the slices of a plan (tool positions (L, 3), rotations (L, 3, 3)) the task needs as they are
    (module docstring): around each grasp switch and, with ``tilted_over``, where the carried object tilts over."""
    L = len(tool_p)
    work = np.zeros(L, bool)
    for s, _ in _switches(grasp):
        near = np.linalg.norm(tool_p - tool_p[s], axis=1) <= APPROACH_REACH
        lo = s
        while lo > 0 and near[lo - 1]:
            lo -= 1
        hi = s
        while hi < L - 1 and near[hi + 1]:
            hi += 1
        work[lo:hi + 1] = True
    return work | tilted_slices(context, tool_p, tool_R, grasp, 0.5)   # tilting in, pouring, tilting back


def tilted_slices(context, tool_p: np.ndarray, tool_R: np.ndarray, grasp: np.ndarray | None,
                  fraction: float = 1.0) -> np.ndarray:
    """(L,) bool: the slices where the carried object tilts past ``fraction`` of the angle a ``tilted_over``
    predicate of the task's success asks (all False for a task without one)."""
    from scipy.spatial.transform import Rotation

    out = np.zeros(len(tool_p), bool)
    tilts = _success_predicates(context, "tilted_over")
    if not tilts:
        return out
    for j, box in enumerate(carried_boxes(context, tool_p, tool_R, grasp)):
        if box is not None:
            up = Rotation.from_quat(box.orientation).as_matrix()[:, 2]
            tilt = float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))
            out[j] = any(tilt >= fraction * p["min_tilt_deg"] for p in tilts)
    return out


def draw_spheres(effector: np.ndarray, bodies: list, start_centers: np.ndarray, start_radii: np.ndarray,
                 start_margin: float, count: int, rng: np.random.Generator, work: np.ndarray | None = None,
                 work_centers: np.ndarray | None = None, work_radii: np.ndarray | None = None,
                 work_bodies: list = (), work_margin: float = OBJECT_CLEARANCE,
                 accept: Callable[[list], bool] | None = None) -> list:
    """``count`` spheres near the effector path (L, 3), drawn as the module docstring says: clear of ``bodies``
    by OBJECT_CLEARANCE, of the start's spheres by ``start_margin``, of the work slices' robot spheres
    (``work_centers`` (W, 3), ``work_radii`` (W,)) and carried boxes (``work_bodies``) by ``work_margin``, never
    at a slice ``work`` (L,) marks, and (``accept``) keeping what the task needs with the spheres drawn so far. When a
    later sphere finds no room in MAX_DRAWS draws in every ring, the set is drawn again from its first (SET_RESTARTS
    times); then a SceneError."""
    from dbnimit.errors import SceneError
    from dbnimit.geometry import distances
    from dbnimit.scene import Sphere

    effector = np.asarray(effector, float)
    L = effector.shape[0]
    windows = []
    for first, last in SPHERE_WINDOWS:
        lo, hi = int(np.ceil(first * (L - 1))), int(np.floor(last * (L - 1)))
        slices = np.arange(lo, hi + 1)
        if work is not None:
            slices = slices[~np.asarray(work, bool)[slices]]
        if slices.size:
            windows.append(slices)
    if not windows:
        raise SceneError("draw_spheres: no free slice in the horizon (the task's work covers it)")
    start_centers = np.asarray(start_centers, float).reshape(-1, 3)
    start_radii = np.asarray(start_radii, float).reshape(-1)
    work_centers = np.zeros((0, 3)) if work_centers is None else np.asarray(work_centers, float).reshape(-1, 3)
    work_radii = np.zeros(0) if work_radii is None else np.asarray(work_radii, float).reshape(-1)
    carried = _box_arrays(list(work_bodies))

    def one(drawn: list, slices: np.ndarray):
        for ring in SPHERE_RINGS:
            for _ in range(MAX_DRAWS):
                k = int(slices[rng.integers(len(slices))])
                tangent = effector[min(k + 1, L - 1)] - effector[max(k - 1, 0)]
                norm = np.linalg.norm(tangent)
                tangent = tangent / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
                direction = rng.normal(size=3)
                direction -= direction.dot(tangent) * tangent
                direction /= max(np.linalg.norm(direction), 1e-12)
                if direction[2] < 0:
                    direction = -direction
                center = effector[k] + rng.uniform(*ring) * direction
                radius = float(rng.uniform(*SPHERE_RADIUS))
                near_body = bool(bodies) and \
                    float(np.min(distances(bodies, center[None, :])[0])) < radius + OBJECT_CLEARANCE
                if not near_body and _sphere_gap(center, start_centers, start_radii) - radius >= start_margin \
                        and _sphere_gap(center, work_centers, work_radii) - radius >= work_margin \
                        and _box_gap(center, carried) - radius >= work_margin \
                        and (accept is None or accept(drawn + [Sphere(center=center, radius=radius)])):
                    return Sphere(center=center, radius=radius)
        return None

    for slices in windows:         # the whole horizon only when no set fits in the middle
        for attempt in range(1, SET_RESTARTS + 1):
            out: list = []
            while len(out) < count:
                sphere = one(out, slices)
                if sphere is None:
                    break
                out.append(sphere)
            if len(out) == count:
                return out
            if not out:      # not even the first sphere fits: drawing the set again cannot help
                break
    raise SceneError(f"draw_spheres: no sphere clear of the objects, the start and the task's work in "
                     f"{MAX_DRAWS} draws at each of {len(SPHERE_RINGS)} offsets up to "
                     f"{SPHERE_RINGS[-1][1] * 100:.0f} cm from the path, anywhere along it"
                     + (f" (sphere {len(out) + 1} of {count}, the set drawn {attempt} time(s))" if count > 1 else ""))


def _box_arrays(boxes: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (B, 3), rotations (B, 3, 3) and half extents (B, 3) of Box obstacles (for a vectorised gap)."""
    from scipy.spatial.transform import Rotation

    if not boxes:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    return (np.array([b.center for b in boxes], float), Rotation.from_quat([b.orientation for b in boxes]).as_matrix(),
            np.array([b.half_extents for b in boxes], float))


def _box_gap(center: np.ndarray, boxes: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
    """Smallest distance (m, 0 inside) of a point to the boxes (inf without boxes)."""
    centres, R, half = boxes
    if not len(centres):
        return float("inf")
    local = np.einsum("bji,bj->bi", R, center - centres)
    return float(np.min(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1)))


def _sphere_gap(center: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> float:
    """Smallest surface distance (m) of a point to the spheres (inf without spheres)."""
    if not len(centers):
        return float("inf")
    return float(np.min(np.linalg.norm(centers - center, axis=1) - radii))


def path_spheres(problem, context, plan, count: int, grasp: np.ndarray | None = None) -> list:
    """``count`` spheres on the free ``plan``'s path in ``context`` (``problem``: its free problem, for the robot's
    collision spheres and the obstacle margin; ``grasp``: the learned grasp, default ``plan.extras["grasp"]``),
    seeded by the context's seed and ``count``."""
    if grasp is None:
        grasp = plan.extras.get("grasp")
    start = problem.start_q if problem.start_q is not None else problem.default_start
    kin = problem.kin
    radii_all = np.asarray(kin.sphere_radii, float)

    def acting(k: int) -> np.ndarray:          # the spheres that act at slice k (gripper state, carried object)
        mask = problem.active_spheres([k]) if hasattr(problem, "active_spheres") else None
        return np.ones(len(radii_all), bool) if mask is None else np.asarray(mask[0], bool)

    first = acting(0)
    centers = kin.centers(np.asarray(start, float)[None, :])[0][first]
    q = np.asarray(plan.q, float)
    state = kin.evaluate(q)
    work = work_slices(context, state.p, state.R, grasp)
    carried = carried_boxes(context, state.p, state.R, grasp)
    margin = float(problem.settings.obstacle_margin)
    arm_c, arm_r = [np.zeros((0, 3))], [np.zeros(0)]
    pour = np.flatnonzero(tilted_slices(context, state.p, state.R, grasp)).tolist()
    for g in sorted({g for g, _ in _switches(grasp)} | set(pour)):
        on = acting(g)                          # the arm (and what it holds) at every grasp and release and while
        arm_c.append(kin.centers(q[g][None, :])[0][on])   # it pours: the task sets the hand's pose there, and a
        arm_r.append(radii_all[on])                        # 6-DoF arm has no other shape for it
    work_centers = np.vstack(arm_c + [state.p[work]])
    work_radii = np.concatenate(arm_r + [np.zeros(int(work.sum()))])
    rng = np.random.default_rng([int(context.seed or 0), count])
    covers = _success_predicates(context, "covers")
    accept = None
    if covers and context.forbidden is None:
        active = np.array([acting(k) for k in range(len(q))])
        accept = coverage_kept(context, covers[0], state.p, kin.centers(q), radii_all, active, margin)
    return draw_spheres(state.p, keep_out(context), centers, radii_all[first], margin, count, rng, work=work,
                        work_centers=work_centers, work_radii=work_radii,
                        work_bodies=[b for b, w in zip(carried, work) if w and b is not None], accept=accept)


def coverage_kept(context, p: dict, tool_p: np.ndarray, centers: np.ndarray, radii: np.ndarray, active: np.ndarray,
                  margin: float) -> Callable[[list], bool]:
    """For a task whose success asks a surface wiped (``covers`` with parameters ``p``): whether the free plan (tool
    points (L, 3), the robot's sphere centres (L, S, 3), radii (S,), acting (L, S)) still wipes the fraction the task
    asks at the slices where its arm keeps ``margin`` from the spheres: so a plan that only lifts the sponge off
    where the spheres are still does the task (the sponge cannot wipe under a sphere that cuts into the board)."""
    from dbnimit.predicates.covers import surface_sweep

    footprint = context.spec.tool.footprint

    def kept(spheres: list) -> bool:
        gap = np.full(len(tool_p), np.inf)
        for s in spheres:
            d = np.linalg.norm(centers - s.center, axis=2) - radii[None, :] - s.radius
            gap = np.minimum(gap, np.where(active, d, np.inf).min(axis=1))
        grid, _ = surface_sweep(context, p, tool_p, footprint, keep=gap >= margin)
        return float(grid.mean()) >= p["fraction"]

    return kept
