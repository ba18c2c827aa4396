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


# ----------------------------------------------------------------------------- the closed gripper at its opening
def _probe_distances(robot, links: list[int], points: np.ndarray) -> np.ndarray:
    """PyBullet's distance from each point (a 0.01 mm sphere probe) to the robot geometry of ``links``."""
    cid = robot.cid
    probe = p.createMultiBody(0, p.createCollisionShape(p.GEOM_SPHERE, radius=1e-5, physicsClientId=cid), physicsClientId=cid)
    out = []
    try:
        for point in points:
            p.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1], physicsClientId=cid)
            out.append(min(hit[8] for link in links
                           for hit in p.getClosestPoints(probe, robot.body, 1.0, linkIndexB=link, physicsClientId=cid)))
    finally:
        p.removeBody(probe, physicsClientId=cid)
    return np.array(out)


@pytest.mark.parametrize("name", FITTED)
def test_closed_model_at_an_opening_covers_the_fingers_there(client, name, profiled_body):
    """The model built for a gripper position (the any spheres and the finger spheres moved to it,
    dbnimit.robots.opening) contains PyBullet's surface ray hits at that position within 1 mm, at random
    configurations and openings."""
    from dbnimit.robots.opening import at_fraction

    robot = profiled_body(client, name)
    chain = robot.chain
    links = robot.covered_links()
    rng = np.random.default_rng(5)
    worst, count = -np.inf, 0
    for opening in (0.15, 0.5, 0.9):
        model = chain.with_spheres(at_fraction(chain, opening).for_gripper("closed"))
        q = rng.uniform(np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi))
        robot.set(q, opening)
        points = _surface_hits(robot, links, rng, 150)
        outside = (np.linalg.norm(points[:, None] - model.sphere_centers(q)[None], axis=-1) - model.sphere_radii).min(axis=1)
        worst, count = max(worst, float(outside.max())), count + len(points)
    assert count > 700
    assert worst <= 1e-3, f"{name}: a surface point {1e3 * worst:.2f} mm outside every sphere"


@pytest.mark.parametrize("name", ["panda", "xarm6"])
def test_closed_model_on_a_small_object_is_tighter_than_the_sweep(client, name, profiled_body):
    """Fingers on a 3 cm object: around the hand, the model for that opening never reports more clearance than PyBullet
    (≤ 1 mm), stays within 20 mm of it, and is tighter than the model of every opening (the sweep), which counts the
    space the open fingers left as solid."""
    from dbnimit.robots.opening import at_width, fraction_at_width

    robot = profiled_body(client, name)
    chain = robot.chain
    q = np.clip(load_profile(name).home_seed["default"], chain.lower, chain.upper)
    opening = fraction_at_width(chain.collision_spheres, 0.03)
    assert 0.3 < opening < 0.9
    robot.set(q, opening)
    hand = [robot.link_index[chain.collision_spheres.links[-1]]] + [robot.joint_index[j] for j in robot.profile.gripper]
    lo = np.min([p.getAABB(robot.body, link, physicsClientId=client)[0] for link in hand], axis=0) - 0.03
    hi = np.max([p.getAABB(robot.body, link, physicsClientId=client)[1] for link in hand], axis=0) + 0.03
    points = np.random.default_rng(2).uniform(lo, hi, (300, 3))
    truth = _probe_distances(robot, robot.covered_links(), points)
    points, truth = points[truth > 0], truth[truth > 0]
    gaps = {}
    for label, spheres in (("opening", at_width(chain, 0.03).for_gripper("closed")),
                           ("sweep", chain.collision_spheres.for_gripper("closed"))):
        model = chain.with_spheres(spheres)
        d = (np.linalg.norm(points[:, None] - model.sphere_centers(q)[None], axis=-1) - model.sphere_radii).min(axis=1)
        assert (d - truth).max() <= 1e-3, f"{label}: the spheres report {1e3 * (d - truth).max():.2f} mm too much clearance"
        gaps[label] = float((truth - d).max())
    assert len(points) > 100
    assert gaps["opening"] <= 0.02 and gaps["sweep"] > gaps["opening"] + 0.005, gaps


def test_finger_spheres_ride_on_the_tool_as_the_chain_places_them():
    """closed_tool_spheres (the fingers on a held object, in the tool frame, as the planner carries them) are the
    at_width model's finger spheres; an off-centre object widens the range the spheres cover."""
    from dbnimit.robots.opening import at_width, closed_tool_spheres, object_widths

    chain = robots.load("panda")
    q = np.clip(load_profile("panda").home_seed["default"], chain.lower, chain.upper)
    local, radii = closed_tool_spheres(chain, 0.04)
    model = chain.with_spheres(at_width(chain, 0.04))
    fingers = np.array([s == "closed" for s in model.collision_spheres.states])
    tool = chain.fk(q)
    np.testing.assert_allclose(local @ tool[:3, :3].T + tool[:3, 3], model.sphere_centers(q)[fingers], atol=1e-9)
    np.testing.assert_allclose(radii, model.sphere_radii[fingers])
    box = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * [0.02, 0.03, 0.05]
    assert object_widths(box) == pytest.approx((0.04, 0.04))
    assert object_widths(box + [0.01, 0, 0]) == pytest.approx((0.02, 0.06))
    _, wider = closed_tool_spheres(chain, 0.02, 0.06)
    assert np.all(wider > radii + 0.009)          # each finger anywhere from 1 to 3 cm off the centre: ±1 cm


def test_finger_column_and_widths_read_and_checked(tmp_path):
    table = tmp_path / "s.csv"
    table.write_text("# widths: 0.08 0.04 0.0\nlink,x,y,z,r,pad,state,finger\nhand,0,0,0.1,0.03,0.01,any,\n"
                     "hand,0.04,0,0.05,0.01,0.01,open,left\n")
    spheres = load_spheres_csv(table)
    assert spheres.fingers == ("", "left") and spheres.widths == (0.08, 0.04, 0.0)
    from dbnimit.robots.opening import fraction_at_width

    assert fraction_at_width(spheres, 0.06) == pytest.approx(0.25)
    assert fraction_at_width(spheres, 0.2) == 0.0 and fraction_at_width(spheres, -1.0) == 1.0
    table.write_text("# widths: 0.08 wide\nlink,x,y,z,r\nhand,0,0,0.1,0.03\n")
    with pytest.raises(RobotModelError, match=r"s\.csv: line 1: widths '0.08 wide': expected two or more"):
        load_spheres_csv(table)


def test_a_held_object_puts_the_fingers_where_they_rest_on_it():
    """While the planner carries a 4 cm box (dbnimit.inference.carried.with_carried), the table's finger sweep is off
    and the finger spheres at the box's width ride on the tool; before the grasp the open model acts."""
    from dbnimit.inference.carried import CarriedBody, covering_spheres, with_carried
    from dbnimit.inference.kinematics import ChainKinematics
    from dbnimit.inference.problem import make_problem
    from dbnimit.robots.opening import closed_tool_spheres

    panda = ChainKinematics(robots.load("panda"))
    spheres, S, L = panda.chain.collision_spheres, panda.robot_spheres, 8
    q = np.clip(load_profile("panda").home_seed["default"], panda.lower, panda.upper)
    tool = panda.evaluate(q[None])
    p_tool, R_tool = tool.p[0], tool.R[0]
    relations = [{"object": "object", "dims": "pose", "mean": np.zeros((L, 6)), "var": np.full((L, 6), 1e-6),
                  "obj_p": p_tool, "obj_R": R_tool, "rot_mean": np.tile([0, 0, 0, 1.0], (L, 1))}]
    grasp = np.r_[np.zeros(3), np.ones(5)]
    box = CarriedBody("object", ((np.zeros(3), np.array([0.02, 0.03, 0.03])),))   # 4 cm across the fingers
    problem = with_carried(make_problem(panda, np.linspace(0, 2, L), relations=relations, grasp=grasp), box)
    fingers, finger_radii = closed_tool_spheres(panda.chain, 0.04, 0.04)
    body = len(covering_spheres(box.boxes)[1])
    assert len(problem.kin.sphere_radii) == S + len(finger_radii) + body
    np.testing.assert_allclose(problem.kin.tool_local[:len(finger_radii)], fingers, atol=1e-9)
    active, sweep = problem.sphere_active, np.array([s == "closed" for s in spheres.states])
    assert np.array_equal(active[0, :S], spheres.in_state("open")) and not active[0, S:].any()
    assert active[5, S:].all() and not active[5, :S][sweep].any()
    assert np.array_equal(active[5, :S], np.array([s == "any" for s in spheres.states]))
