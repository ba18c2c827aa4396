"""The active-set LM (dbnimit/inference/active_set.py): its model holds the true cost at the plan, predicts the
hinge rows a step switches on, and the optimiser reaches the plain LM's optimum."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

import dbnimit as dbn
from dbnimit.errors import ConfigError
from dbnimit.inference.active_set import ActiveSetSolver, hinge_model, widened
from dbnimit.inference.batch import BatchSolver, linearize
from dbnimit.inference.constraints import Multipliers, augmented, plan_batch
from dbnimit.inference.nll import nll
from dbnimit.inference.seeds import fused_seed
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import straight_skill_problem

#: between the toy arm's reach of the mug and of the target (the fused seed passes through it)
SPHERE = dbn.Sphere(center=[0.42, 0.0, 0.36], radius=0.06)


def _problem(optimizer: str = "active_set", L: int = 16):
    return straight_skill_problem(L=L, obstacles=[SPHERE], settings=InferenceSettings(optimizer=optimizer))


def _near_plan(problem):
    """A plan with some hinge rows active and others just outside the margin: the plain LM optimum, nudged."""
    Q = BatchSolver(problem.settings.with_(optimizer="lm")).solve(problem).q
    return Q + 0.02 * np.random.default_rng(3).standard_normal(Q.shape)


def test_model_at_the_plan_is_the_problems_own_linearisation():
    problem = _problem()
    Q = _near_plan(problem)
    model = hinge_model(widened(problem, 0.03), Q, convexify=False)
    ref = linearize(problem, Q)
    assert model.lin.cost == pytest.approx(nll(problem, Q), rel=1e-12)
    assert_allclose(model.lin.g, ref.g, rtol=1e-9, atol=1e-9)
    assert_allclose(model.lin.D, ref.D, rtol=1e-9, atol=1e-6)
    assert_allclose(model.lin.B, ref.B, rtol=1e-9, atol=1e-6)
    rows = np.concatenate([model.sa, model.pa])
    assert np.any(rows > 0) and np.any(rows <= 0)   # active rows and rows in the band both present


def test_a_support_is_widened_with_its_own_margin():
    """A table (a support: its soft rows act from ``support_margin``, not the obstacle margin) under the toy arm's
    path: the widened model's cost and gradient are still the problem's own."""
    from dataclasses import replace

    from dbnimit.inference.obstacles import make_obstacle

    base = straight_skill_problem(L=16, settings=InferenceSettings())
    table = replace(make_obstacle(dbn.Box(center=[0.4, 0.0, 0.22], half_extents=[0.3, 0.4, 0.02]), 3, "table"),
                    support=True)
    problem = base.with_obstacles([table, *_problem().obstacles])
    Q = _near_plan(problem)
    model = hinge_model(widened(problem, 0.03), Q, convexify=False)
    ref = linearize(problem, Q)
    assert ref.cost > linearize(base.with_obstacles(_problem().obstacles), Q).cost   # the table's rows act
    assert model.lin.cost == pytest.approx(ref.cost, rel=1e-12)
    assert_allclose(model.lin.g, ref.g, rtol=1e-9, atol=1e-9)


def test_augmented_problem_widens_its_hard_rows_too():
    problem = _problem()
    Q = _near_plan(problem)
    lam = Multipliers.zeros(problem, 1e4)
    lam.slices[:] = 30.0   # a margin δ + λ/ρ = 5 mm on every hard row
    aug = augmented(problem, lam)
    model = hinge_model(widened(aug, 0.03), Q, convexify=False)
    ref = linearize(aug, Q)
    assert model.lin.cost == pytest.approx(ref.cost, rel=1e-12)
    assert_allclose(model.lin.g, ref.g, rtol=1e-9, atol=1e-9)


def test_convexified_blocks_are_positive_definite_and_others_untouched():
    problem = _problem()
    Q = _near_plan(problem)
    raw = hinge_model(widened(problem, 0.03), Q, convexify=False).lin.D
    fixed = hinge_model(widened(problem, 0.03), Q).lin.D
    low = np.linalg.eigvalsh(raw)[:, 0]
    assert np.all(np.linalg.eigvalsh(fixed)[:, 0] > 0)
    keep = low > 1e-9 * np.max(np.einsum("lii->li", raw))
    assert_allclose(fixed[keep], raw[keep])


def test_step_into_the_band_is_predicted():
    """A step of one slice that carries a sphere 2.5 mm into the margin: the slice hinges' cost there by the piecewise
    model against the true one, where the plain Gauss–Newton model (rows active at the plan only) sees none of it."""
    problem = _problem()
    Q = _near_plan(problem)
    model = hinge_model(widened(problem, 0.05), Q, convexify=False)
    inside = np.flatnonzero(model.sa <= 0)
    i = inside[np.argmax(model.sa[inside])]   # the banded row closest to its margin
    k, b = model.sk[i], model.sb[i]
    V = np.zeros_like(Q)
    V[k] = b * (0.5 - model.sa[i]) / float(b @ b)
    cols = np.concatenate([np.arange(problem.rows)[sl] for g, sl in problem.groups().items() if g.startswith("obstacle:")])
    true = 0.5 * float(np.sum(problem.residual_blocks(Q + V).r[:, cols] ** 2))
    pred = model.sa + np.einsum("pn,pn->p", model.sb, V[model.sk])
    piecewise = 0.5 * float(np.sum(np.maximum(pred, 0.0) ** 2))
    gauss_newton = 0.5 * float(np.sum(pred[model.sa > 0] ** 2))
    assert true > gauss_newton + 0.1
    assert abs(piecewise - true) < 0.2 * abs(gauss_newton - true)


def test_active_set_reaches_the_plain_optimum():
    plain = _problem("lm")
    ours = _problem("active_set")
    init = fused_seed(plain)
    a = BatchSolver(plain.settings).solve(plain, init, max_iterations=2000)
    b = ActiveSetSolver(ours.settings).solve(ours, init)
    assert b.converged
    assert b.nll <= 1.01 * a.nll
    assert b.nll == pytest.approx(nll(ours, b.q), rel=1e-12)


def test_active_set_with_geodesic_acceleration_reaches_the_plain_optimum():
    plain = _problem("lm")
    ours = straight_skill_problem(L=16, obstacles=[SPHERE],
                                  settings=InferenceSettings(optimizer="active_set", geodesic_acceleration=True))
    init = fused_seed(plain)
    a = BatchSolver(plain.settings).solve(plain, init, max_iterations=2000)
    b = ActiveSetSolver(ours.settings).solve(ours, init)
    assert b.converged and b.nll <= 1.01 * a.nll


def test_plan_batch_with_the_active_set_is_clear():
    problem = _problem("active_set")
    res = plan_batch(problem)
    assert res.collision_free
    ref = plan_batch(_problem("lm"))
    assert res.nll <= 1.01 * ref.nll


def test_free_scenes_take_the_plain_steps():
    free = straight_skill_problem(L=12)
    a = BatchSolver(InferenceSettings(optimizer="lm")).solve(free)
    b = ActiveSetSolver(InferenceSettings(optimizer="active_set")).solve(free)
    assert a.iterations == b.iterations
    assert_allclose(a.q, b.q)


def test_the_engine_factory_gives_the_active_set_and_lm_the_plain_steps():
    from dbnimit.inference.engines import solver_for

    assert isinstance(solver_for(InferenceSettings()), ActiveSetSolver)
    problem = _problem("lm")
    init = fused_seed(problem)
    a = BatchSolver(problem.settings).solve(problem, init)
    b = solver_for(problem.settings).solve(problem, init)
    assert a.iterations == b.iterations and a.nll == b.nll


def test_unknown_optimizer_is_a_config_error():
    with pytest.raises(ConfigError, match="optimizer"):
        InferenceSettings(optimizer="sqp")
    with pytest.raises(ConfigError, match="stall_window"):
        InferenceSettings(stall_window=1.5)


def _one_row_model(D: float, b: float, a: float, g: float):
    """A one-slice, one-joint model: block D, gradient g, one hinge row of value a (active now when a > 0) and
    Jacobian b."""
    from dbnimit.inference.active_set import HingeModel
    from dbnimit.inference.batch import Linearization

    empty = np.zeros((0, 1))
    lin = Linearization(0.5 * a * a, np.array([[g]]), np.array([[[D]]]), np.zeros((0, 1, 1)), np.zeros((1, 0)), None,
                        np.zeros((0, 0)), None, None)
    return HingeModel(lin, np.array([0]), np.array([a]), np.array([[b]]), np.array([], dtype=int), np.zeros(0),
                      empty, empty)


def test_a_later_pass_that_is_not_positive_definite_ends_the_step_with_the_previous_pass():
    """The row active now (a = 0.5, b = 2) is switched off by the first pass's step; removing its Gauss–Newton part
    bbᵀ = 4 from a block of 1 (its distance curvature took the rest) leaves 1 − 4 + μ < 0: without the fallback the step
    fails (and LM would raise μ), with it the first pass's step −g / (D + μ) is taken."""
    from scipy.linalg import LinAlgError

    from dbnimit.inference.active_set import damped_step

    model, mu = _one_row_model(D=1.0, b=2.0, a=0.5, g=10.0), 0.1
    with pytest.raises(LinAlgError):
        damped_step(model, mu, fallback=False)
    V, passes = damped_step(model, mu, fallback=True)
    assert passes == 1
    assert V[0, 0] == pytest.approx(-10.0 / 1.1)
    assert 0.5 + 2.0 * V[0, 0] < 0   # the row the step switches off (the second pass's set)


def test_the_fallback_keeps_the_optimum_and_costs_no_more_iterations():
    """On the toy arm beside the sphere the solve with the fallback ends within 1 % of a long plain run from the same
    seed (an independent optimiser) and takes no more iterations than without it."""
    plain = _problem("lm")
    init = fused_seed(plain)
    ref = BatchSolver(plain.settings).solve(plain, init, max_iterations=2000)
    on = ActiveSetSolver(plain.settings.with_(optimizer="active_set")).solve(plain, init)
    off = ActiveSetSolver(plain.settings.with_(optimizer="active_set", active_set_fallback=False)).solve(plain, init)
    assert on.converged and on.nll <= 1.01 * ref.nll
    assert on.iterations <= off.iterations


def test_fallback_and_retry_flags_are_booleans():
    with pytest.raises(ConfigError, match="active_set_fallback"):
        InferenceSettings(active_set_fallback=1)
    with pytest.raises(ConfigError, match="retry_unmet"):
        InferenceSettings(retry_unmet="yes")
