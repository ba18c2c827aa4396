"""Inverse kinematics (dbnimit.ik, thesis §3.6): every method converges, limits hold, singularities stay finite."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_less
from scipy.spatial.transform import Rotation

from dbnimit.errors import ConfigError
from dbnimit.ik import (
    METHODS,
    IKSettings,
    adaptive_alpha,
    adaptive_lambda,
    manipulability,
    solve,
    solve_batch,
)


class RevoluteChain:
    """A minimal serial chain of revolute joints honouring the Chain contract (fk/jacobian, vectorised).

    Joint i sits at ``offsets[i]`` in its parent's frame and turns about ``axes[i]``; the tip is
    ``offsets[n]`` past the last joint.
    """

    def __init__(self, axes, offsets, lower=None, upper=None, name="test_chain"):
        self.name = name
        self.axes = np.asarray(axes, dtype=float)
        self.offsets = np.asarray(offsets, dtype=float)
        self.n = len(self.axes)
        self.joint_types = ["revolute"] * self.n
        self.lower = np.full(self.n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
        self.upper = np.full(self.n, np.inf) if upper is None else np.asarray(upper, dtype=float)

    def _frames(self, q):
        """World transforms of every joint frame (B, n, 4, 4) and of the tip (B, 4, 4)."""
        B = len(q)
        T = np.tile(np.eye(4), (B, 1, 1))
        frames = []
        for i in range(self.n):
            step = np.tile(np.eye(4), (B, 1, 1))
            step[:, :3, 3] = self.offsets[i]
            T = T @ step
            frames.append(T)
            rot = np.tile(np.eye(4), (B, 1, 1))
            rot[:, :3, :3] = Rotation.from_rotvec(q[:, i : i + 1] * self.axes[i]).as_matrix()
            T = T @ rot
        tip = np.tile(np.eye(4), (B, 1, 1))
        tip[:, :3, 3] = self.offsets[self.n]
        return np.stack(frames, axis=1), T @ tip

    def fk(self, q):
        q = np.asarray(q, dtype=float)
        _, tip = self._frames(np.atleast_2d(q))
        return tip if q.ndim == 2 else tip[0]

    def jacobian(self, q):
        q = np.asarray(q, dtype=float)
        frames, tip = self._frames(np.atleast_2d(q))
        axes_world = np.einsum("bnij,nj->bni", frames[:, :, :3, :3], self.axes)
        lever = tip[:, None, :3, 3] - frames[:, :, :3, 3]
        J = np.concatenate([np.cross(axes_world, lever), axes_world], axis=2).transpose(0, 2, 1)
        return J if q.ndim == 2 else J[0]


def planar_arm(lengths=(0.5, 0.4, 0.3), lower=None, upper=None):
    """A planar arm in the xy-plane (all axes z), base at the origin."""
    offsets = [[0.0, 0.0, 0.0]] + [[l, 0.0, 0.0] for l in lengths]
    return RevoluteChain([[0, 0, 1]] * len(lengths), offsets, lower, upper, name="planar")


def zora_like():
    """A 6-DoF arm with Zora's axis order z, x, y, x, y, z (thesis §3.3.2): shoulder 0.3 m up, arm 0.3+0.3+0.1 m."""
    axes = [[0, 0, 1], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    offsets = [[0, 0, 0], [0, 0, 0.3], [0, 0, 0], [0, 0, 0.3], [0, 0, 0], [0, 0, 0.3], [0, 0, 0.1]]
    lim = np.radians([170, 110, 110, 120, 120, 170])
    return RevoluteChain(axes, offsets, -lim, lim, name="zora_like")


# ---------------------------------------------------------------- damping rules on hand cases


def test_adaptive_lambda_matches_hand_computed_values():
    # lambda_0 = 0.5, w_t = 0.2: w = 0.05 -> 0.5 * (1 - 0.25)^2 = 0.28125; w = 0 -> lambda_0; w >= w_t -> 0
    assert_allclose(adaptive_lambda(np.array([0.05, 0.0, 0.2, 0.3]), 0.5, 0.2), [0.28125, 0.5, 0.0, 0.0])


def test_manipulability_is_sqrt_det_jjt():
    J = np.array([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]])  # JJ^T = diag(4, 9), det 36
    assert_allclose(manipulability(J), 6.0)
    assert_allclose(manipulability(np.array([[1.0, 2.0], [2.0, 4.0]])), 0.0, atol=1e-12)


def test_adaptive_alpha_matches_hand_computed_value():
    J = np.array([[1.0, 0.0], [0.0, 2.0]])  # JJ^T = diag(1, 4)
    e = np.array([1.0, 1.0])  # JJ^T e = (1, 4): alpha = <e, (1,4)> / <(1,4),(1,4)> = 5 / 17
    assert_allclose(adaptive_alpha(J, e), 5.0 / 17.0)
    assert_allclose(adaptive_alpha(np.zeros((2, 2)), e), 0.0)  # zero denominator guarded


# ---------------------------------------------------------------- convergence


def _reachable_targets(chain, count, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    hi = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    q = rng.uniform(0.8 * lo, 0.8 * hi, size=(count, chain.n))
    return q, chain.fk(q)


@pytest.fixture(scope="module")
def zora():
    from dbnimit.robots import load

    return load("zora")


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_reaches_reachable_zora_position_targets(zora, method):
    # targets = FK of random configurations; start 0.3 rad (std) away from the generating configuration
    rng = np.random.default_rng(4)
    q_true = rng.uniform(-2.0, 2.0, size=(30, zora.n))
    tips = zora.fk(q_true)[:, :3, 3]
    q0 = q_true + rng.normal(0.0, 0.3, q_true.shape)
    res = solve_batch(zora, tips, q0=q0, method=method, max_iter=300, tol=1e-4)
    # JT is steepest descent (linear convergence, §3.6.2): most, not all, reach 0.1 mm in 300 steps
    need = 0.6 if method == "jt" else 0.9 if method == "jt_adaptive" else 1.0
    assert res.converged.mean() >= need, res.residual
    ok = res.converged
    assert_array_less(np.linalg.norm(zora.fk(res.q[ok])[:, :3, 3] - tips[ok], axis=1), 1e-4 + 1e-12)


@pytest.mark.parametrize("method", ["pinv", "pinv_clamped", "pinv_joint_clamped", "dls", "dls_adaptive"])
def test_zora_pose_targets_converge_in_position_and_orientation(zora, method):
    # (JT methods are steepest descent: far too slow for 1e-5 on a 6-D task, so not required here)
    q_true = np.array([0.3, -0.7, 0.9, 1.2, -0.9, 0.2])
    target = zora.fk(q_true)
    settings = IKSettings.for_pose_targets()
    res = solve(zora, target, q0=q_true + 0.25, method=method, max_iter=100, tol=1e-5, settings=settings)
    assert res.converged, (res.residual, res.iterations)
    reached = zora.fk(res.q)
    assert_allclose(reached[:3, 3], target[:3, 3], atol=1e-5)
    angle = Rotation.from_matrix(reached[:3, :3] @ target[:3, :3].T).magnitude()
    assert angle < 1e-5 / settings.orientation_weight


def test_default_dls_reaches_most_zora_targets_from_zero(zora):
    rng = np.random.default_rng(5)
    q_true = rng.uniform(zora.lower, zora.upper, size=(40, zora.n))
    res = solve_batch(zora, zora.fk(q_true)[:, :3, 3])
    assert res.converged.mean() >= 0.95


def test_result_fields_are_consistent():
    chain = planar_arm()
    res = solve(chain, [0.6, 0.4, 0.0], method="dls")
    assert res.converged and res.q.shape == (3,)
    assert res.history.shape == (res.iterations + 1,)
    assert_allclose(res.history[0], np.linalg.norm(np.array([0.6, 0.4, 0.0]) - chain.fk(np.zeros(3))[:3, 3]))
    assert_allclose(res.residual, np.linalg.norm(chain.fk(res.q)[:3, 3] - [0.6, 0.4, 0.0]))
    assert res.residual <= 1e-4 and res.history[-1] == res.residual


def test_batch_and_single_solves_agree():
    chain = zora_like()
    _, tips = _reachable_targets(chain, 5, seed=3)
    batch = solve_batch(chain, tips[:, :3, 3], method="dls_adaptive")
    for i in range(5):
        single = solve(chain, tips[i, :3, 3], method="dls_adaptive")
        assert_allclose(single.q, batch[i].q, atol=1e-12)
        assert single.iterations == batch[i].iterations
        assert_allclose(single.history, batch[i].history, atol=1e-12)


# ---------------------------------------------------------------- limits, singularities, null space


@pytest.mark.parametrize("method", list(METHODS))
def test_joint_limits_hold_at_every_returned_solution(method):
    # a planar arm with tight limits: every target needs a joint past them
    lim = np.array([0.4, 0.6, 0.6])
    chain = planar_arm(lower=-lim, upper=lim)
    targets = np.array([[0.0, 1.0, 0.0], [-0.5, -0.5, 0.0], [1.1, 0.3, 0.0], [0.2, -0.9, 0.0]])
    res = solve_batch(chain, targets, method=method, max_iter=100)
    assert np.all(res.q >= -lim) and np.all(res.q <= lim)
    assert np.all(np.isfinite(res.residual))


def test_continuous_joints_are_wrapped():
    chain = planar_arm()  # all joints continuous (infinite limits)
    res = solve_batch(chain, np.array([[-1.0, -0.2, 0.0], [-0.3, -1.0, 0.0]]), q0=np.array([3.0, 3.0, 3.0]), method="jt")
    assert np.all(np.abs(res.q) <= np.pi)


@pytest.mark.parametrize("method", list(METHODS))
def test_unreachable_zora_target_gives_closest_configuration_without_nan(zora, method):
    from dbnimit.bench.ik import shoulder_point

    shoulder = shoulder_point(zora)  # Zora's reach from its shoulder is 0.8 m (zero configuration: straight up)
    reach = np.linalg.norm(zora.fk(np.zeros(zora.n))[:3, 3] - shoulder)
    target = shoulder + 1.2 * np.array([0.6, 0.0, 0.8])  # 1.2 m away, above the shoulder
    res = solve(zora, target, method=method, max_iter=200)
    assert not res.converged
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.history))
    best = 1.2 - reach
    assert res.residual >= best - 1e-9
    if method not in ("pinv", "pinv_clamped"):  # vanilla and target-clamped PI oscillate at the singularity
        slack = 0.05 if method == "jt" else 0.01  # fixed-step JT creeps (linear convergence)
        assert res.residual <= best + slack  # within 1 cm of the best possible, as in the study


def test_singular_start_stays_finite():
    chain = planar_arm()  # q = 0 is the fully stretched, singular configuration
    for method in METHODS:
        res = solve(chain, [1.5, 0.0, 0.0], method=method, max_iter=20)
        assert np.all(np.isfinite(res.q)) and np.isfinite(res.residual)
        assert_allclose(res.residual, 0.3, atol=1e-9)  # already at the closest point


def test_nullspace_goal_moves_toward_rest_without_moving_the_tip(zora):
    # Zora with a position target is redundant (6 joints, 3 task dimensions)
    q_true = np.array([0.5, -0.6, 0.7, 0.9, -0.4, 0.6])
    target = zora.fk(q_true)[:3, 3]
    q0 = q_true + 0.2
    rest = IKSettings(nullspace_gain=0.3, rest_pose=(0.0,) * 6)
    pulled = solve(zora, target, q0=q0, method="dls", max_iter=300, tol=1e-6, settings=rest)
    free = solve(zora, target, q0=q0, method="dls", max_iter=300, tol=1e-6, settings=IKSettings(nullspace_gain=0.0))
    assert pulled.converged and free.converged
    assert_allclose(zora.fk(pulled.q)[:3, 3], target, atol=1e-6)
    assert np.linalg.norm(pulled.q) < 0.9 * np.linalg.norm(free.q)


def test_nullspace_step_alone_leaves_the_tip_still(zora):
    from dbnimit.ik.limits import JointLimits
    from dbnimit.ik.solver import _nullspace_pull

    q = np.array([[0.5, -0.6, 0.7, 0.9, -0.4, 0.6]])
    J = zora.jacobian(q)[:, :3, :]
    dq = _nullspace_pull(J, q, np.zeros(6), JointLimits.of_chain(zora), IKSettings(nullspace_gain=0.1))
    assert np.linalg.norm(dq) > 1e-3
    assert_allclose(J[0] @ dq[0], 0.0, atol=1e-12)  # no first-order tip motion
    assert float(dq[0] @ (0.0 - q[0])) > 0.0  # and a descent direction toward the rest pose


# ---------------------------------------------------------------- bad inputs


def test_unknown_method_lists_the_methods():
    with pytest.raises(ConfigError, match="dls_adaptive"):
        solve(planar_arm(), [0.5, 0.5, 0.0], method="newton")


@pytest.mark.parametrize("target", [np.zeros(2), np.zeros((3, 3)), np.zeros((4, 4, 1)), [np.nan, 0.0, 0.0], "abc"])
def test_bad_target_is_a_config_error(target):
    with pytest.raises(ConfigError, match="target"):
        solve(planar_arm(), target)


def test_non_rotation_pose_is_a_config_error():
    pose = np.eye(4)
    pose[0, 0] = 2.0
    with pytest.raises(ConfigError, match="rotation"):
        solve(planar_arm(), pose)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"q0": np.zeros(4)}, "q0"),
        ({"max_iter": -1}, "max_iter"),
        ({"tol": 0.0}, "tol"),
        ({"settings": {"dls_lambda": 0.1}}, "settings"),
        ({"settings": IKSettings(rest_pose=(0.0, 0.0))}, "rest_pose"),
    ],
)
def test_bad_arguments_are_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        solve(planar_arm(), [0.5, 0.5, 0.0], **kwargs)


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="dls_lambda"):
        IKSettings(dls_lambda=-1.0)
    with pytest.raises(ConfigError, match="jt_alpha"):
        IKSettings(jt_alpha=float("nan"))


@pytest.mark.slow
def test_run_study_writes_its_plots(tmp_path):
    from dbnimit.bench.ik import format_table, run_study

    study = run_study(targets=20, out_dir=tmp_path, iterations=60, single_solves=2, progress=False)
    for name in ("ik_reachable.png", "ik_unreachable.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert set(study["methods"]) == set(METHODS)
    dls = study["methods"]["dls"]
    assert len(dls["reachable"]["mean_distance"]) == 61
    assert dls["reachable"]["success_returned"] >= 0.9
    assert_allclose(study["workspace"]["r_max"], 0.8, atol=0.02)
    assert "dls_adaptive" in format_table(study)
