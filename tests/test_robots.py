"""dbnimit.robots: FK/Jacobians against PyBullet for all five robots, batching, limits, errors,
collision-sphere coverage against PyBullet's closest points, shipped files in sync."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

import dbnimit.robots as robots
from dbnimit.errors import RobotModelError
from dbnimit.robots import modelgen
from dbnimit.robots.urdf import origin_matrix

ROBOTS = ["zora", "hal", "panda", "iiwa", "xarm6"]


@pytest.fixture(scope="module")
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def _inertial_frames(urdf: Path) -> dict[str, np.ndarray]:
    """link_T_com of every link as the URDF writes it (identity when there is no <inertial>)."""
    frames = {}
    for link in ET.parse(urdf).getroot().findall("link"):
        origin = link.find("inertial/origin")
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()]) if origin is not None else np.zeros(3)
        rpy = np.array([float(v) for v in origin.get("rpy", "0 0 0").split()]) if origin is not None else np.zeros(3)
        frames[link.get("name")] = origin_matrix(xyz, rpy)
    return frames


class Loaded:
    """A chain and the same URDF loaded in PyBullet, with name -> index maps."""

    def __init__(self, cid: int, name: str):
        self.cid = cid
        self.chain = robots.load(name)
        self.body = p.loadURDF(str(self.chain.urdf_path), useFixedBase=True, physicsClientId=cid,
                               flags=p.URDF_USE_IMPLICIT_CYLINDER)
        infos = [p.getJointInfo(self.body, j, physicsClientId=cid) for j in range(p.getNumJoints(self.body, physicsClientId=cid))]
        self.link_index = {i[12].decode(): i[0] for i in infos}
        self.joint_index = {i[1].decode(): i[0] for i in infos}
        self.movable = [i[0] for i in infos if i[2] != p.JOINT_FIXED]
        self.inertial = _inertial_frames(self.chain.urdf_path)

    def set_q(self, q: np.ndarray, others: dict[str, float] | None = None) -> list[float]:
        """Set the chain joints (others at 0 unless given); return positions of all movable joints."""
        positions = {j: 0.0 for j in self.movable}
        for name, value in (others or {}).items():
            positions[self.joint_index[name]] = value
        for name, value in zip(self.chain.joint_names, q):
            positions[self.joint_index[name]] = float(value)
        for j, value in positions.items():
            p.resetJointState(self.body, j, value, physicsClientId=self.cid)
        return [positions[j] for j in self.movable]

    def world_T_com(self, link: str) -> np.ndarray:
        """PyBullet's (double precision) centre-of-mass frame of a link; the base's for the root."""
        if link in self.link_index:
            state = p.getLinkState(self.body, self.link_index[link], computeForwardKinematics=True, physicsClientId=self.cid)
            pos, orn = state[0], state[1]
        else:
            pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(orn).as_matrix()
        T[:3, 3] = pos
        return T


@pytest.fixture(scope="module")
def loaded(client):
    return {name: Loaded(client, name) for name in ROBOTS}


def random_q(chain, rng: np.random.Generator, count: int) -> np.ndarray:
    lower = np.where(np.isfinite(chain.lower), chain.lower, -math.pi)
    upper = np.where(np.isfinite(chain.upper), chain.upper, math.pi)
    return rng.uniform(lower, upper, size=(count, chain.n))


@pytest.mark.parametrize("name", ROBOTS)
def test_fk_of_every_link_matches_pybullet(loaded, name):
    # PyBullet's linkWorldPosition ([4]) is single precision; its COM frame ([0], [1]) is double,
    # so compare link frame @ URDF inertial origin with the COM frame.
    robot = loaded[name]
    chain = robot.chain
    qs = random_q(chain, np.random.default_rng(1), 4)
    batch = chain.fk(qs, all_links=True)
    assert batch.shape == (4, len(chain.link_names), 4, 4)
    for q, frames in zip(qs, batch):
        robot.set_q(q)
        for link, world_T_link in zip(chain.link_names, frames):
            assert_allclose(world_T_link @ robot.inertial[link], robot.world_T_com(link), atol=1e-9, err_msg=link)
        assert_allclose(chain.fk(q), frames[-1], atol=1e-14)


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_of_tip_and_mid_link_matches_pybullet(loaded, name):
    robot = loaded[name]
    chain = robot.chain
    mid = chain.link_names[len(chain.link_names) // 2]
    columns = [robot.movable.index(robot.joint_index[j]) for j in chain.joint_names]
    for q in random_q(chain, np.random.default_rng(2), 3):
        positions = robot.set_q(q)
        for link in (chain.tip_link, mid):
            if link not in robot.link_index:
                continue
            # calculateJacobian's localPosition is in the URDF link frame (measured: not the COM frame)
            lin, ang = p.calculateJacobian(robot.body, robot.link_index[link], [0.0, 0.0, 0.0], positions,
                                           [0.0] * len(positions), [0.0] * len(positions), physicsClientId=robot.cid)
            expected = np.vstack([np.array(lin)[:, columns], np.array(ang)[:, columns]])
            assert_allclose(chain.jacobian(q, link=link), expected, atol=1e-9, err_msg=link)


@pytest.mark.parametrize("name", ["zora", "hal", "panda"])
def test_batch_equals_loop_of_singles(name):
    chain = robots.load(name)
    qs = random_q(chain, np.random.default_rng(3), 7)
    mid = chain.link_names[4]
    assert_allclose(chain.fk(qs), np.stack([chain.fk(q) for q in qs]), atol=1e-14)
    assert_allclose(chain.jacobian(qs, link=mid), np.stack([chain.jacobian(q, link=mid) for q in qs]), atol=1e-14)
    assert_allclose(chain.sphere_centers(qs), np.stack([chain.sphere_centers(q) for q in qs]), atol=1e-14)
    assert_allclose(chain.sphere_jacobians(qs), np.stack([chain.sphere_jacobians(q) for q in qs]), atol=1e-14)
    assert chain.jacobian(qs).shape == (7, 6, chain.n)


def _numeric_jacobian(chain, q: np.ndarray, link: str, h: float = 1e-6) -> np.ndarray:
    """Central differences of fk: position rows, then the rotation vector of R(q+h) R(q-h)^T / 2h."""
    J = np.zeros((6, chain.n))
    frames = chain.link_names.index(link)
    for i in range(chain.n):
        dq = np.zeros(chain.n)
        dq[i] = h
        plus = chain.fk(q + dq, all_links=True)[frames]
        minus = chain.fk(q - dq, all_links=True)[frames]
        J[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
        J[3:, i] = Rotation.from_matrix(plus[:3, :3] @ minus[:3, :3].T).as_rotvec() / (2 * h)
    return J


@pytest.mark.parametrize("name", ["zora", "hal", "xarm6"])
def test_mid_chain_jacobian_matches_finite_differences(name):
    chain = robots.load(name)
    link = chain.link_names[len(chain.link_names) // 2]
    J = chain.jacobian(random_q(chain, np.random.default_rng(4), 1)[0], link=link)
    q = random_q(chain, np.random.default_rng(4), 1)[0]
    J = chain.jacobian(q, link=link)
    assert_allclose(J, _numeric_jacobian(chain, q, link), atol=1e-7)
    later = [i for i in range(chain.n) if not np.any(J[:, i])]
    assert later, "joints after the mid link must give zero columns"


def test_sphere_jacobians_match_finite_differences():
    chain = robots.load("zora")
    q = random_q(chain, np.random.default_rng(5), 1)[0]
    J = chain.sphere_jacobians(q)
    h = 1e-6
    numeric = np.stack([(chain.sphere_centers(q + h * e) - chain.sphere_centers(q - h * e)) / (2 * h) for e in np.eye(chain.n)], axis=-1)
    assert J.shape == (len(chain.sphere_radii), 3, chain.n)
    assert_allclose(J, numeric, atol=1e-7)


def test_prismatic_chain_matches_pybullet(client, tmp_path):
    """A URDF with a prismatic and a continuous joint and a rotated origin, built here. (The axis is
    a unit vector: URDF asks for one and we normalise, but PyBullet scales a prismatic joint's
    displacement by a non-unit axis.)"""
    urdf = tmp_path / "slider.urdf"
    urdf.write_text("""<robot name="slider">
  <link name="base"/><link name="carriage"/><link name="arm"/><link name="tool"/>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="0 0.6 0.8"/><limit lower="-0.5" upper="0.5" velocity="0.4"/></joint>
  <joint name="spin" type="continuous"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0 0.2" rpy="0 0.5 0"/></joint>
  <joint name="fix" type="fixed"><parent link="arm"/><child link="tool"/><origin xyz="0.3 0.1 0" rpy="0 0 0.7"/></joint>
</robot>""")
    chain = robots.load(urdf)
    assert chain.joint_types == ["prismatic", "revolute"]
    assert_allclose(chain.axes[0], [0, 0.6, 0.8])
    assert_allclose(chain.axes[1], [1, 0, 0])  # missing <axis> = (1, 0, 0)
    assert chain.lower[1] == -np.inf and chain.upper[1] == np.inf
    assert_allclose(chain.velocity_limits, [0.4, np.inf])
    body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
    q = np.array([0.37, -2.1])
    for j, v in enumerate(q):
        p.resetJointState(body, j, v, physicsClientId=client)
    state = p.getLinkState(body, 2, computeForwardKinematics=True, physicsClientId=client)
    assert_allclose(chain.fk(q)[:3, 3], state[0], atol=1e-9)  # no inertial: COM frame = link frame
    assert_allclose(chain.fk(q)[:3, :3], Rotation.from_quat(state[1]).as_matrix(), atol=1e-9)
    lin, ang = p.calculateJacobian(body, 2, [0, 0, 0], list(q), [0, 0], [0, 0], physicsClientId=client)
    assert_allclose(chain.jacobian(q), np.vstack([lin, ang]), atol=1e-9)
    assert_allclose(chain.jacobian(q), _numeric_jacobian(chain, q, "tool"), atol=1e-7)


def test_world_T_base_places_the_chain():
    chain = robots.load("zora")
    q = random_q(chain, np.random.default_rng(6), 1)[0]
    tip, J = chain.fk(q), chain.jacobian(q)
    place = origin_matrix(np.array([1.0, -0.5, 0.2]), np.array([0.1, 0.2, 1.0]))
    chain.world_T_base = place
    assert_allclose(chain.fk(q), place @ tip, atol=1e-12)
    R = place[:3, :3]
    assert_allclose(chain.jacobian(q), np.vstack([R @ J[:3], R @ J[3:]]), atol=1e-12)


def test_limits_and_structure_parsed():
    zora = robots.load("zora")
    assert zora.n == 6 and zora.tip_link == "gripper_tcp" and zora.base_link == "base_link"
    assert_allclose(zora.axes, [[0, 0, 1], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])  # §3.3.2
    assert_allclose(zora.upper - zora.lower, np.full(6, 2 * math.pi))
    assert_allclose(zora.velocity_limits, np.full(6, math.radians(150)))
    assert_allclose(zora.acceleration_limits, np.full(6, math.radians(600)))
    assert "finger_left_joint" not in zora.joint_names
    hal = robots.load("hal")
    assert_allclose(hal.axes, [[0, 0, 1], [0, 1, 0], [1, 0, 0]] * 2)  # z-y-x cardan, §3.3.1
    assert_allclose(hal.upper[[1, 4]], [math.pi / 2] * 2)
    zero = hal.fk(np.zeros(6), all_links=True)
    names = hal.link_names
    assert_allclose(np.linalg.norm(zero[names.index("forearm"), :3, 3] - zero[names.index("shoulder"), :3, 3]), 0.30)
    assert_allclose(np.linalg.norm(zero[-1, :3, 3] - zero[names.index("forearm"), :3, 3]), 0.35)
    panda = robots.load("panda")
    assert panda.n == 7 and panda.joint_names[3] == "panda_joint4"
    assert_allclose([panda.lower[3], panda.upper[3]], [-3.1416, 0.0])
    assert_allclose(panda.velocity_limits[:4], [2.175] * 4)
    assert_allclose(panda.acceleration_limits, [15, 7.5, 10, 12.5, 15, 20, 20])
    assert robots.load("xarm6").base_link == "mount"  # the profile mounts the URDF's root ("world") on a pedestal
    short = robots.load("panda", tip_link="panda_link4")
    assert short.n == 4 and short.link_names[-1] == "panda_link4"


def test_zora_reaches_a_table_top():
    """Mount height and reach (docs/robots.md): the table-top workspace of the thesis tasks."""
    zora = robots.load("zora")
    shoulder = zora.fk(np.zeros(6), all_links=True)[zora.link_names.index("link2"), :3, 3]
    reach = np.linalg.norm(zora.fk(np.zeros(6))[:3, 3] - shoulder)
    assert 0.6 <= reach <= 0.85
    for target in ([0.55, 0.0, 0.80], [0.45, 0.25, 0.78], [0.7, -0.1, 0.85]):
        assert np.linalg.norm(np.array(target) - shoulder) < reach - 0.05


# --------------------------------------------------------------------------- errors
def _expect_error(path_or_name, *fragments, tip_link=None):
    with pytest.raises(RobotModelError) as info:
        robots.load(path_or_name, tip_link=tip_link)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message
    return message


BRANCHING = """<robot name="branchy">
  <link name="base"/><link name="a"/><link name="left"/><link name="right"/>
  <joint name="j0" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint>
  <joint name="jl" type="revolute"><parent link="a"/><child link="left"/><limit lower="-1" upper="1" velocity="1"/></joint>
  <joint name="jr" type="{rtype}"><parent link="a"/><child link="right"/><limit lower="-1" upper="1" velocity="1"/></joint>
</robot>"""


def test_error_unknown_name():
    _expect_error("r2d2", "r2d2", "zora", "hal")


def test_error_missing_file(tmp_path):
    _expect_error(tmp_path / "nope.urdf", "nope.urdf", "not found")


def test_error_bad_xml(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    _expect_error(bad, "bad.urdf", "XML")


def test_error_branching_without_tip_lists_leaves(tmp_path):
    urdf = tmp_path / "branchy.urdf"
    urdf.write_text(BRANCHING.format(rtype="revolute"))
    _expect_error(urdf, "branchy.urdf", "'left'", "'right'", "tip_link")
    chain = robots.load(urdf, tip_link="right")
    assert chain.joint_names == ["j0", "jr"]


def test_error_unknown_tip_link(tmp_path):
    urdf = tmp_path / "branchy.urdf"
    urdf.write_text(BRANCHING.format(rtype="revolute"))
    _expect_error(urdf, "branchy.urdf", "'hand'", tip_link="hand")
    _expect_error("zora", "zora.urdf", "'hand'", tip_link="hand")


def test_error_bad_joint_type(tmp_path):
    urdf = tmp_path / "branchy.urdf"
    urdf.write_text(BRANCHING.format(rtype="helical"))
    _expect_error(urdf, "branchy.urdf", "joint 'jr'", "helical", "revolute")


@pytest.mark.parametrize(
    "joint, fragments",
    [
        ('<joint name="j" type="revolute"><child link="b"/><limit lower="0" upper="1"/></joint>', ["joint 'j'", "<parent"]),
        ('<joint name="j" type="revolute"><parent link="a"/><child link="zz"/><limit lower="0" upper="1"/></joint>', ["joint 'j'", "'zz'"]),
        ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1"/><limit lower="0" upper="1"/></joint>', ["joint 'j'", "axis"]),
        ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>', ["joint 'j'", "<limit"]),
        ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="1" upper="0"/></joint>', ["joint 'j'", "upper"]),
        ('<joint name="j" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0 0 x"/></joint>', ["joint 'j'", "origin xyz"]),
    ],
)
def test_error_malformed_joint(tmp_path, joint, fragments):
    urdf = tmp_path / "two.urdf"
    urdf.write_text(f'<robot name="two"><link name="a"/><link name="b"/>{joint}</robot>')
    _expect_error(urdf, "two.urdf", *fragments)


def test_error_chain_without_actuated_joint(tmp_path):
    urdf = tmp_path / "rigid.urdf"
    urdf.write_text('<robot name="r"><link name="a"/><link name="b"/><joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint></robot>')
    _expect_error(urdf, "rigid.urdf", "no actuated joint")


def test_error_wrong_q_shape_and_off_chain_link():
    chain = robots.load("hal")
    with pytest.raises(RobotModelError, match=r"\(6,\) or \(T, 6\)"):
        chain.fk(np.zeros(5))
    with pytest.raises(RobotModelError, match="'torsoo'"):
        chain.jacobian(np.zeros(6), link="torsoo")


def test_error_bad_sphere_table(tmp_path):
    from dbnimit.robots.spheres import load_spheres_csv

    table = tmp_path / "s.csv"
    table.write_text("link,x,y,z,r\nlink1,0,0,0.1,-0.02\n")
    with pytest.raises(RobotModelError, match=r"s\.csv: line 2.*radius"):
        load_spheres_csv(table)
    table.write_text("name,x,y,z\n")
    with pytest.raises(RobotModelError, match="header"):
        load_spheres_csv(table)


# --------------------------------------------------------------------------- collision spheres
def test_shipped_models_match_the_generator():
    data = Path(robots.__file__).parent / "data"
    for spec in (modelgen.zora_spec(), modelgen.hal_spec()):
        assert (data / f"{spec.name}.urdf").read_text() == modelgen.urdf_text(spec)
    # Zora's table is fitted to its URDF by meshfit (tests/test_spheres.py); HAL's comes from its shapes
    assert (data / "hal_spheres.csv").read_text() == modelgen.spheres_text(modelgen.hal_spec())
    assert "dbnimit.robots.meshfit" in (data / "zora_spheres.csv").read_text().splitlines()[0]


def test_sphere_table_loaded():
    for name in ("zora", "hal"):
        chain = robots.load(name)
        spheres = chain.collision_spheres
        assert len(spheres) == len(chain.sphere_radii) > 5
        assert set(spheres.links) <= set(chain.link_names)
        assert spheres.padding == pytest.approx(spheres.paddings.max(), abs=1e-4)
        assert spheres.rows()[0][0] == spheres.links[0] and len(spheres.rows()[0]) == 5
    assert len(robots.load("iiwa").collision_spheres) == 0  # no profile: no sphere table


def _box_signed_distance(points: np.ndarray, center: np.ndarray, half: np.ndarray, R: np.ndarray) -> np.ndarray:
    local = (points - center) @ R
    d = np.abs(local) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(np.max(d, axis=-1), 0.0)


@pytest.mark.parametrize("name", ["zora", "hal"])
def test_spheres_bound_pybullet_distance(loaded, name):
    """Spheres cover the moving links: sphere distance <= PyBullet's distance <= sphere distance + padding."""
    robot = loaded[name]
    chain, cid = robot.chain, robot.cid
    covered = sorted(set(chain.collision_spheres.links))
    fingers = [j for j in robot.joint_index if j.startswith("finger_")]
    links = [robot.link_index[l] for l in covered] + [robot.link_index[j.replace("_joint", "")] for j in fingers]
    rng = np.random.default_rng(7)
    radii, pads = chain.sphere_radii, chain.collision_spheres.paddings
    checked = collided = 0
    for trial in range(40):
        q = random_q(chain, rng, 1)[0]
        robot.set_q(q, {j: rng.uniform(0, modelgen.FINGER_TRAVEL) for j in fingers})
        centres = chain.sphere_centers(q)
        near = centres[rng.integers(len(centres))] + rng.normal(scale=0.08, size=3)
        if trial % 2 == 0:
            r_obs = rng.uniform(0.02, 0.08)
            shape = p.createCollisionShape(p.GEOM_SPHERE, radius=r_obs, physicsClientId=cid)
            orn = np.array([0, 0, 0, 1.0])
            per_sphere = np.linalg.norm(centres - near, axis=1) - radii - r_obs
        else:
            half = rng.uniform(0.02, 0.08, size=3)
            orn = Rotation.random(random_state=trial).as_quat()
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half), physicsClientId=cid)
            per_sphere = _box_signed_distance(centres, near, half, Rotation.from_quat(orn).as_matrix()) - radii
        obstacle = p.createMultiBody(0, shape, basePosition=list(near), baseOrientation=list(orn), physicsClientId=cid)
        points = [pt for link in links for pt in
                  p.getClosestPoints(robot.body, obstacle, 2.0, linkIndexA=link, physicsClientId=cid)]
        p.removeBody(obstacle, physicsClientId=cid)
        true = min(pt[8] for pt in points)
        if true <= 0:
            collided += 1
            assert per_sphere.min() <= 1e-4  # every collision of the geometry is one of the spheres
            continue
        checked += 1
        assert per_sphere.min() <= true + 1e-4
        assert np.min(per_sphere + pads) >= true - 1e-4
    assert checked >= 15 and collided >= 3


def test_axis_normalised_and_spheres_follow_a_shorter_chain(tmp_path):
    urdf = tmp_path / "branchy.urdf"
    urdf.write_text(BRANCHING.format(rtype="revolute").replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 3"/>'))
    assert_allclose(robots.load(urdf, tip_link="left").axes[0], [0, 0, 1])
    short = robots.load("zora", tip_link="link4")
    assert set(short.collision_spheres.links) == {"link1", "link2", "link3", "link4"}
    full = robots.load("zora")
    q = random_q(full, np.random.default_rng(8), 1)[0]
    keep = [i for i, link in enumerate(full.collision_spheres.links) if link in short.link_names]
    assert_allclose(short.sphere_centers(q[:4]), full.sphere_centers(q)[keep], atol=1e-14)


def test_error_sphere_on_a_link_off_the_chain(tmp_path):
    from dbnimit.robots.chain import Chain
    from dbnimit.robots.spheres import load_spheres_csv
    from dbnimit.robots.urdf import parse_urdf

    table = tmp_path / "s.csv"
    table.write_text("link,x,y,z,r\nfinger_left,0,0,0.03,0.02\n")
    model = parse_urdf(Path(robots.__file__).parent / "data" / "zora.urdf")
    with pytest.raises(RobotModelError, match=r"s\.csv: sphere 0 is on link 'finger_left'"):
        Chain("zora", model.path, model.path_to("gripper_tcp"), model.root, np.ones(6), load_spheres_csv(table))


@pytest.mark.parametrize("name", ["zora", "hal"])
def test_state_equals_fk_jacobian_and_sphere_centers(name):
    chain = robots.load(name)
    Q = np.random.default_rng(3).uniform(chain.lower, chain.upper, (7, chain.n))
    st = chain.state(Q)
    assert_allclose(st.tip, chain.fk(Q), atol=1e-12)
    assert_allclose(st.jacobian, chain.jacobian(Q), atol=1e-12)
    assert_allclose(st.sphere_centers, chain.sphere_centers(Q), atol=1e-12)
    _, joint = chain._frames(Q)
    assert_allclose(st.joint_origins, joint[:, :, :3, 3], atol=1e-12)
    assert_allclose(st.joint_axes, np.einsum("tjab,jb->tja", joint[:, :, :3, :3], chain.axes), atol=1e-12)
