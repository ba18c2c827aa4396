"""The vectorised terms and kinematics against plain per-slice references and central differences.

The closed-form SO(3) maps (factors/_so3.py), the stacked task-constraint rows (factors/task_constraint.py),
the chain's frame recursion and its sphere Jacobians, and the per-slot products of sparse rows are
each compared with an independent computation written plainly here (scipy ``Rotation`` per slice,
dense arrays, loops), on random rotations and on rotations within 1e-9 … 1e-3 rad of 0 and of π.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit import robots
from dbnimit.factors import SparseRows
from dbnimit.factors._so3 import exp_map, log_map, right_jacobian_inverse
from dbnimit.factors.task_constraint import weights
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import StackedJacobian, make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import numeric_slice_jacobian
from dbnimit.robots.chain import Chain
from dbnimit.robots.spheres import CollisionSpheres
from dbnimit.robots.urdf import parse_urdf

RNG = np.random.default_rng(20261219)
ZORA = ChainKinematics(robots.load("zora"))


def _axes(count: int) -> np.ndarray:
    a = RNG.normal(size=(count, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _angles() -> np.ndarray:
    """Random angles in (0, π) and angles 1e-9 … 1e-3 away from 0 and from π, plus exactly 0 and π."""
    offsets = 10.0 ** RNG.uniform(-9, -3, 40)
    return np.concatenate([RNG.uniform(0, np.pi, 40), offsets, np.pi - offsets, [0.0, 0.0, np.pi, np.pi]])


def _right_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_r(φ) = I − (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×², plainly, one rotation vector."""
    theta = np.linalg.norm(phi)
    S = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
    if theta < 1e-4:
        a, b = 0.5 - theta**2 / 24, 1 / 6 - theta**2 / 120
    else:
        a, b = (1 - np.cos(theta)) / theta**2, (theta - np.sin(theta)) / theta**3
    return np.eye(3) - a * S + b * S @ S


def test_log_map_equals_scipy_rotvec_including_near_zero_and_pi():
    angles = _angles()
    phi = _axes(len(angles)) * angles[:, None]
    R = np.stack([Rotation.from_rotvec(p).as_matrix() for p in phi])
    mine = log_map(R)
    reference = np.stack([Rotation.from_matrix(m).as_rotvec() for m in R])
    at_pi = np.isclose(angles, np.pi, rtol=0, atol=1e-12)
    # at exactly π both ±φ are logarithms: compare the rotation they give and the angle
    assert_allclose(mine[~at_pi], reference[~at_pi], atol=1e-12)
    assert_allclose(np.linalg.norm(mine[at_pi], axis=1), np.pi, atol=1e-12)
    assert_allclose(np.stack([Rotation.from_rotvec(p).as_matrix() for p in mine]), R, atol=1e-12)
    # the near-π rows recover the sign from the antisymmetric part: φ itself, not −φ
    near_pi = (angles > np.pi - 2e-3) & ~at_pi
    assert near_pi.sum() >= 10
    assert_allclose(mine[near_pi], phi[near_pi], atol=1e-9)


def test_log_map_keeps_leading_axes_and_exp_map_inverts_it():
    phi = _axes(24).reshape(4, 6, 3) * RNG.uniform(0, np.pi, (4, 6, 1))
    R = exp_map(phi)
    assert R.shape == (4, 6, 3, 3)
    assert_allclose(R.reshape(-1, 3, 3), Rotation.from_rotvec(phi.reshape(-1, 3)).as_matrix(), atol=1e-13)
    assert_allclose(log_map(R), phi, atol=1e-12)
    tiny = _axes(5) * 1e-7
    assert_allclose(exp_map(tiny), Rotation.from_rotvec(tiny).as_matrix(), atol=1e-15)


def test_right_jacobian_inverse_is_the_inverse_of_the_plain_right_jacobian():
    angles = _angles()
    phi = _axes(len(angles)) * angles[:, None]
    mine = right_jacobian_inverse(phi)
    reference = np.stack([np.linalg.inv(_right_jacobian(p)) for p in phi])
    assert_allclose(mine, reference, atol=1e-9)
    assert_allclose(right_jacobian_inverse(np.zeros((1, 3)))[0], np.eye(3), atol=0)


@pytest.mark.parametrize("angle", [0.7, 1e-8, 1e-4, np.pi - 1e-3, np.pi - 0.05])
def test_right_jacobian_inverse_linearises_log_of_a_perturbed_rotation(angle):
    """log(exp(φ) exp(δ)) ≈ φ + J_r⁻¹(φ) δ, by central differences through scipy."""
    phi = _axes(1)[0] * angle
    R = Rotation.from_rotvec(phi)
    h = 1e-6
    numeric = np.stack([(( R * Rotation.from_rotvec(h * e)).as_rotvec() - (R * Rotation.from_rotvec(-h * e)).as_rotvec())
                        / (2 * h) for e in np.eye(3)], axis=1)
    assert_allclose(right_jacobian_inverse(phi[None])[0], numeric, atol=1e-6)


# ---------------------------------------------------------------------- task-constraint rows


def _reference_rows(problem, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every relation's whitened rows and Jacobian, slice by slice, with scipy Rotation and a plain inverse."""
    chain = problem.kin.chain
    rows, jacs = [], []
    for t, q in enumerate(Q):
        T, J = chain.fk(q), chain.jacobian(q)
        p, R, Jp, Jw = T[:3, 3], T[:3, :3], J[:3], J[3:]
        r_t, J_t = [], []
        for rel in problem.relations:
            w = weights(rel.var[t], problem.settings.min_variance)
            A = rel.obj_R[t].T if rel.frame == "object" else np.eye(3)
            r_t.append((A @ (p - rel.obj_p[t]) - rel.mean[t, :3]) * w[:3])
            J_t.append((A @ Jp) * w[:3, None])
            if rel.dims == "pose":
                E = Rotation.from_matrix(rel.rot_mean_R[t]).inv() * Rotation.from_matrix(rel.obj_R[t]).inv() \
                    * Rotation.from_matrix(R)
                phi = E.as_rotvec()
                r_t.append((phi - rel.mean[t, 3:]) * w[3:])
                J_t.append((np.linalg.inv(_right_jacobian(phi)) @ R.T @ Jw) * w[3:, None])
        rows.append(np.concatenate(r_t))
        jacs.append(np.concatenate(J_t))
    return np.stack(rows), np.stack(jacs)


def _pose_problem(Q: np.ndarray, relative_angle: float | None):
    """Zora with a world position, an object-frame position and two pose relations (world and object frame).
    ``relative_angle``: the mean rotation of the pose relations is the reached one turned by this angle
    (about a random axis), so log(R_meanᵀ R_objᵀ R_ee) has exactly that angle; None: random mean rotations."""
    L = len(Q)
    T = ZORA.chain.fk(Q)
    obj_p = np.array([0.5, 0.1, 0.9])
    obj_R = Rotation.from_euler("xyz", [0.4, -0.3, 1.1]).as_matrix()
    moving_R = Rotation.from_rotvec(_axes(L) * RNG.uniform(0, 1, (L, 1))).as_matrix()  # a moving object's rotation
    rels = [dict(object="a", mean=RNG.normal(0, 0.05, (L, 3)), var=RNG.uniform(1e-4, 1e-2, (L, 3)), obj_p=obj_p),
            dict(object="b", frame="object", mean=RNG.normal(0, 0.05, (L, 3)), var=np.full((L, 3), 1e-3),
                 obj_p=obj_p, obj_R=obj_R)]
    for frame, R_obj in (("world", np.broadcast_to(np.eye(3), (L, 3, 3))), ("object", moving_R)):
        if relative_angle is None:
            mean_R = Rotation.random(L, random_state=int(RNG.integers(1 << 30)))
        else:
            reached = Rotation.from_matrix(np.swapaxes(R_obj, 1, 2) @ T[:, :3, :3])
            turn = Rotation.from_rotvec(-_axes(L) * relative_angle)
            mean_R = reached * turn  # R_meanᵀ R_objᵀ R_ee = turn⁻¹: angle = relative_angle
        var = np.c_[np.full((L, 3), 1e-3), RNG.uniform(1e-3, 1e-1, (L, 3))]
        var[0, 4] = np.inf  # an unconstrained row: weight 0
        rels.append(dict(object=f"pose_{frame}", dims="pose", frame=frame, obj_p=obj_p, obj_R=R_obj.copy(),
                         mean=np.c_[RNG.normal(0, 0.05, (L, 3)), RNG.normal(0, 0.1, (L, 3))], var=var,
                         rot_mean=mean_R.as_quat()))
    return make_problem(ZORA, np.linspace(0, 1, L), rels, settings=InferenceSettings(factors=("task_constraint",)))


@pytest.mark.parametrize("relative_angle", [None, 0.0, 1e-9, 1e-5, 0.3, np.pi - 1e-3, np.pi - 1e-7])
def test_task_rows_equal_a_per_slice_scipy_reference(relative_angle):
    Q = RNG.uniform(-1.5, 1.5, (12, ZORA.n))
    problem = _pose_problem(Q, relative_angle)
    r, J = problem.slice_residuals(Q)
    ref_r, ref_J = _reference_rows(problem, Q)
    assert r.shape == ref_r.shape == (12, 3 + 3 + 6 + 6)
    if relative_angle is not None:
        # the rotation rows' angle really is the one asked for (near π: the case of the symmetric-part axis)
        R_ee = ZORA.chain.fk(Q)[:, :3, :3]
        for rel in problem.relations[2:]:
            phi = log_map(np.swapaxes(rel.rot_mean_R, 1, 2) @ np.swapaxes(rel.obj_R, 1, 2) @ R_ee)
            assert_allclose(np.linalg.norm(phi, axis=1), relative_angle, atol=1e-9)
    assert_allclose(r, ref_r, atol=1e-10, rtol=1e-10)
    assert_allclose(J, ref_J, atol=1e-9, rtol=1e-10)
    assert np.all(r[0, [10, 16]] == 0.0) and np.all(J[0, [10, 16]] == 0.0)  # infinite variance → weight 0


@pytest.mark.parametrize("relative_angle", [None, 1e-7, np.pi - 1e-4])
def test_task_rows_jacobian_matches_central_differences(relative_angle):
    Q = RNG.uniform(-1.5, 1.5, (8, ZORA.n))
    problem = _pose_problem(Q, relative_angle)
    _, J = problem.slice_residuals(Q)
    numeric = numeric_slice_jacobian(problem, Q, eps=1e-6)
    scale = np.abs(J).max()
    assert_allclose(J, numeric, atol=2e-6 * scale)


def test_task_rows_at_a_subset_of_slices_and_without_jacobians():
    Q = RNG.uniform(-1.5, 1.5, (10, ZORA.n))
    problem = _pose_problem(Q, None)
    r_all, J_all = problem.slice_residuals(Q)
    idx = np.array([7, 2, 2, 9])
    r, J = problem.slice_residuals(Q[idx], idx)
    assert_allclose(r, r_all[idx], atol=1e-13)
    assert_allclose(J, J_all[idx], atol=1e-13)
    blocks = problem.residual_blocks(Q, jacobians=False)
    assert blocks.J is None
    assert_allclose(blocks.r, r_all, atol=1e-13)


# ---------------------------------------------------------------------- kinematics


_SLIDER = """<robot name="slider">
  <link name="base"/><link name="carriage"/><link name="arm"/><link name="tool"/>
  <joint name="spin0" type="continuous"><parent link="base"/><child link="carriage"/>
    <origin xyz="0.0 0.1 0.2" rpy="0.2 0.1 -0.3"/><axis xyz="0.3 0.4 0.866"/></joint>
  <joint name="slide" type="prismatic"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="0 0.6 0.8"/><limit lower="-0.5" upper="0.5" velocity="0.4"/></joint>
  <joint name="spin" type="continuous"><parent link="arm"/><child link="tool"/>
    <origin xyz="0 0 0.2" rpy="0 0.5 0"/></joint>
</robot>"""


def _slider(tmp_path) -> Chain:
    """A chain with a revolute joint about a skew axis, a prismatic joint and a revolute joint, 5 spheres."""
    path = tmp_path / "slider.urdf"
    path.write_text(_SLIDER)
    model = parse_urdf(path)
    spheres = CollisionSpheres(("base", "carriage", "arm", "tool", "tool"), RNG.normal(0, 0.1, (5, 3)),
                               np.full(5, 0.02), np.zeros(5))
    return Chain("slider", path, model.path_to("tool"), model.root, np.ones(3), spheres)


def _plain_fk(chain: Chain, q: np.ndarray) -> np.ndarray:
    """world_T_tip by multiplying 4 × 4 link transforms one joint at a time (scipy for the joint rotation)."""
    T = chain.world_T_base.copy()
    for i in range(chain.n):
        motion = np.eye(4)
        if chain.joint_types[i] == "prismatic":
            motion[:3, 3] = q[i] * chain.axes[i]
        else:
            motion[:3, :3] = Rotation.from_rotvec(q[i] * chain.axes[i]).as_matrix()
        T = T @ chain._frame_T_joint[i] @ motion
    return T @ chain._anchors[chain.tip_link].frame_T_link


@pytest.mark.parametrize("robot", ["zora", "slider"])
def test_chain_state_equals_a_plain_product_of_link_transforms(robot, tmp_path):
    chain = robots.load("zora") if robot == "zora" else _slider(tmp_path)
    Q = RNG.uniform(-2.0, 2.0, (7, chain.n))
    st = chain.state(Q)
    assert_allclose(st.tip, np.stack([_plain_fk(chain, q) for q in Q]), atol=1e-13)
    assert_allclose(chain.fk(Q), st.tip, atol=1e-14)
    assert_allclose(st.sphere_centers, chain.sphere_centers(Q), atol=1e-14)


@pytest.mark.parametrize("robot", ["zora", "slider"])
def test_sphere_jacobians_of_chosen_pairs_equal_the_dense_ones_and_differences(robot, tmp_path):
    chain = robots.load("zora") if robot == "zora" else _slider(tmp_path)
    kin = ChainKinematics(chain)
    Q = RNG.uniform(-2.0, 2.0, (9, chain.n))
    S = len(chain.sphere_radii)
    rows = RNG.integers(0, len(Q), 40)  # unsorted, repeated pairs on purpose
    spheres = RNG.integers(0, S, 40)
    state = kin.evaluate(Q, spheres=True)
    got = state.sphere_jacobians(rows, spheres)
    dense = chain.sphere_jacobians(Q)  # (T, S, 3, n), the point-Jacobian code path
    assert_allclose(got, dense[rows, spheres], atol=1e-13)
    h = 1e-6
    numeric = np.stack([(chain.sphere_centers(Q + h * e) - chain.sphere_centers(Q - h * e)) / (2 * h)
                        for e in np.eye(chain.n)], axis=-1)
    assert_allclose(got, numeric[rows, spheres], atol=1e-8)
    inner = state.take(3, 9)  # offsets of a sub-batch
    assert_allclose(inner.sphere_jacobians(rows % 6, spheres), dense[3 + rows % 6, spheres], atol=1e-13)


# ---------------------------------------------------------------------- sparse rows


def test_sparse_row_products_equal_the_dense_ones():
    K, rows, n, P = 7, 11, 4, 30
    flat = RNG.choice(K * rows, P, replace=False)  # unique (slot, row) pairs in random order
    slots, rws = np.divmod(flat, rows)
    slots[slots == 3] = 2  # slot 3 empty, slot 2 fuller
    keep = np.unique(slots * rows + rws, return_index=True)[1]
    slots, rws = slots[keep], rws[keep]
    order = RNG.permutation(len(slots))
    slots, rws = slots[order], rws[order]
    a = SparseRows(slots, rws, RNG.normal(size=(len(slots), n)), (K, rows, n))
    b = SparseRows(slots, rws, RNG.normal(size=(len(slots), n)), (K, rows, n))
    Da, Db = a.dense(), b.dense()
    r = RNG.normal(size=(K, rows))
    G, g = a.gram(r)
    assert_allclose(G, np.einsum("kri,krj->kij", Da, Da), atol=1e-13)
    assert_allclose(g, np.einsum("kri,kr->ki", Da, r), atol=1e-13)
    assert_allclose(a.cross_gram(b), np.einsum("kri,krj->kij", Da, Db), atol=1e-13)
    assert_allclose(a.rmatvec(r), np.einsum("kri,kr->ki", Da, r), atol=1e-13)
    assert np.all(G[3] == 0) and np.all(g[3] == 0)
    # inside a stacked Jacobian with a dense part before it
    dense_part = RNG.normal(size=(K, 2, n))
    stacked = StackedJacobian(K, n, [(0, dense_part), (2, a)])
    full = np.concatenate([dense_part, Da], axis=1)
    rr = RNG.normal(size=(K, 2 + rows))
    G, g = stacked.gram(rr)
    assert_allclose(G, np.einsum("kri,krj->kij", full, full), atol=1e-13)
    assert_allclose(g, np.einsum("kri,kr->ki", full, rr), atol=1e-13)
    assert_allclose(stacked.rmatvec(rr), np.einsum("kri,kr->ki", full, rr), atol=1e-13)
    empty = SparseRows(np.zeros(0, int), np.zeros(0, int), np.zeros((0, n)), (K, rows, n))
    G, g = empty.gram(r)
    assert G.shape == (K, n, n) and not G.any() and not g.any()
