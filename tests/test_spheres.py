"""The fitted collision spheres of zora, panda and xarm6 (dbnimit.robots.meshfit, data/*_spheres.csv): they cover
the geometry PyBullet collides with in both gripper states, and the open gripper's gap is free."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

import dbnimit.robots as robots
from dbnimit.errors import RobotModelError
from dbnimit.robots.profile import load_profile
from dbnimit.robots.spheres import gripper_masks, load_spheres_csv

FITTED = ["zora", "panda", "xarm6"]


def _surface_hits(robot, links: list[int], rng: np.random.Generator, rays: int) -> np.ndarray:
    """Points on PyBullet's collision geometry of ``links``: the first hits of rays cast from 0.4 m outside each
    link's bounding box towards random points inside it (PyBullet's own ray test, independent of the fit)."""
    cid, hits = robot.cid, []
    for link in links:
        lo, hi = (np.array(v) for v in p.getAABB(robot.body, link, physicsClientId=cid))
        targets = rng.uniform(lo, hi, (rays, 3))
        direction = rng.normal(size=(rays, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        origins = targets + (0.4 + np.linalg.norm(hi - lo)) * direction
        for hit in p.rayTestBatch(origins.tolist(), targets.tolist(), physicsClientId=cid):
            if hit[0] == robot.body and hit[1] in links:
                hits.append(hit[3])
    return np.array(hits).reshape(-1, 3)


@pytest.mark.parametrize("name", FITTED)
def test_fitted_spheres_cover_the_collision_geometry(client, name, profiled_body):
    """Surface points of the collision geometry (PyBullet ray hits) at random configurations lie inside the union
    of the gripper state's spheres within 1 mm: open gripper with the any + open spheres, the gripper at a random
    opening with the any + closed spheres."""
    robot = profiled_body(client, name)
    chain, spheres = robot.chain, robot.chain.collision_spheres
    links = robot.covered_links()
    rng = np.random.default_rng(11)
    worst, count = -np.inf, 0
    for trial in range(6):
        state = ("open", "closed")[trial % 2]
        q = rng.uniform(np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi))
        robot.set(q, 0.0 if state == "open" else rng.uniform())
        keep = spheres.in_state(state)
        centres, radii = chain.sphere_centers(q)[keep], chain.sphere_radii[keep]
        points = _surface_hits(robot, links, rng, 150)
        outside = (np.linalg.norm(points[:, None] - centres[None], axis=-1) - radii).min(axis=1)
        worst, count = max(worst, float(outside.max())), count + len(points)
    assert count > 1000
    assert worst <= 1e-3, f"{name}: a surface point {1e3 * worst:.2f} mm outside every sphere"


@pytest.mark.parametrize("name", FITTED)
def test_open_gripper_keeps_the_gap_between_its_fingers(client, name, profiled_body):
    """The tool point (the grasped object's place, 2 cm short of the fingertips, between the fingers) is at least 1 cm
    outside every sphere of the open model, and inside the closed model (the fingers closing on an object sweep
    through it); the open fingers stand on both sides of it (PyBullet's finger links)."""
    robot = profiled_body(client, name)
    chain, spheres = robot.chain, robot.chain.collision_spheres
    q = np.clip(load_profile(name).home_seed["default"], chain.lower, chain.upper)
    robot.set(q, 0.0)
    contacts = list(robot.profile.contacts) or [p.getJointInfo(robot.body, robot.joint_index[j], physicsClientId=client)[12].decode()
                                                for j in robot.profile.gripper]
    fingers = [np.mean(p.getAABB(robot.body, robot.link_index[c], physicsClientId=client), axis=0) for c in contacts[:2]]
    tool = chain.fk(q)
    across = [float(np.dot(f - tool[:3, 3], tool[:3, 0])) for f in fingers]   # x: the closing direction
    assert min(across) < -0.02 and max(across) > 0.02                           # a finger on each side, apart
    middle = tool[:3, 3]
    clearance = np.linalg.norm(chain.sphere_centers(q) - middle, axis=1) - chain.sphere_radii
    assert clearance[spheres.in_state("open")].min() > 0.01
    assert clearance[spheres.in_state("closed")].min() < 0.0


def test_gripper_states_select_spheres_and_masks_follow_the_grasp():
    chain = robots.load("panda")
    spheres = chain.collision_spheres
    open_only, closed_only = robots.load("panda", gripper="open"), robots.load("panda", gripper="closed")
    assert len(open_only.sphere_radii) == spheres.in_state("open").sum() < len(spheres)
    assert set(open_only.collision_spheres.states) == {"any", "open"}
    assert set(closed_only.collision_spheres.states) == {"any", "closed"}
    masks = gripper_masks(spheres, [0.0, 0.2, 0.7, 1.0, 0.1])
    assert masks.shape == (5, len(spheres))
    assert np.array_equal(masks[0], spheres.in_state("open")) and np.array_equal(masks[2], spheres.in_state("closed"))
    assert gripper_masks(spheres, None).all()
    with pytest.raises(RobotModelError, match="gripper state 'half'"):
        spheres.in_state("half")


def test_state_column_read_and_checked(tmp_path):
    table = tmp_path / "s.csv"
    table.write_text("link,x,y,z,r,pad,state\nlink1,0,0,0.1,0.03,0.01,any\nlink6,0,0,0.05,0.02,0.01,open\n")
    spheres = load_spheres_csv(table)
    assert spheres.states == ("any", "open")
    table.write_text("link,x,y,z,r,pad,state\nlink1,0,0,0.1,0.03,0.01,ajar\n")
    with pytest.raises(RobotModelError, match=r"s\.csv: line 2: state 'ajar': expected one of"):
        load_spheres_csv(table)
