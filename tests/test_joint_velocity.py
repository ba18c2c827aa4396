"""The joint_velocity hinge: rows and Jacobians, that the motion factor adds it once by default, its settings, and
that a solve whose joint prior jumps in one slice spreads the jump within the velocity limit."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from dbnimit.errors import ConfigError
from dbnimit.factors import available, joint_velocity
from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import ToyArm, numeric_pair_jacobians

ARM = ChainKinematics(ToyArm())          # velocity limits 2 rad/s on every joint
L = 12
T = np.linspace(0.0, 1.1, L)             # Δt = 0.1 s: a step of at most 0.8 · 2 · 0.1 = 0.16 rad


def _problem(factors=("joint_velocity",), **params):
    settings = InferenceSettings(factors=factors, factor_params={"joint_velocity": params} if params else {})
    return make_problem(ARM, T, settings=settings)


def test_hinge_is_zero_within_the_allowed_step_and_grows_beyond_it_either_way():
    Qa = np.zeros((3, 2))
    Qb = np.array([[0.1, -0.1], [0.5, -0.3], [-0.4, 0.25]])
    allowed = np.full((3, 2), 0.2)
    r, Ja, Jb = joint_velocity.step_hinge(Qa, Qb, allowed, 0.1)
    assert_allclose(r, [[0.0, 0.0], [3.0, 1.0], [2.0, 0.5]])
    assert_array_equal(Jb[1], np.diag([10.0, -10.0]))
    assert_array_equal(Ja[2], np.diag([10.0, -10.0]))
    assert_array_equal(Jb[0], np.zeros((2, 2)))


def test_allowed_steps_are_the_fraction_of_the_limit_times_the_interval():
    t = np.array([0.0, 0.1, 0.3])
    allowed = joint_velocity.allowed_steps(t, np.array([2.0, np.inf]), 0.5)
    assert_allclose(allowed, [[0.1, np.inf], [0.2, np.inf]])


def test_problem_rows_and_jacobians_match_central_differences():
    p = _problem(sigma=0.01)
    rng = np.random.default_rng(3)
    Q = np.cumsum(rng.normal(0.0, 0.2, (L, ARM.n)), axis=0)
    r, Ja, Jb = p.pair_residuals(Q[:-1], Q[1:])
    expected = np.maximum(0.0, np.abs(np.diff(Q, axis=0)) - 0.8 * 2.0 * 0.1) / 0.01
    assert_allclose(r, expected, atol=1e-9)
    assert (r > 0).any() and (r == 0).any()
    Na, Nb = numeric_pair_jacobians(p, Q[:-1], Q[1:])
    assert_allclose(Ja, Na, atol=1e-4)
    assert_allclose(Jb, Nb, atol=1e-4)


def test_motion_adds_the_hinge_once_by_default_and_not_when_disabled():
    def hinge_terms(problem):
        return [term for term in problem.pair_terms if term.name == "joint_velocity"]

    assert len(hinge_terms(_problem(factors=("motion",)))) == 1
    assert len(hinge_terms(_problem(factors=("motion", "joint_velocity")))) == 1
    assert not hinge_terms(_problem(factors=("motion",), enabled=False))
    assert "joint_velocity" in available()


def test_bad_settings_are_config_errors_naming_the_key():
    with pytest.raises(ConfigError, match="joint_velocity.fraction"):
        _problem(fraction=1.5)
    with pytest.raises(ConfigError, match="joint_velocity.sigma"):
        _problem(sigma=0.0)
    with pytest.raises(ConfigError, match="joint_velocity.enabled"):
        _problem(enabled="yes")


def test_a_jump_beyond_the_limit_is_spread_within_it():
    # a tight joint prior that turns joint 0 by 1.2 rad between slices 5 and 6 (the null-space flip of a detour)
    mean = np.zeros((L, ARM.n))
    mean[6:, 0] = 1.2
    var = np.full((L, ARM.n), 0.1 ** 2)
    steps = []
    for enabled in (False, True):
        settings = InferenceSettings(factors=("joint_constraint", "motion"),
                                     factor_params={"joint_velocity": {"enabled": enabled}})
        p = make_problem(ARM, T, [], mean, var, [], np.zeros(ARM.n), settings)
        steps.append(np.abs(np.diff(BatchSolver().solve(p).q, axis=0)).max())
    allowed, limit = 0.8 * 2.0 * 0.1, 2.0 * 0.1
    assert steps[0] > 2.5 * limit                         # the smoothness prior alone keeps most of the jump
    assert steps[1] <= allowed + 3 * joint_velocity.DEFAULT_SIGMA < limit   # the hinge gives way by < 3σ
