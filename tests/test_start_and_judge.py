"""The start model (constraints blended in from the robot's start) and the judge of a plan (fused tight rows,
conflicts, causes), on small point and toy-arm problems whose answers are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.inference.batch import BatchSolver
from dbnimit.factors import PriorTerm
from dbnimit.inference.forced import obstacle_free_reference
from dbnimit.inference.judge import constraint_conflicts, constraint_violations, constraints_met, counted_conflicts
from dbnimit.inference.requests import request_violations
from dbnimit.inference.kinematics import PointKinematics
from dbnimit.inference.problem import ObstacleData, make_problem
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.start_model import blended_mean, ramped_variance, start_weights


def test_start_weights_rise_from_zero_to_one_over_the_ramp_and_stay_there():
    t = np.linspace(0.0, 4.0, 41)
    w = start_weights(t, 2.0)
    assert w[0] == 0.0 and np.all(np.diff(w) >= 0) and np.all(w[t >= 2.0] == 1.0)
    assert 0.4 < w[10] < 0.6  # sin²(π/4) at half the ramp
    assert np.all(start_weights(t, 0.0) == 1.0)  # no ramp


def test_ramped_variance_is_infinite_at_the_start_and_learned_after_the_ramp():
    var = np.full((5, 3), 1e-4)
    w = np.array([0.0, 0.25, 0.5, 1.0, 1.0])
    out = ramped_variance(var, w)
    assert np.all(np.isinf(out[0]))
    assert_allclose(out[1:], var[1:] / w[1:, None])


def test_blended_mean_starts_at_the_start_value_and_ends_at_the_learned_mean():
    mean = np.tile([1.0, 2.0], (4, 1)) + np.arange(4)[:, None]
    w = np.array([0.0, 0.5, 1.0, 1.0])
    out = blended_mean(mean, np.array([5.0, 5.0]), w)
    assert_allclose(out[0], [5.0, 5.0])
    assert_allclose(out[1], mean[1] + 0.5 * (np.array([5.0, 5.0]) - mean[0]))
    assert_allclose(out[2:], mean[2:])
    # angles: the offset goes the short way round
    wrapped = blended_mean(np.zeros((2, 1)), np.array([2 * np.pi - 0.1]), np.array([0.0, 1.0]), wrap=np.array([True]))
    assert_allclose(wrapped[0], [-0.1])


def _point_reach(L: int = 40, start=(0.5, 0.0), ramp: float = 1.0, tight: float = 1e-4):
    """A 2-D point that must follow a learned line from (0, 0) to (1, 0) with σ = √tight, starting at ``start``."""
    kin = PointKinematics(2)
    t = np.linspace(0.0, 4.0, L)
    mean = np.stack([np.linspace(0.0, 1.0, L), np.zeros(L)], axis=1)
    rel = dict(object="origin", mean=mean, var=np.full((L, 2), tight), obj_p=[0.0, 0.0])
    return make_problem(kin, t, [rel], start_q=list(start), settings=InferenceSettings(start_ramp=ramp,
                                                                                         velocity_sigma=1.0))


def test_without_a_ramp_a_far_start_misses_slice_zero_by_the_distance_in_sigmas():
    p = _point_reach(ramp=0.0)
    res = BatchSolver().solve(p)
    violations = constraint_violations(p, res.q)
    assert violations and violations[0].slice == 0
    assert violations[0].sigmas == pytest.approx(0.5 / 0.01, rel=0.05)  # 50 cm off at σ 1 cm


def test_with_the_ramp_the_plan_starts_at_the_start_joins_the_learned_line_and_meets_the_constraints():
    p = _point_reach(ramp=1.0)
    res = BatchSolver().solve(p)
    Q = res.q
    assert_allclose(Q[0], [0.5, 0.0], atol=1e-3)  # the observed start
    after = p.t >= 1.0
    line = np.stack([np.linspace(0.0, 1.0, p.L), np.zeros(p.L)], axis=1)
    assert np.max(np.abs(Q[after] - line[after])) < 0.03  # on the learned motion after the ramp
    assert np.max(np.linalg.norm(np.diff(Q, axis=0), axis=1)) < 0.1  # no jump to the demonstrator's start
    assert constraints_met(p, Q)


def _two_relations(gap: float):
    """A 1-D-like conflict: two tight relations (σ 1 mm) asking for x = 0 and x = gap at every slice."""
    kin = PointKinematics(2)
    L = 10
    t = np.linspace(0.0, 1.0, L)
    a = dict(object="a", mean=np.zeros((L, 2)), var=np.full((L, 2), 1e-6), obj_p=[0.0, 0.0])
    b = dict(object="b", mean=np.zeros((L, 2)), var=np.full((L, 2), 1e-6), obj_p=[gap, 0.0])
    return make_problem(kin, t, [a, b])


def test_conflicting_relations_the_plan_at_their_compromise_meets_them_and_the_conflict_is_reported():
    p = _two_relations(0.01)  # 1 cm apart at σ 1 mm: each 5σ from the midpoint, below conflict_sigmas (10)
    res = BatchSolver().solve(p)
    assert_allclose(res.q[:, 0], 0.005, atol=1e-4)  # the MAP is the midpoint
    assert constraints_met(p, res.q)
    conflicts = constraint_conflicts(p, res.q)
    assert len(conflicts) == 1 and set(conflicts[0].constraints) == {"a", "b"}
    assert conflicts[0].slices == (0, p.L - 1) and conflicts[0].sigmas == pytest.approx(5.0, rel=0.01)


def test_relations_a_metre_apart_are_never_met_at_their_midpoint():
    p = _two_relations(1.0)  # 500σ each from the midpoint: no plan does what the skill asks
    res = BatchSolver().solve(p)
    assert_allclose(res.q[:, 0], 0.5, atol=1e-3)
    assert not constraint_violations(p, res.q)  # the fused compromise itself is reached ...
    assert counted_conflicts(p, res.q) and not constraints_met(p, res.q)  # ... but the conflict counts
    assert counted_conflicts(p, res.q)[0].sigmas == pytest.approx(500.0, rel=0.01)


def test_a_plan_on_one_side_of_a_conflict_misses_the_fused_target():
    p = _two_relations(0.01)
    Q = np.zeros((p.L, 2))  # exactly on relation a: 7σ from the fused target (σ_fused = 0.71 mm)
    violations = constraint_violations(p, Q)
    assert violations and violations[0].sigmas == pytest.approx(0.005 / (1e-3 / np.sqrt(2)), rel=0.01)
    assert violations[0].constraint == "b"  # the relation pulling the other way


def test_compatible_relations_report_no_conflict():
    p = _two_relations(0.001)  # 1 mm apart: 0.5σ each from the midpoint
    res = BatchSolver().solve(p)
    assert constraints_met(p, res.q) and not constraint_conflicts(p, res.q)


def _point_beside_wall(settings: InferenceSettings | None = None):
    """A point (radius 1 cm) asked to stay at the origin (σ 1 mm) where a sphere of 2 cm sits: clear at 3.2 cm."""
    kin = PointKinematics(2, radius=0.01)
    L = 10
    t = np.linspace(0.0, 1.0, L)
    rel = dict(object="a", mean=np.zeros((L, 2)), var=np.full((L, 2), 1e-6), obj_p=[0.0, 0.0])
    wall = ObstacleData("sphere", np.array([0.0, 0.0]), radius=0.02)
    return make_problem(kin, t, [rel], obstacles=[wall], settings=settings), kin, t, rel, wall


def test_a_deviation_an_obstacle_forces_is_excused_up_to_what_clearance_needs():
    p, *_ = _point_beside_wall()
    L = p.L
    # just clear (δ = 2 mm): 3.3 cm off at σ 1 mm, the obstacle needs 3.2 cm of it
    Q = np.tile([0.033, 0.0], (L, 1))
    violations = constraint_violations(p, Q)
    assert violations and all(v.cause == "obstacle" for v in violations)
    assert constraints_met(p, Q)
    # 6 cm and 7.9 cm off: farther than the obstacle and its hinges ask (4.6 cm + 3σ), so they count
    for x in (0.06, 0.079):
        Q = np.tile([x, 0.0], (L, 1))
        violations = constraint_violations(p, Q)
        assert violations and all(v.cause == "beyond what the obstacle needs" for v in violations)
        assert not constraints_met(p, Q)


def test_the_evidence_does_not_come_from_the_plan_and_a_verdict_survives_another_reference_seed():
    p, *_ = _point_beside_wall()
    Q = np.tile([0.033, 0.0], (p.L, 1))
    # the obstacle-free reference is solved from the problem's own seed, not from Q: the same from any seed
    other = np.tile([0.3, -0.2], (p.L, 1))
    by_default = constraint_violations(p, Q)
    by_other = constraint_violations(p, Q, reference_seed=other)
    assert [v.cause for v in by_default] == [v.cause for v in by_other]
    assert_allclose(obstacle_free_reference(p).q, obstacle_free_reference(p, other).q, atol=1e-4)


def test_a_needless_deviation_beside_an_obstacle_counts():
    """A row the obstacle does not explain: the start pinned 10 cm away from a tight relation; and a plan that
    wanders off where the obstacle-free reference keeps its margin."""
    p, kin, t, rel, wall = _point_beside_wall()
    pinned = make_problem(kin, t, [rel], obstacles=[wall], start_q=[0.1, 0.0], settings=InferenceSettings(start_ramp=0.0))
    Qp = np.tile([0.033, 0.0], (p.L, 1))
    Qp[0] = [0.1, 0.0]
    first = [v for v in constraint_violations(pinned, Qp) if v.slice == 0]
    assert first and first[0].cause == "beyond what the obstacle needs" and not constraints_met(pinned, Qp)
    far = make_problem(kin, t, [rel], obstacles=[ObstacleData("sphere", np.array([0.5, 0.5]), radius=0.02)])
    Qf = np.zeros((p.L, 2))
    Qf[4:7] = [0.0, 0.03]  # 3 cm off at three slices, nothing within the margin anywhere
    violations = constraint_violations(far, Qf)
    assert violations and all(v.cause == "trade-off" for v in violations) and not constraints_met(far, Qf)


def test_a_request_row_is_judged_like_a_learned_row():
    """A goal-configuration prior (as a user's factor adds it) missed by 64 mm at σ 1 mm is not met."""
    p, *_ = _point_beside_wall()
    free = make_problem(p.kin, p.t, [], obstacles=[])
    goal = PriorTerm("goal", np.array([free.L - 1]), np.array([[0.2, 0.0]]), np.array([[1e-3, 1e-3]]))
    free.prior_terms.append(goal)
    free.request_ids.add(id(goal))
    Q = np.tile([0.136, 0.0], (free.L, 1))  # 64 mm short of the goal
    found = request_violations(free, Q)
    assert found and found[0].constraint == "goal" and found[0].sigmas == pytest.approx(64.0, rel=1e-6)
    assert found[0].amount == pytest.approx(0.064, rel=1e-6) and not constraints_met(free, Q)
    Q[-1] = [0.2005, 0.0]
    assert constraints_met(free, Q)


def test_a_factor_type_without_judged_false_is_a_request_and_the_shipped_hinges_are_not(monkeypatch):
    import types

    from dbnimit import factors

    assert all(getattr(factors.get(n), "JUDGED", True) is False
               for n in ("motion", "obstacle", "swept_obstacle", "joint_limits", "task_constraint", "observation"))
    # a factor module that says nothing about JUDGED (a user's goal configuration prior): its terms are requests
    own = types.ModuleType("goal_prior")
    own.build = lambda problem: [PriorTerm("goal", np.array([problem.L - 1]), np.array([[0.2, 0.0]]),
                                           np.array([[1e-3, 1e-3]]))]
    real_get = factors.get
    monkeypatch.setattr(factors, "get", lambda name: own if name == "goal_prior" else real_get(name))
    q = make_problem(PointKinematics(2), np.linspace(0, 1, 5), [],
                     settings=InferenceSettings(factors=("observation", "motion", "goal_prior")))
    goal = [t for t in q.prior_terms if t.name == "goal"]
    assert goal and id(goal[0]) in q.request_ids and not constraints_met(q, np.zeros((5, 2)))
    Q = np.zeros((5, 2))
    Q[-1] = [0.2, 0.0]
    assert constraints_met(q, Q)
    p, *_ = _point_beside_wall(InferenceSettings(factors=("observation", "task_constraint", "obstacle", "motion",
                                                           "upright_carry")))
    start = p.prior_terms[0]
    assert start.name == "start" and id(start) not in p.request_ids      # an observation: evidence, not a request
    assert not any(id(t) in p.request_ids for t in p.slice_terms + p.pair_terms)
