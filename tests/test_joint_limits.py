"""The joint_limits factor: its hinge and Jacobian, where it acts, its settings, and that a solve pulled past a
limit by its task stays inside the range with it."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from dbnimit import tasks
from dbnimit.errors import ConfigError
from dbnimit.factors import available, joint_limits
from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import ToyArm, numeric_slice_jacobian
from dbnimit.task import Task

ARM = ChainKinematics(ToyArm())          # limits ±π on every joint
L = 6


def _problem(**params):
    return make_problem(ARM, np.linspace(0, 1, L), settings=InferenceSettings(factors=("joint_limits",),
                                                                               factor_params={"joint_limits": params}))


def test_hinge_is_zero_inside_and_grows_past_either_limit_with_a_diagonal_jacobian():
    lower, upper = np.array([-1.0, -2.0]), np.array([1.0, np.inf])
    Q = np.array([[0.5, 5.0], [1.3, -2.5], [-1.1, 0.0]])
    r, J = joint_limits.limit_hinge(Q, lower, upper, 0.1)
    assert_allclose(r, [[0.0, 0.0], [3.0, 5.0], [1.0, 0.0]])
    assert_array_equal(J[1], np.diag([10.0, -10.0]))
    assert_array_equal(J[2], np.diag([-10.0, 0.0]))
    assert_array_equal(J[0], np.zeros((2, 2)))


def test_problem_rows_and_jacobian_match_central_differences_with_the_margin():
    p = _problem(margin=0.1, sigma=0.01)
    rng = np.random.default_rng(5)
    Q = rng.uniform(-3.5, 3.5, (L, ARM.n))
    r, J = p.slice_residuals(Q)
    expected = np.maximum(0.0, np.abs(Q) - (np.pi - 0.1)) / 0.01
    assert_allclose(r, expected)
    assert (r > 0).any() and (r == 0).any()
    assert_allclose(J, numeric_slice_jacobian(p, Q), atol=1e-4)


def test_bad_settings_are_config_errors_naming_the_key():
    with pytest.raises(ConfigError, match="joint_limits.sigma"):
        _problem(sigma=0.0)
    with pytest.raises(ConfigError, match="joint_limits.margin"):
        _problem(margin=-0.1)
    with pytest.raises(ConfigError, match="joint_limits.margin"):
        _problem(margin=4.0)


def test_a_solve_pulled_past_a_limit_stays_inside_the_range():
    # a joint prior whose mean lies 0.5 rad past +π: without the factor the optimum follows it
    mean = np.zeros((L, ARM.n))
    mean[:, 0] = np.pi + 0.5
    finals = []
    for factors in (("joint_constraint",), ("joint_constraint", "joint_limits")):
        settings = InferenceSettings(factors=factors)
        p = make_problem(ARM, np.linspace(0, 1, L), [], mean, np.full((L, ARM.n), 0.1 ** 2), [], np.zeros(ARM.n),
                         settings)
        finals.append(BatchSolver().solve(p).q[:, 0])
    assert finals[0].max() > np.pi + 0.3
    assert finals[1].max() <= np.pi - joint_limits.DEFAULT_MARGIN + 1e-3


def test_registered_and_accepted_in_a_task_file(tmp_path):
    assert "joint_limits" in available()
    text = open(tasks.path("whiteboard")).read() + "  factors: [joint_limits]\n"
    (tmp_path / "whiteboard.yaml").write_text(text)
    assert "joint_limits" in Task.load(tmp_path / "whiteboard.yaml").reproduction.factors


def test_a_plan_past_the_range_is_not_a_success_and_says_by_how_much():
    from dbnimit.inference.judge import limit_excess, within_limits
    from dbnimit.reproduction import plan_from_trajectory

    p = _problem()
    Q = np.zeros((L, ARM.n))
    inside = plan_from_trajectory(p, Q, "batch", 0.0)
    assert inside.success["within_limits"]
    assert_allclose(inside.extras["limit_excess"], -np.pi)
    Q[3, 2] = -np.pi - 0.87                      # the wrist 0.87 rad past −π (docs/benchmarks.md "Tasks")
    past = plan_from_trajectory(p, Q, "batch", 0.0)
    assert not past.success["within_limits"]
    assert_allclose(past.extras["limit_excess"], 0.87)
    Q[3, 2] = np.pi + 2.0 * joint_limits.DEFAULT_SIGMA   # within 3σ of the hinge: tolerated
    assert within_limits(p, Q) and not within_limits(p, Q + 0.01)
    assert_allclose(limit_excess(p, Q), 2.0 * joint_limits.DEFAULT_SIGMA)


def test_task_file_sets_the_typed_parameters_and_names_file_and_key_when_wrong(tmp_path):
    from dbnimit.inference.settings import InferenceSettings

    text = open(tasks.path("whiteboard")).read() + "  factor_params: {joint_limits: {margin: 0.05}}\n"
    (tmp_path / "whiteboard.yaml").write_text(text)
    task = Task.load(tmp_path / "whiteboard.yaml")
    settings = InferenceSettings(factor_params=task.reproduction.factor_params)
    assert settings.params("joint_limits").margin == 0.05 and settings.params("joint_limits").sigma == 0.001
    bad = open(tasks.path("whiteboard")).read() + "  factor_params: {joint_limits: {margn: 0.05}}\n"
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(ConfigError, match=r"bad\.yaml.*reproduction.*joint_limits.*unknown parameter.*margn"):
        Task.load(tmp_path / "bad.yaml")
    worse = open(tasks.path("whiteboard")).read() + "  factor_params: {joint_limits: {sigma: -1}}\n"
    (tmp_path / "worse.yaml").write_text(worse)
    with pytest.raises(ConfigError, match=r"worse\.yaml.*joint_limits\.sigma.*positive"):
        Task.load(tmp_path / "worse.yaml")
