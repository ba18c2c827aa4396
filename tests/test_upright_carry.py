"""The upright_carry factor: its Jacobians, where it acts, and that a solve with it keeps the held
object's up axis (the tool's vertical in its own frame) through the carry."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.errors import ConfigError
from dbnimit.factors import upright_carry
from dbnimit.inference.batch import BatchSolver
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit.inference.problem import make_problem
from dbnimit.inference.settings import DEFAULT_FACTORS, InferenceSettings
from dbnimit.inference.testing import ToyArm, numeric_pair_jacobians, straight_skill_problem

ARM = ChainKinematics(ToyArm())
L = 8
GRASP = np.r_[np.zeros(3), np.ones(4), 0.0]          # closed at slices 3..6: pairs 3-4, 4-5, 5-6


def _problem(grasp=GRASP, **params):
    settings = InferenceSettings(factors=("upright_carry",), factor_params={"upright_carry": params})
    return make_problem(ARM, np.linspace(0, 1, L), settings=settings, grasp=grasp)


def test_pairs_of_the_carry_are_the_ones_closed_at_both_slices():
    assert upright_carry.carry_pairs(GRASP, L).tolist() == [False, False, False, True, True, True, False]
    assert not upright_carry.carry_pairs(None, L).any()


def test_jacobians_match_central_differences_and_vanish_outside_the_carry():
    p = _problem(sigma=0.05)
    rng = np.random.default_rng(3)
    Qa = rng.uniform(-1.0, 1.0, (L - 1, ARM.n))
    Qb = Qa + rng.normal(0.0, 0.3, Qa.shape)
    r, Ja, Jb = p.pair_residuals(Qa, Qb)
    assert p.pair_rows == 3
    assert np.all(r[[0, 1, 2, 6]] == 0.0) and np.all(np.abs(r[3:6]).max(axis=1) > 0)
    num_a, num_b = numeric_pair_jacobians(p, Qa, Qb)
    assert_allclose(Ja, num_a, atol=1e-5)
    assert_allclose(Jb, num_b, atol=1e-5)


def test_without_a_grasp_signal_it_adds_nothing_and_bad_inputs_are_config_errors():
    assert _problem(grasp=None).pair_rows == 0
    with pytest.raises(ConfigError, match="grasp"):
        _problem(grasp=np.ones(L + 1))
    with pytest.raises(ConfigError, match="upright_carry.sigma"):
        _problem(sigma=-1.0)


def _tilt_change(problem, Q, first, last):
    """Angle (rad) between the tool's up axis at slices ``first`` and ``last``."""
    R = problem.kin.evaluate(Q[[first, last]]).R
    u = np.swapaxes(R, 1, 2)[:, :, 2]
    return float(np.arccos(np.clip(u[0] @ u[1], -1.0, 1.0)))


def test_a_solve_with_it_keeps_the_up_axis_from_grasp_to_release():
    # straight_skill_problem: the mug is reached at ~1/4, the target at ~3/4 of the horizon; carry between
    base = straight_skill_problem(kin=ARM, L=20, pose=True)
    s = np.linspace(0, 1, 20)
    grasp = ((s > 0.25) & (s < 0.8)).astype(float)
    first, last = int(np.argmax(grasp)), int(len(grasp) - 1 - np.argmax(grasp[::-1]))
    changes = []
    for factors in (DEFAULT_FACTORS, DEFAULT_FACTORS + ("upright_carry",)):
        settings = base.settings.with_(factors=factors, factor_params={"upright_carry": {"sigma": 0.002}})
        p = make_problem(base.kin, base.t, base.relations, None, None, [], base.start_q, settings, grasp=grasp)
        Q = BatchSolver().solve(p).q
        changes.append(_tilt_change(p, Q, first, last))
    assert changes[0] > 0.05                 # without: the target's orientation turns the tool's vertical
    assert changes[1] < 0.2 * changes[0]     # with: it stays where it was at the grasp


def test_reproduce_hands_the_skill_grasp_to_the_factor_with_task_or_explicit_settings():
    import dbnimit as dbn
    from dbnimit import tasks
    from dbnimit.execution.contexts import default_context
    from dbnimit.execution.synthetic import synthetic_demonstrations
    from dbnimit.inference.adapter import from_skill

    skill = dbn.learn(dbn.Task.load(tasks.path("pick_and_place")), synthetic_demonstrations("pick_and_place", 3, seed=2))
    scene = default_context("pick_and_place").scene()
    by_task = from_skill(skill, scene)
    assert "upright_carry" in by_task.settings.factors
    assert_allclose(by_task.grasp, skill.grasp)
    from dataclasses import replace

    inert = replace(by_task, grasp=None)
    assert by_task.pair_rows == inert.pair_rows + 3                      # the factor acts: 3 rows per pair
    explicit = from_skill(skill, scene, settings=InferenceSettings(factors=DEFAULT_FACTORS + ("upright_carry",)))
    assert_allclose(explicit.grasp, skill.grasp)                         # explicit settings: the same grasp
