"""Robot profiles (dbnimit.robots.profile): the mounted URDF, the tool frame and the mesh-fitted collision
spheres of panda and xarm6 against PyBullet's closest points; profile errors name file and key."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit.errors import RobotModelError
from dbnimit.robots.profile import load_profile, profile_from_dict

FITTED = ["panda", "xarm6"]


def _box_signed_distance(points, center, half, R):
    local = (points - center) @ R
    d = np.abs(local) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(np.max(d, axis=-1), 0.0)


@pytest.mark.parametrize("name", FITTED)
def test_tool_frame_and_mount_match_pybullet(client, name, profiled_body):
    """The chain's tip is the profile's tool link as PyBullet places it; the mount stands where the profile says."""
    robot = profiled_body(client, name)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
        robot.set(q, 0.0)
        assert_allclose(robot.chain.fk(q), robot.link_pose("tool"), atol=2e-6)
    root = robot.chain.link_names[1]
    assert_allclose(robot.chain.fk(np.zeros(robot.chain.n), all_links=True)[1][:3, 3], robot.profile.mount_xyz, atol=1e-12)
    assert root in robot.link_index
    # the tool frame follows Zora's gripper_tcp: z is the approach axis (from the flange towards the fingertips)
    zero = robot.chain.fk(np.zeros(robot.chain.n), all_links=True)
    flange = zero[robot.chain.link_names.index(robot.profile.flange)]
    tool = zero[-1]
    assert np.dot(tool[:3, 3] - flange[:3, 3], tool[:3, 2]) == pytest.approx(robot.profile.tool_xyz[2], abs=1e-9)


@pytest.mark.parametrize("name", FITTED)
def test_fitted_spheres_bound_pybullet_distance(client, name, profiled_body):
    """Over random configurations, gripper openings and sphere/box obstacles: the spheres' distance is never
    more than PyBullet's (no inward overshoot: the spheres cover the links) and PyBullet's is never more than
    the spheres' plus their measured gap (pad)."""
    robot = profiled_body(client, name)
    chain = robot.chain
    spheres = chain.collision_spheres
    assert len(spheres) >= 10 and set(spheres.links) <= set(chain.link_names)
    covered = sorted(set(spheres.links))
    # the gripper's links hang off the flange: they are covered by the flange's spheres
    links = [robot.link_index[l] for l in covered] + [robot.joint_index[j] for j in robot.profile.gripper]
    rng = np.random.default_rng(7)
    overshoot, gap_excess, checked, collided = -np.inf, -np.inf, 0, 0
    for trial in range(150):
        q = rng.uniform(chain.lower, chain.upper)
        robot.set(q, rng.uniform())
        centres = chain.sphere_centers(q)
        near = centres[rng.integers(len(centres))] + rng.normal(scale=0.1, size=3)
        if trial % 2 == 0:
            r_obs = rng.uniform(0.02, 0.08)
            shape = p.createCollisionShape(p.GEOM_SPHERE, radius=r_obs, physicsClientId=client)
            orn = np.array([0, 0, 0, 1.0])
            per_sphere = np.linalg.norm(centres - near, axis=1) - chain.sphere_radii - r_obs
        else:
            half = rng.uniform(0.02, 0.08, size=3)
            orn = Rotation.random(random_state=trial).as_quat()
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half), physicsClientId=client)
            per_sphere = _box_signed_distance(centres, near, half, Rotation.from_quat(orn).as_matrix()) - chain.sphere_radii
        obstacle = p.createMultiBody(0, shape, basePosition=list(near), baseOrientation=list(orn), physicsClientId=client)
        points = [pt for link in links for pt in
                  p.getClosestPoints(robot.body, obstacle, 2.0, linkIndexA=link, physicsClientId=client)]
        p.removeBody(obstacle, physicsClientId=client)
        true = min(pt[8] for pt in points)
        if true <= 0:
            collided += 1
            assert per_sphere.min() <= 1e-4      # every collision of the geometry is a sphere collision
            continue
        checked += 1
        overshoot = max(overshoot, per_sphere.min() - true)
        gap_excess = max(gap_excess, true - np.min(per_sphere + spheres.paddings))
    assert checked >= 60 and collided >= 5
    assert overshoot <= 1e-4, f"spheres farther than the geometry by {overshoot:.4f} m"
    assert gap_excess <= 1e-4, f"geometry farther than spheres + pad by {gap_excess:.4f} m"


def test_profile_errors_name_file_and_key():
    good = {"format_version": 1, "name": "x", "urdf": {"data": "zora.urdf"}, "flange": "gripper_tcp", "home_seed": [0.0] * 6}
    profile_from_dict(good, "x.yaml")
    with pytest.raises(RobotModelError, match=r"x\.yaml: home_seed: expected a value"):
        profile_from_dict({k: v for k, v in good.items() if k != "home_seed"}, "x.yaml")
    with pytest.raises(RobotModelError, match=r"x\.yaml: urdf\.data: expected an existing URDF file"):
        profile_from_dict({**good, "urdf": {"data": "nope.urdf"}}, "x.yaml")
    with pytest.raises(RobotModelError, match=r"x\.yaml: mount\.pedestal: expected"):
        profile_from_dict({**good, "mount": {"xyz": [0, 0, 1], "pedestal": [0.2, -1]}}, "x.yaml")
    with pytest.raises(RobotModelError, match=r"x\.yaml: colour: expected one of the profile keys"):
        profile_from_dict({**good, "colour": "red"}, "x.yaml")
    with pytest.raises(RobotModelError, match=r"x\.yaml: gripper\.f: expected 2 numbers"):
        profile_from_dict({**good, "gripper": {"f": "open"}}, "x.yaml")
    with pytest.raises(RobotModelError, match="unknown robot profile 'r2d2'"):
        load_profile("r2d2")
    bad_flange = profile_from_dict({**good, "flange": "hand", "tool": {"xyz": [0, 0, 0.1]}}, "x.yaml")
    with pytest.raises(RobotModelError, match=r"x\.yaml: flange: expected a link of zora\.urdf"):
        bad_flange.urdf_path()


@pytest.mark.slow
def test_cover_hull_contains_the_hull_of_an_l_shaped_cloud():
    """Points drawn anywhere in the convex hull (vertices included) lie in some sphere; more than one sphere
    is used for a long shape and none is larger than the hull's own circumsphere."""
    from scipy.spatial import ConvexHull

    from dbnimit.robots.meshfit import FitSettings, cover_hull

    rng = np.random.default_rng(3)
    arm = rng.uniform([0, 0, 0], [0.3, 0.05, 0.05], (200, 3))
    foot = rng.uniform([0, 0, 0], [0.05, 0.05, 0.2], (200, 3))
    cloud = np.vstack([arm, foot])
    centres, radii = cover_hull(cloud, FitSettings(samples=2000))
    hull = ConvexHull(cloud)
    draw = rng.uniform(cloud.min(axis=0), cloud.max(axis=0), (20000, 3))
    inside = draw[np.all(draw @ hull.equations[:, :3].T + hull.equations[:, 3] <= 0, axis=1)]
    points = np.vstack([inside, cloud[hull.vertices]])
    distance = np.linalg.norm(points[:, None] - centres[None], axis=-1) - radii
    assert np.all(distance.min(axis=1) <= 0.0)
    assert len(radii) >= 3
    assert radii.max() < 0.5 * np.linalg.norm(np.ptp(cloud, axis=0))
