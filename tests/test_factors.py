"""Factor types: analytic Jacobians vs central differences, zero error at a known solution, the registry."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit import factors
from dbnimit.errors import ConfigError
from dbnimit.factors.obstacle import signed_distance
from dbnimit.inference.kinematics import ChainKinematics, PointKinematics
from dbnimit.inference.problem import ObstacleData, make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import ToyArm

RNG = np.random.default_rng(7)
ARM = ChainKinematics(ToyArm())
L = 6
T = np.linspace(0, 1, L)


def _numeric_jacobian(problem, Q, eps=1e-6):
    """Central differences of the stacked slice residual, slice by slice (slice terms are unary in q_t)."""
    K, n = Q.shape
    J = np.zeros((K, problem.rows, n))
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = eps
        rp, _ = problem.slice_residuals(Q + dq)
        rm, _ = problem.slice_residuals(Q - dq)
        J[:, :, i] = (rp - rm) / (2 * eps)
    return J


def _relation(**kw):
    base = dict(object="mug", mean=RNG.normal(0, 0.05, (L, 3)), var=np.full((L, 3), 1e-4), obj_p=[0.4, 0.1, 0.3])
    base.update(kw)
    return base


def _only(names, **kw):
    return InferenceSettings(factors=tuple(names), **kw)


@pytest.mark.parametrize("relation", [
    _relation(),
    _relation(frame="object", obj_R=Rotation.from_euler("xyz", [0.3, -0.2, 0.9]).as_matrix()),
    _relation(dims="pose", mean=np.c_[RNG.normal(0, 0.05, (L, 3)), RNG.normal(0, 0.2, (L, 3))],
              var=np.full((L, 6), 1e-2), rot_mean=Rotation.from_euler("y", 1.0).as_quat(),
              obj_R=Rotation.from_euler("z", 0.5).as_matrix(), frame="object"),
])
def test_task_constraint_jacobian_matches_central_differences(relation):
    p = make_problem(ARM, T, [relation], settings=_only(["task_constraint"]))
    Q = RNG.uniform(-1.5, 1.5, (L, ARM.n))
    _, J = p.slice_residuals(Q)
    assert_allclose(J, _numeric_jacobian(p, Q), atol=1e-6)


def test_task_constraint_is_zero_where_the_relation_holds_and_weightless_at_infinite_variance():
    Q = RNG.uniform(-1, 1, (L, ARM.n))
    state = ARM.evaluate(Q)
    obj = np.array([0.3, -0.2, 0.4])
    R = Rotation.from_euler("z", 0.7).as_matrix()
    rel_world = _relation(mean=state.p - obj, obj_p=obj)
    rel_object = _relation(object="box", frame="object", obj_R=R, obj_p=obj, mean=(state.p - obj) @ R)
    # pose: mean rotation = the relative rotation actually reached, tangent mean 0
    rot = Rotation.from_matrix(R.T @ state.R).as_quat()
    rel_pose = _relation(object="cup", dims="pose", frame="object", obj_R=R, obj_p=obj,
                         mean=np.c_[(state.p - obj) @ R, np.zeros((L, 3))], var=np.full((L, 6), 1e-4), rot_mean=rot)
    p = make_problem(ARM, T, [rel_world, rel_object, rel_pose], settings=_only(["task_constraint"]))
    r, _ = p.slice_residuals(Q)
    assert_allclose(r, 0.0, atol=1e-9)
    far = _relation(mean=state.p - obj + 1.0, obj_p=obj, var=np.full((L, 3), np.inf))
    r, J = make_problem(ARM, T, [far], settings=_only(["task_constraint"])).slice_residuals(Q)
    assert_allclose(r, 0.0)
    assert_allclose(J, 0.0)


def test_task_constraint_whitening_is_error_over_sigma():
    Q = np.zeros((L, ARM.n))
    p_ee = ARM.evaluate(Q).p
    rel = _relation(mean=np.zeros((L, 3)), obj_p=p_ee[0] - np.array([0.01, 0.0, 0.0]), var=np.full((L, 3), 0.02**2))
    r, _ = make_problem(ARM, T, [rel], settings=_only(["task_constraint"])).slice_residuals(Q)
    assert_allclose(r[:, 0], 0.5, atol=1e-12)


def test_joint_constraint_wraps_around_and_matches_differences():
    mean = np.full((L, ARM.n), np.pi - 0.05)
    p = make_problem(ARM, T, joint_mean=mean, joint_var=np.full((L, ARM.n), 0.01),
                     settings=_only(["joint_constraint"]))
    Q = np.full((L, ARM.n), -np.pi + 0.05)  # 0.1 rad away across the ±π seam
    r, J = p.slice_residuals(Q)
    assert_allclose(r, 0.1 / 0.1, atol=1e-9)
    Q = RNG.uniform(-2, 2, (L, ARM.n))
    assert_allclose(p.slice_residuals(Q)[1], _numeric_jacobian(p, Q), atol=1e-6)
    assert_allclose(p.slice_residuals(mean)[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("obstacle", [
    ObstacleData("sphere", np.array([0.35, 0.05, 0.45]), radius=0.12),
    ObstacleData("box", np.array([0.3, 0.0, 0.4]), half_extents=np.array([0.1, 0.15, 0.08]),
                 R=Rotation.from_euler("xyz", [0.2, 0.1, 0.6]).as_matrix()),
])
def test_obstacle_hinge_jacobian_matches_central_differences(obstacle):
    p = make_problem(ARM, T, obstacles=[obstacle], settings=_only(["obstacle"], obstacle_margin=0.1))
    Q = RNG.uniform(-1.0, 1.0, (L, ARM.n))
    r, J = p.slice_residuals(Q)
    assert np.count_nonzero(r) > 0, "test configurations should activate some hinges"
    assert_allclose(J, _numeric_jacobian(p, Q, eps=1e-7), atol=1e-4)


def test_obstacle_hinge_is_zero_beyond_the_margin_and_linear_inside():
    kin = PointKinematics(3, radius=0.01)
    sphere = ObstacleData("sphere", np.zeros(3), radius=0.1)
    s = InferenceSettings(factors=("obstacle",), obstacle_margin=0.05, obstacle_sigma=0.01)
    p = make_problem(kin, np.arange(3.0), obstacles=[sphere], settings=s)
    Q = np.array([[0.2, 0, 0], [0.15, 0, 0], [0.13, 0, 0]])  # clearance 0.09, 0.04, 0.02
    r, _ = p.slice_residuals(Q)
    assert_allclose(r[:, 0], [0.0, (0.05 - 0.04) / 0.01, (0.05 - 0.02) / 0.01], atol=1e-12)


def test_signed_distance_of_a_box_inside_and_outside():
    box = ObstacleData("box", np.zeros(3), half_extents=np.array([0.1, 0.2, 0.3]), R=np.eye(3))
    pts = np.array([[0.3, 0, 0], [0.0, 0.0, 0.25], [0.2, 0.3, 0.0]])
    sd, grad = signed_distance(box, pts)
    assert_allclose(sd, [0.2, -0.05, np.hypot(0.1, 0.1)], atol=1e-12)
    assert_allclose(grad[0], [1, 0, 0])
    assert_allclose(grad[1], [0, 0, 1])


def test_observation_prior_and_motion_smoothness_residuals():
    start = np.array([0.1, 0.2, 0.3, 0.4])
    s = InferenceSettings(factors=("observation", "motion"), start_sigma=0.01, velocity_sigma=2.0)
    p = make_problem(ARM, T, start_q=start, settings=s)
    (prior,), (smooth,) = p.prior_terms, p.difference_terms
    Q = np.tile(start, (L, 1)) + np.arange(L)[:, None] * 0.1
    assert_allclose(prior.residual(Q), 0.0)
    assert_allclose(smooth.residual(Q), 0.1 / (2.0 * 0.2), atol=1e-12)  # Δt = 0.2 s


def test_time_scale_respects_velocity_and_acceleration_limits():
    from dbnimit.factors.motion import time_scale

    t = np.linspace(0, 1, 11)
    Q = np.linspace(0, 1, 11)[:, None] * np.ones((1, 2))  # 1 rad/s, no acceleration
    assert time_scale(t, Q, np.full(2, 2.0), np.full(2, 1.0)) == 1.0
    assert_allclose(time_scale(t, Q, np.full(2, 0.5), np.full(2, 1.0)), 2.0)


def test_registry_lists_the_default_factor_types_and_rejects_unknown_ones():
    from dbnimit.inference.settings import DEFAULT_FACTORS

    assert set(DEFAULT_FACTORS) <= set(factors.available())
    for name in factors.available():
        module = factors.get(name)
        assert module.NAME == name and callable(module.build) and module.DESCRIPTION
    with pytest.raises(ConfigError, match="unknown factor type 'nope'"):
        factors.get("nope")
    with pytest.raises(ConfigError, match="unknown factor type"):
        make_problem(ARM, T, settings=InferenceSettings(factors=("task_constraint", "nope")))


# --- interpolated obstacle factor, sparse rows, one-pass kinematics ------------------------------

def _pair_numeric_jacobians(problem, Qa, Qb, eps=1e-7):
    """Central differences of the stacked pair residual wrt q_t and wrt q_{t+1}."""
    K, n = Qa.shape
    Ja, Jb = np.zeros((K, problem.pair_rows, n)), np.zeros((K, problem.pair_rows, n))
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = eps
        Ja[:, :, i] = (problem.pair_residuals(Qa + dq, Qb)[0] - problem.pair_residuals(Qa - dq, Qb)[0]) / (2 * eps)
        Jb[:, :, i] = (problem.pair_residuals(Qa, Qb + dq)[0] - problem.pair_residuals(Qa, Qb - dq)[0]) / (2 * eps)
    return Ja, Jb


@pytest.mark.parametrize("count", [1, 3])
def test_interpolated_obstacle_jacobians_match_central_differences(count):
    sphere = ObstacleData("sphere", np.array([0.35, 0.05, 0.45]), radius=0.12)
    box = ObstacleData("box", np.array([0.3, 0.0, 0.4]), half_extents=np.array([0.1, 0.15, 0.08]),
                       R=Rotation.from_euler("xyz", [0.2, 0.1, 0.6]).as_matrix())
    p = make_problem(ARM, T, obstacles=[sphere, box],
                     settings=_only(["interpolated_obstacle"], obstacle_margin=0.1, obstacle_interpolation=count))
    assert p.rows == 0 and p.pair_rows == count * len(ARM.sphere_radii) * 2
    Qa = RNG.uniform(-1.0, 1.0, (L, ARM.n))
    Qb = Qa + RNG.normal(0, 0.2, Qa.shape)
    r, Ja, Jb = p.pair_residuals(Qa, Qb)
    assert np.count_nonzero(r) > 0, "test configurations should activate some hinges"
    num_a, num_b = _pair_numeric_jacobians(p, Qa, Qb)
    assert_allclose(Ja, num_a, atol=1e-4)
    assert_allclose(Jb, num_b, atol=1e-4)


def test_interpolated_obstacle_rows_are_the_slice_hinge_at_the_interpolated_configuration():
    sphere = ObstacleData("sphere", np.array([0.35, 0.05, 0.45]), radius=0.12)
    s = InferenceSettings(factors=("obstacle", "interpolated_obstacle"), obstacle_margin=0.1, obstacle_interpolation=1)
    p = make_problem(ARM, T, obstacles=[sphere], settings=s)
    Q = RNG.uniform(-1.0, 1.0, (L, ARM.n))
    rp, _, _ = p.trajectory_pair_residuals(Q)
    r_mid, _ = p.slice_residuals(0.5 * (Q[:-1] + Q[1:]))
    assert_allclose(rp, r_mid, atol=1e-12)
    groups = p.pair_groups()
    assert set(groups) == {"obstacle_between:obstacle"}


def test_sparse_obstacle_rows_give_the_dense_products():
    from dbnimit.factors import SparseRows

    box = ObstacleData("box", np.array([0.3, 0.0, 0.4]), half_extents=np.array([0.1, 0.15, 0.08]), R=np.eye(3))
    sphere = ObstacleData("sphere", np.array([0.35, 0.05, 0.45]), radius=0.12)
    p = make_problem(ARM, T, [_relation()], obstacles=[box, sphere], settings=InferenceSettings(obstacle_margin=0.1))
    Q = RNG.uniform(-1.0, 1.0, (L, ARM.n))
    dense = p.residual_blocks(Q)
    sparse = p.residual_blocks(Q, sparse=True)
    assert any(isinstance(part, SparseRows) for _, part in sparse.J.parts)
    assert_allclose(sparse.J.dense(), dense.J)
    assert_allclose(sparse.Ja.dense(), dense.Ja)
    V = RNG.normal(size=(L, ARM.n))
    G, g = sparse.J.gram(dense.r, curvature=False)  # the products only (the box edges' curvature left out)
    assert_allclose(G, np.swapaxes(dense.J, 1, 2) @ dense.J, atol=1e-9)
    assert_allclose(g, np.einsum("krn,kr->kn", dense.J, dense.r), atol=1e-9)
    assert_allclose(sparse.J.matvec(V), np.einsum("krn,kn->kr", dense.J, V), atol=1e-9)
    assert_allclose(sparse.J.rmatvec(dense.r), g, atol=1e-9)
    assert_allclose(sparse.Ja.cross_gram(sparse.Jb, curvature=False), np.swapaxes(dense.Ja, 1, 2) @ dense.Jb, atol=1e-9)


def test_one_pass_chain_state_equals_fk_jacobian_and_sphere_functions():
    from dbnimit import robots
    from dbnimit.inference.kinematics import ChainKinematics

    chain = robots.load("zora")
    Q = RNG.uniform(-1.0, 1.0, (5, chain.n))
    state = chain.state(Q)
    assert_allclose(state.tip, chain.fk(Q), atol=1e-12)
    assert_allclose(state.jacobian, chain.jacobian(Q), atol=1e-12)
    assert_allclose(state.sphere_centers, chain.sphere_centers(Q), atol=1e-12)
    kin = ChainKinematics(chain).evaluate(Q, spheres=True)
    rows, spheres = np.meshgrid(np.arange(5), np.arange(len(chain.sphere_radii)), indexing="ij")
    assert_allclose(kin.sphere_jacobians(rows.ravel(), spheres.ravel()).reshape(5, -1, 3, chain.n),
                    chain.sphere_jacobians(Q), atol=1e-12)


def test_swept_obstacle_row_is_the_closest_sample_of_the_sweep_and_its_jacobian_matches_differences():
    from dbnimit.bench import _scenes as scenes
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.seeds import fused_seed
    from dbnimit.factors.swept_obstacle import interior_samples, sample_counts
    from dbnimit.inference.judge import sweep

    show = scenes.u_shape_scene(steps=20)
    base = from_skill(show.learn(), show.scene)
    p = from_skill(show.learn(), show.scene, settings=base.settings.with_(factors=("swept_obstacle",)))
    Q = fused_seed(p) + 0.05 * np.random.default_rng(0).standard_normal((p.L, p.n))
    blk = p.residual_blocks(Q)
    k = int(np.argmax(blk.rp.max(axis=1)))
    assert blk.rp[k].max() > 0
    h = 1e-6
    for which, J in ((0, blk.Ja), (1, blk.Jb)):
        num = np.zeros((blk.rp.shape[1], p.n))
        for i in range(p.n):
            Qp, Qm = Q.copy(), Q.copy()
            Qp[k + which, i] += h
            Qm[k + which, i] -= h
            num[:, i] = (p.residual_blocks(Qp).rp[k] - p.residual_blocks(Qm).rp[k]) / (2 * h)
        np.testing.assert_allclose(J[k], num, atol=1e-5)
    # the deepest row is the sampled minimum of the sweep: no worse than the adaptive sweep check's minimum
    s = p.settings
    deepest = s.obstacle_margin - blk.rp.max() * s.obstacle_sigma
    assert deepest >= sweep(p, Q).min_clearance - s.obstacle_sweep_step
    np.testing.assert_array_equal(sample_counts(np.array([0.0, 0.05, 10.0]), 0.02, 32), [2, 3, 32])
    X, owner, tau = interior_samples(Q[:2], Q[1:3], np.array([2, 4]))
    np.testing.assert_allclose(tau, [0.5, 0.25, 0.5, 0.75])
    np.testing.assert_array_equal(owner, [0, 1, 1, 1])
