"""The carried object against the arm that carries it (factors/carried_self.py): rows only while held, only for the
arm's spheres (not the hand holding it), the clearance against brute force, the Jacobian against central
differences."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit import robots
from dbnimit.errors import ConfigError
from dbnimit.factors import carried_self
from dbnimit.factors.obstacle import hand_spheres
from dbnimit.inference.carried import CarriedBody, with_carried
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import InferenceSettings

ZORA = ChainKinematics(robots.load("zora"))
L = 10
GRASP = np.r_[np.zeros(3), np.ones(4), np.zeros(3)]     # held at slices 3 … 6
Q0 = np.array([0.0, 0.6, 0.0, 1.2, 0.0, 0.0])
LONG = CarriedBody("bottle", ((np.zeros(3), np.array([0.025, 0.025, 0.2])),))   # a 40 cm bottle


def _problem(**params):
    tip, R = ZORA.evaluate(Q0[None]).p[0], ZORA.evaluate(Q0[None]).R[0]
    obj = tip + R @ [0.0, 0.0, 0.05]
    relations = [{"object": "bottle", "dims": "pose", "mean": np.tile(np.r_[tip - obj, 0, 0, 0], (L, 1)),
                  "var": np.full((L, 6), 1e-4), "obj_p": obj, "obj_R": R, "rot_mean": np.tile([0, 0, 0, 1.0], (L, 1))}]
    settings = InferenceSettings(factor_params={"carried_self": params}) if params else InferenceSettings()
    return with_carried(make_problem(ZORA, np.linspace(0, 3, L), relations=relations, settings=settings,
                                     grasp=GRASP), LONG)


def _folded(problem) -> np.ndarray:
    """A configuration that turns the wrist so the long bottle lies along the forearm: the largest carried-arm
    overlap over a grid of the last three joints."""
    own, arm = carried_self.carried_arm_pairs(problem)
    best, worst = None, np.inf
    for a in np.linspace(-2.5, 2.5, 11):
        for b in np.linspace(-2.5, 2.5, 11):
            q = Q0 + [0, 0, 0, 0, a, b]
            c, r = problem.kin.centers(q[None])[0], problem.kin.sphere_radii
            gap = (np.linalg.norm(c[own][:, None] - c[arm][None], axis=-1) - r[own][:, None] - r[arm][None]).min()
            if gap < worst:
                best, worst = q, gap
    return best


def test_the_carried_object_is_kept_off_its_own_arm_only_while_held():
    problem = _problem()
    own, arm = carried_self.carried_arm_pairs(problem)
    hand = hand_spheres(problem.kin)
    assert hand[own].all() and not hand[arm].any() and len(arm) > 10
    q = _folded(problem)
    Q = np.tile(q, (L, 1))
    rows = problem.slice_residuals(Q)[0][:, problem.groups()["carried_self:bottle"]]
    assert np.all(rows[3:7].max(axis=1) > 1.0) and not rows[:3].any() and not rows[7:].any()
    # the row of each carried sphere is its clearance to the nearest arm sphere, brute force
    c, r = problem.kin.centers(q[None])[0], problem.kin.sphere_radii
    gap = np.array([min(np.linalg.norm(c[p] - c[s]) - r[p] - r[s] for s in arm) for p in own])
    params = problem.settings.params("carried_self")
    assert_allclose(rows[4], np.maximum(0.0, params.margin - gap) / params.sigma, atol=1e-9)


def test_the_jacobian_matches_central_differences():
    problem = _problem(sigma=0.01)
    q = _folded(problem)
    Q = np.tile(q, (L, 1)) + np.random.default_rng(2).normal(0.0, 0.01, (L, ZORA.n))
    groups = problem.groups()["carried_self:bottle"]
    r, J = problem.slice_residuals(Q)
    rows = r[:, groups]
    assert np.count_nonzero(rows) > 5
    h = 1e-6
    for t in (3, 5):
        for j in range(ZORA.n):
            dq = np.zeros_like(Q)
            dq[t, j] = h
            numeric = (problem.slice_residuals(Q + dq)[0][t, groups] - problem.slice_residuals(Q - dq)[0][t, groups]) / (2 * h)
            assert_allclose(J[t, groups, j], numeric, atol=1e-4)


def test_bad_parameters_name_the_key():
    with pytest.raises(ConfigError, match="carried_self.sigma"):
        _problem(sigma=-1.0)
