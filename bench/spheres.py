"""``dbnimit bench spheres``: how closely each robot's collision spheres bound PyBullet's distance.

For random configurations (joints uniform in their range) in each gripper state of the sphere model
(``open``: the gripper open, the ``any`` and ``open`` spheres; ``closed``: the gripper at a random opening
from open to closed and the model built for that opening, the ``any`` spheres and the finger spheres moved to
it, as the planner uses it while an object is held (:mod:`dbnimit.robots.opening`); ``sweep``: the gripper at a
random opening, the ``any`` and the table's ``closed`` spheres, which cover the fingers over their whole travel,
the model where no opening is known) a sphere or box obstacle is placed near a random sphere of that state; PyBullet's ``getClosestPoints`` between the robot's covered links (and the gripper
links they carry) and the obstacle is the truth d, the spheres' distance d_s = min over the state's spheres.
Reported over the configurations where the obstacle does not touch the geometry: the largest inward
overshoot max(d_s − d) (≤ 0: the spheres cover the links), the outward gap d − d_s (median, 95th
percentile, max) and the largest excess over the table's per-sphere pad max(d − min_s(d_s + pad_s)).
"""

from __future__ import annotations

import argparse

import numpy as np

NAME = "spheres"
HELP = "Collision spheres against PyBullet's closest points: inward overshoot and outward gap per robot."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robots", default="zora,panda,xarm6", help="comma-separated robots (default: %(default)s)")
    parser.add_argument("--trials", type=int, default=2000, help="random configurations per robot (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--states", default="open,closed,sweep", help="comma-separated gripper states of the model "
                        "(default: %(default)s; the module docstring)")


def measure(name: str, trials: int, seed: int = 0, state: str = "open") -> dict:
    """The bounds of robot ``name``'s spheres in gripper ``state`` over ``trials`` random configurations (the module
    docstring)."""
    import pybullet as p
    from scipy.spatial.transform import Rotation

    from dbnimit import robots
    from dbnimit.robots.opening import at_fraction
    from dbnimit.robots.profile import gripper_of

    if state not in ("open", "closed", "sweep"):
        raise ValueError(f"gripper state {state!r}: expected open, closed or sweep")
    table = robots.load(name)
    table_state = "closed" if state == "sweep" else "open"
    keep = np.flatnonzero(table.collision_spheres.in_state(table_state))
    gripper, _ = gripper_of(name, table.urdf_path)
    gripper = gripper or {}
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(table.urdf_path), useFixedBase=True, physicsClientId=cid)
        infos = [p.getJointInfo(body, j, physicsClientId=cid) for j in range(p.getNumJoints(body, physicsClientId=cid))]
        link_index = {i[12].decode(): i[0] for i in infos}
        joint_index = {i[1].decode(): i[0] for i in infos}
        links = [link_index[l] for l in sorted(set(table.collision_spheres.links))] + [joint_index[j] for j in gripper]
        rng = np.random.default_rng(seed)
        chain = table.with_spheres(table.collision_spheres.subset(list(keep)))
        over, gaps, excess, counts = [], [], [], []
        for trial in range(trials):
            q = rng.uniform(chain.lower, chain.upper)
            for j, v in zip(chain.joint_names, q):
                p.resetJointState(body, joint_index[j], float(v), physicsClientId=cid)
            s = 0.0 if state == "open" else rng.uniform()
            if state == "closed":     # the model built for this opening: the any spheres and the fingers moved to s
                chain = table.with_spheres(at_fraction(table, s).for_gripper("closed"))
            radii, pads = chain.sphere_radii, chain.collision_spheres.paddings
            counts.append(len(radii))
            for j, (opened, closed) in gripper.items():
                p.resetJointState(body, joint_index[j], opened + s * (closed - opened), physicsClientId=cid)
            centres = chain.sphere_centers(q)
            near = centres[rng.integers(len(centres))] + rng.normal(scale=0.1, size=3)
            if trial % 2 == 0:
                r_obs = rng.uniform(0.02, 0.08)
                shape = p.createCollisionShape(p.GEOM_SPHERE, radius=r_obs, physicsClientId=cid)
                orn = [0.0, 0.0, 0.0, 1.0]
                d_s = np.linalg.norm(centres - near, axis=1) - radii - r_obs
            else:
                half = rng.uniform(0.02, 0.08, size=3)
                rot = Rotation.random(random_state=trial)
                orn = list(rot.as_quat())
                shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half), physicsClientId=cid)
                local = (centres - near) @ rot.as_matrix()
                dd = np.abs(local) - half
                d_s = np.linalg.norm(np.maximum(dd, 0.0), axis=-1) + np.minimum(dd.max(axis=-1), 0.0) - radii
            obstacle = p.createMultiBody(0, shape, basePosition=list(near), baseOrientation=orn, physicsClientId=cid)
            true = min(pt[8] for link in links for pt in
                       p.getClosestPoints(body, obstacle, 2.0, linkIndexA=link, physicsClientId=cid))
            p.removeBody(obstacle, physicsClientId=cid)
            if true <= 0:
                continue
            over.append(d_s.min() - true)
            gaps.append(true - d_s.min())
            excess.append(true - np.min(d_s + pads))
    finally:
        p.disconnect(cid)
    gaps = np.array(gaps)
    return {"spheres": int(np.median(counts)), "total": len(table.sphere_radii), "checked": len(gaps), "overshoot_max": float(np.max(over)),
            "gap_median": float(np.median(gaps)), "gap_p95": float(np.percentile(gaps, 95)), "gap_max": float(gaps.max()),
            "pad_excess_max": float(np.max(excess)), "padding": float(table.collision_spheres.padding)}


def run(args: argparse.Namespace) -> int:
    lines = ["| robot | gripper | spheres (state / table) | configurations (no contact) | inward overshoot max (mm) | "
             "outward gap median / p95 / max (mm) | padding (mm) | excess over pad max (mm) |", "|---|---|---|---|---|---|---|---|"]
    for name in [r.strip() for r in args.robots.split(",") if r.strip()]:
        for state in [s.strip() for s in args.states.split(",") if s.strip()]:
            m = measure(name, args.trials, args.seed, state)
            lines.append(f"| {name} | {state} | {m['spheres']} / {m['total']} | {m['checked']} | "
                         f"{1e3 * m['overshoot_max']:.2f} | "
                         f"{1e3 * m['gap_median']:.1f} / {1e3 * m['gap_p95']:.1f} / {1e3 * m['gap_max']:.1f} | "
                         f"{1e3 * m['padding']:.1f} | {1e3 * m['pad_excess_max']:.2f} |")
            print(lines[-1], flush=True)
    print("\n".join(lines))
    return 0
